//! The figures of `report.md` and the paragraph that goes with each: the chosen
//! branch's test metrics and reward components stage by stage, and the learning curves
//! of every branch read back from its `metrics.csv` ([`crate::scalars`]), the chosen
//! lineage drawn thick.

use super::plots::{self, Emphasis, Figure, Line, Panel};
use crate::run_dir::RunDir;
use crate::scalars::csv::MetricsTable;
use crate::scalars::{CSV_FILE, WINDOW};
use std::fmt::Write as _;

/// What one stage handed on, as the per-stage figures draw it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StagePoint {
    /// The stage.
    pub(crate) stage: u32,
    /// Success, collision and timeout rates (0–1) of the target test of the policy the
    /// stage handed on: its chosen branch, or the policy it started from when it kept it.
    pub(crate) sr: f64,
    pub(crate) cr: f64,
    pub(crate) tor: f64,
    /// The stage kept the policy it started from.
    pub(crate) kept: bool,
    /// Mean per-episode sum of each reward component of the chosen branch in training
    /// (empty when the stage kept its policy).
    pub(crate) components: Vec<(String, f64)>,
}

/// One stage as the learning curves need it.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StageBranches {
    /// The stage.
    pub(crate) stage: u32,
    /// Its branches, in order.
    pub(crate) branches: u32,
    /// The branch the run went on with.
    pub(crate) chosen: Option<u32>,
}

/// One branch's `metrics.csv`.
struct BranchCurves {
    stage: u32,
    branch: u32,
    chosen: bool,
    /// Episodes of the lineage before this stage (the x offset of its curves).
    offset: f64,
    table: MetricsTable,
}

impl BranchCurves {
    /// (x, y) of `column` against `x_column` (plus `x_offset`), rows lacking either left out.
    fn series(&self, x_column: &str, x_offset: f64, column: &str, scale: f64) -> Vec<(f64, f64)> {
        let (Some(xs), Some(ys)) = (self.table.column(x_column), self.table.column(column)) else {
            return Vec::new();
        };
        xs.into_iter()
            .zip(ys)
            .filter_map(|(x, y)| Some((x? + x_offset, y? * scale)))
            .collect()
    }

    fn emphasis(&self) -> Emphasis {
        if self.chosen {
            Emphasis::Highlight
        } else {
            Emphasis::Faint
        }
    }
}

/// The "Plots" and "Learning curves" sections, with their images written to `plots/`.
pub(crate) fn section(rd: &RunDir, points: &[StagePoint], stages: &[StageBranches]) -> String {
    let mut md = String::new();
    let dir = rd.plots();
    if let Err(e) = std::fs::create_dir_all(&dir) {
        let _ = writeln!(md, "(no plots: {}: {e})\n", dir.display());
        return md;
    }
    let put = |md: &mut String, fig: Figure, stem: &str, text: &str| match plots::save(
        &fig, &dir, stem,
    ) {
        Ok(()) => {
            let _ = writeln!(
                md,
                "{text}\n\n![{stem}](plots/{stem}.png) ([SVG](plots/{stem}.svg))\n"
            );
        }
        Err(e) => {
            let _ = writeln!(md, "({stem} plot failed: {e})\n");
        }
    };
    if !points.is_empty() {
        let _ = writeln!(md, "## Plots\n");
        let kept: Vec<String> = points
            .iter()
            .filter(|p| p.kept)
            .map(|p| p.stage.to_string())
            .collect();
        let kept = if kept.is_empty() {
            String::new()
        } else {
            format!(
                " Stage(s) {} kept the policy they started from; their point is that policy's target test.",
                kept.join(", ")
            )
        };
        put(
            &mut md,
            stage_metrics(points),
            "metrics",
            &format!("**Target test per stage.** The target test (the greedy episodes on the target tasks that chose the branch, the same tasks every stage) of the policy each stage handed on — its chosen branch, or the policy it started from when the stage kept that one: success, collision and timeout rates in % of episodes, one point per stage.{kept}"),
        );
        put(
            &mut md,
            stage_components(points),
            "components",
            "**Reward components per stage.** The chosen branch's mean per-episode sum of each reward component during training, one panel per component, each on its own scale (components differ between stages when the generated reward does).",
        );
    }
    let curves = read_curves(rd, stages);
    if curves.is_empty() {
        return md;
    }
    let _ = writeln!(md, "## Learning curves\n");
    let _ = writeln!(
        md,
        "From each branch's `logs/stageS/branchB/metrics.csv` (one row per update; the same scalars are in TensorBoard event files beside it: `tensorboard --logdir {}`). Episode figures are moving means over the last {WINDOW} training episodes of the branch; the x axis counts training episodes or environment steps over the lineage, so each stage continues where the branch it started from ended.\n",
        rd.root().join("logs").display()
    );
    put(
        &mut md,
        lineage(&curves),
        "learning",
        "**Return and outcomes over training.** Each branch's episode return and success, collision and timeout rates; thick lines are the chosen branch of each stage (the lineage the final policy comes from), thin pale lines the branches not chosen, one colour per stage. Returns of different branches are under different rewards and compare only within a branch.",
    );
    for st in stages {
        let of_stage: Vec<&BranchCurves> = curves.iter().filter(|c| c.stage == st.stage).collect();
        if of_stage.is_empty() {
            continue;
        }
        let s = st.stage;
        put(
            &mut md,
            components_per_branch(s, &of_stage),
            &format!("stage{s}-components"),
            &format!("**Stage {s}: reward components over training.** One panel per branch: the moving mean of each component's per-episode sum."),
        );
        put(
            &mut md,
            ppo(s, &of_stage),
            &format!("stage{s}-ppo"),
            &format!("**Stage {s}: the learner per update.** Policy and value losses, approximate KL divergence between the rollout's policy and the updated one, entropy of the action distribution, explained variance of the value function and the fraction of clipped ratios, one line per branch (the chosen one thick)."),
        );
    }
    md
}

fn stage_metrics(points: &[StagePoint]) -> Figure {
    let line = |label: &str, colour, f: fn(&StagePoint) -> f64| Line {
        label: label.into(),
        points: points
            .iter()
            .map(|p| (f64::from(p.stage), 100.0 * f(p)))
            .collect(),
        colour,
        emphasis: Emphasis::Normal,
    };
    Figure {
        title: "Target test of the policy each stage handed on".into(),
        columns: 1,
        panels: vec![Panel {
            title: String::new(),
            x_label: "stage".into(),
            y_label: "episodes (%)".into(),
            y_range: Some((0.0, 100.0)),
            whole_x: true,
            lines: vec![
                line("success (SR)", 2, |p| p.sr),
                line("collision (CR)", 1, |p| p.cr),
                line("timeout (TOR)", 4, |p| p.tor),
            ],
        }],
    }
}

/// One small panel per component (their scales differ by orders of magnitude: on one
/// axis the small ones would lie on top of each other near 0).
fn stage_components(points: &[StagePoint]) -> Figure {
    let mut names: Vec<&str> = Vec::new();
    for p in points {
        for (n, _) in &p.components {
            if !names.contains(&n.as_str()) {
                names.push(n);
            }
        }
    }
    let panels = names
        .iter()
        .enumerate()
        .map(|(i, n)| Panel {
            title: (*n).to_string(),
            x_label: "stage".into(),
            y_label: "mean sum per episode".into(),
            y_range: None,
            whole_x: true,
            lines: vec![Line {
                label: String::new(),
                points: points
                    .iter()
                    .filter_map(|p| {
                        let v = p.components.iter().find(|(m, _)| m == n)?.1;
                        Some((f64::from(p.stage), v))
                    })
                    .collect(),
                colour: i,
                emphasis: Emphasis::Normal,
            }],
        })
        .collect();
    Figure {
        title: "Chosen branch's reward components per stage (reward units, each on its own scale)"
            .into(),
        columns: 3,
        panels,
    }
}

fn read_curves(rd: &RunDir, stages: &[StageBranches]) -> Vec<BranchCurves> {
    let mut curves = Vec::new();
    let mut offset = 0.0;
    for st in stages {
        let mut lengths = Vec::new();
        for b in 0..st.branches {
            let Ok(text) = std::fs::read_to_string(rd.branch_logs(st.stage, b).join(CSV_FILE))
            else {
                continue;
            };
            let table = MetricsTable::parse(&text);
            let episodes = table
                .column("time/episodes")
                .and_then(|c| c.into_iter().flatten().last())
                .unwrap_or(0.0);
            lengths.push((b, episodes));
            curves.push(BranchCurves {
                stage: st.stage,
                branch: b,
                chosen: st.chosen == Some(b),
                offset,
                table,
            });
        }
        // The next stage starts from the chosen branch's policy; when the stage kept
        // the policy it started from (or every branch failed), from that policy again.
        offset += lengths
            .iter()
            .find(|(b, _)| Some(*b) == st.chosen)
            .map_or(0.0, |l| l.1);
    }
    curves
}

fn lineage(curves: &[BranchCurves]) -> Figure {
    let panel = |title: &str, y_label: &str, column: &str, scale: f64, range| Panel {
        title: title.into(),
        x_label: "training episodes (lineage)".into(),
        y_label: y_label.into(),
        y_range: range,
        whole_x: false,
        lines: curves
            .iter()
            .map(|c| Line {
                label: if c.chosen {
                    format!("stage {} branch {} (chosen)", c.stage, c.branch)
                } else {
                    String::new()
                },
                points: c.series("time/episodes", c.offset, column, scale),
                colour: (c.stage as usize).saturating_sub(1),
                emphasis: c.emphasis(),
            })
            .collect(),
    };
    let pct = Some((0.0, 100.0));
    Figure {
        title: format!("Training episodes, moving mean of {WINDOW}"),
        columns: 2,
        panels: vec![
            panel(
                "return",
                "return (reward per episode)",
                "rollout/ep_rew_mean",
                1.0,
                None,
            ),
            panel(
                "success rate (SR)",
                "episodes (%)",
                "rollout/success_rate",
                100.0,
                pct,
            ),
            panel(
                "collision rate (CR)",
                "episodes (%)",
                "rollout/collision_rate",
                100.0,
                pct,
            ),
            panel(
                "timeout rate (TOR)",
                "episodes (%)",
                "rollout/timeout_rate",
                100.0,
                pct,
            ),
        ],
    }
}

fn components_per_branch(stage: u32, curves: &[&BranchCurves]) -> Figure {
    const PREFIX: &str = "rollout/ep_rew/";
    let panels = curves
        .iter()
        .map(|c| Panel {
            title: format!(
                "branch {}{}",
                c.branch,
                if c.chosen { " (chosen)" } else { "" }
            ),
            x_label: "training episodes of the branch".into(),
            y_label: "sum per episode (reward)".into(),
            y_range: None,
            whole_x: false,
            lines: c
                .table
                .header
                .iter()
                .filter_map(|h| h.strip_prefix(PREFIX).map(|n| (h, n)))
                .enumerate()
                .map(|(i, (h, n))| Line {
                    label: n.to_string(),
                    points: c.series("time/episodes", 0.0, h, 1.0),
                    colour: i,
                    emphasis: Emphasis::Normal,
                })
                .collect(),
        })
        .collect();
    Figure {
        title: format!("Stage {stage}: reward components, moving mean of {WINDOW} episodes"),
        columns: 2,
        panels,
    }
}

fn ppo(stage: u32, curves: &[&BranchCurves]) -> Figure {
    // `scale`: SB3's `entropy_loss` is minus the entropy, drawn as the entropy.
    let panel = |title: &str, y_label: &str, column: &str, scale: f64| Panel {
        title: title.into(),
        x_label: "environment steps (lineage)".into(),
        y_label: y_label.into(),
        y_range: None,
        whole_x: false,
        lines: curves
            .iter()
            .map(|c| Line {
                label: format!(
                    "branch {}{}",
                    c.branch,
                    if c.chosen { " (chosen)" } else { "" }
                ),
                points: c.series("time/total_timesteps", 0.0, column, scale),
                colour: c.branch as usize,
                emphasis: if c.chosen {
                    Emphasis::Highlight
                } else {
                    Emphasis::Normal
                },
            })
            .collect(),
    };
    Figure {
        title: format!("Stage {stage}: the learner per update"),
        columns: 2,
        panels: vec![
            panel(
                "policy loss",
                "clipped surrogate loss",
                "train/policy_gradient_loss",
                1.0,
            ),
            panel(
                "value loss",
                "value loss (reward²)",
                "train/value_loss",
                1.0,
            ),
            panel(
                "approximate KL",
                "KL divergence (nats)",
                "train/approx_kl",
                1.0,
            ),
            panel("entropy", "entropy (nats)", "train/entropy_loss", -1.0),
            panel(
                "explained variance",
                "explained variance (1)",
                "train/explained_variance",
                1.0,
            ),
            panel(
                "clip fraction",
                "clipped ratios (fraction)",
                "train/clip_fraction",
                1.0,
            ),
        ],
    }
}
