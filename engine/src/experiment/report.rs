//! `report.md` of a run directory, with PNG plots: the story of the run stage by stage
//! (plan, branches, choice, review requests, faults) and, at the end, the evaluation
//! table of the final policy beside the untrained one.
//!
//! The plots carry no text (the PNG backend needs no font that way); the report says
//! what each axis and colour means.

use crate::memory::{Memory, MemoryError, RunId};
use crate::run_dir::RunDir;
use crate::train_config::TrainConfig;
use crate::trial::EvalTable;
use ogr_agents::glue::RegistryRecord;
use ogr_agents::tasks::TaskMetrics;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::Path;

/// Why `report.md` could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// The memory could not be read.
    #[error(transparent)]
    Memory(#[from] MemoryError),
    /// The file could not be written.
    #[error("{}: {source}", path.display())]
    Write {
        /// `report.md`.
        path: std::path::PathBuf,
        /// What failed.
        #[source]
        source: std::io::Error,
    },
}

/// A plot that could not be drawn (its message goes into the report instead).
type PlotError = DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

/// Writes `report.md` and `plots/*.png` from the memory; `eval` adds the final table
/// (final policy, untrained policy).
pub fn write(
    rd: &RunDir,
    memory: &Memory,
    run: RunId,
    eval: Option<(&EvalTable, &EvalTable)>,
) -> Result<(), ReportError> {
    let text = render(rd, memory, run, eval)?;
    let path = rd.report();
    std::fs::write(&path, text).map_err(|source| ReportError::Write { path, source })
}

/// The registry the run started with, as its `config.toml` records it.
fn registry_record(rd: &RunDir) -> Option<RegistryRecord> {
    let text = std::fs::read_to_string(rd.config()).ok()?;
    TrainConfig::from_toml(&text, "config.toml").ok()?.registry
}

/// The stage's chosen-branch figures used by the plots.
struct StagePoint {
    sr: f64,
    cr: f64,
    tor: f64,
    components: Vec<(String, f64)>,
}

fn render(
    rd: &RunDir,
    memory: &Memory,
    run: RunId,
    eval: Option<(&EvalTable, &EvalTable)>,
) -> Result<String, MemoryError> {
    let mut md = String::new();
    let runs = memory.runs()?;
    let (name, scenario) = runs
        .iter()
        .find(|r| r.0 == run)
        .map(|r| (r.1.clone(), r.2.clone()))
        .unwrap_or_default();
    let _ = writeln!(md, "# OGR run `{name}` — {scenario}\n");
    let _ = writeln!(
        md,
        "Configuration: [`config.toml`](config.toml). Memory: `memory.sqlite` (inspect with `ogr inspect {}`).\n",
        rd.root().display()
    );
    if let Some(r) = registry_record(rd) {
        let _ = writeln!(
            md,
            "Observation registry: `{}` (sha256 `{}`).\n",
            r.source, r.sha256
        );
    }
    if let Some((fin, init)) = eval {
        let _ = writeln!(md, "## Evaluation (greedy policy, same seeds)\n");
        let _ = writeln!(md, "Final policy:\n\n{}", fin.markdown("density"));
        let _ = writeln!(md, "Untrained policy:\n\n{}", init.markdown("density"));
        let t = &fin.times;
        let _ = writeln!(
            md,
            "Executor time per control step (simulation step with the MPC, plus policy inference on the steps it decides): mean {:.3} ms, max {:.3} ms over {} steps.\n",
            t.mean().as_secs_f64() * 1e3,
            t.max.as_secs_f64() * 1e3,
            t.count
        );
    }
    let statuses = memory.stage_statuses(run)?;
    let history = memory.stage_history(run)?;
    let mut points = Vec::new();
    let _ = writeln!(md, "## Stages\n");
    for st in &statuses {
        let h = history.iter().find(|h| h.stage == st.stage);
        let _ = writeln!(
            md,
            "### Stage {}{}\n",
            st.stage,
            if st.completed.is_some() {
                ""
            } else {
                " (in progress)"
            }
        );
        if let Some(h) = h {
            let _ = writeln!(md, "- reward objective: {}", h.reward_objective);
            let _ = writeln!(md, "- curriculum objective: {}\n", h.curriculum_objective);
        }
        let _ = writeln!(
            md,
            "| branch | components | test task | SR % | CR % | TOR % | target SR % | target CR % | score | episodes | status |\n|---:|---|---|---:|---:|---:|---:|---:|---:|---:|---|"
        );
        let mut b = 0;
        loop {
            let evals = memory.evaluations(run, st.stage, b)?;
            let components = memory.reward_components(run, st.stage, b)?;
            let failure = memory.branch_failure(run, st.stage, b)?;
            let episodes = memory.episode_count(run, st.stage, b)?;
            if evals.is_empty() && components.is_empty() && failure.is_none() && episodes == 0 {
                break;
            }
            let (m, score) = evals.last().cloned().unzip();
            let target =
                TaskMetrics::pooled("target", &memory.target_test(run, st.stage, Some(b))?);
            let rate = |m: &Option<TaskMetrics>, f: fn(&TaskMetrics) -> f64| {
                m.as_ref()
                    .map_or("-".into(), |m| format!("{:.0}", 100.0 * f(m)))
            };
            let status = match (&failure, st.chosen_branch == Some(b)) {
                (Some(f), _) => format!("failed: {}", f.replace('|', "/")),
                (None, true) => "**chosen**".into(),
                _ => String::new(),
            };
            let _ = writeln!(
                md,
                "| {b} | {} | {} | {} | {} | {} | {} | {} | {} | {episodes} | {status} |",
                components.join(", "),
                m.as_ref().map_or("-".into(), |m| m.task.clone()),
                rate(&m, |m| m.success_rate),
                rate(&m, |m| m.collision_rate),
                rate(&m, |m| m.timeout_rate),
                rate(&target, |m| m.success_rate),
                rate(&target, |m| m.collision_rate),
                score.flatten().map_or("-".into(), |s| format!("{s:.1}")),
            );
            b += 1;
        }
        if let Some(note) = &st.choice_note {
            let _ = writeln!(md, "\nChoice: {note}\n");
        }
        if let Some(c) = st.chosen_branch {
            if let Some((m, _)) = memory.evaluations(run, st.stage, c)?.last() {
                let comps = memory
                    .component_trajectories(run, st.stage, c, u32::MAX, 1)?
                    .into_iter()
                    .map(|t| (t.name, t.mean))
                    .collect();
                points.push(StagePoint {
                    sr: m.success_rate,
                    cr: m.collision_rate,
                    tor: m.timeout_rate,
                    components: comps,
                });
            }
        }
    }
    let reviews = memory.reviews(run)?;
    let _ = writeln!(md, "## Review requests\n");
    if reviews.is_empty() {
        let _ = writeln!(md, "None.\n");
    } else {
        let _ = writeln!(
            md,
            "| stage | branch | variable | request |\n|---:|---:|---|---|"
        );
        for r in &reviews {
            let _ = writeln!(
                md,
                "| {} | {} | `{}` | {} |",
                r.stage,
                r.branch,
                r.variable,
                r.request_id.as_deref().unwrap_or("-")
            );
        }
        let _ = writeln!(
            md,
            "\nSee them with `ogr review list`; accept one once the registry has the variable.\n"
        );
    }
    let faults = memory.faults(run)?;
    let _ = writeln!(md, "## Faults handled\n");
    if faults.is_empty() {
        let _ = writeln!(md, "None.\n");
    } else {
        for f in &faults {
            let _ = writeln!(
                md,
                "- stage {}{}: **{}** — {}",
                f.stage,
                f.branch.map_or(String::new(), |b| format!(" branch {b}")),
                f.kind,
                f.message
            );
        }
        md.push('\n');
    }
    if !points.is_empty() {
        let plots = rd.plots();
        if std::fs::create_dir_all(&plots).is_ok() {
            let _ = writeln!(md, "## Plots\n");
            let metrics: Vec<Vec<f64>> = vec![
                points.iter().map(|p| p.sr).collect(),
                points.iter().map(|p| p.cr).collect(),
                points.iter().map(|p| p.tor).collect(),
            ];
            match line_plot(&plots.join("metrics.png"), &metrics, Some((0.0, 1.0))) {
                Ok(()) => {
                    let _ = writeln!(md, "Test metrics of the chosen branch per stage (x: stage 1…{}, y: 0–100 %; green SR, red CR, orange TOR):\n\n![metrics](plots/metrics.png)\n", points.len());
                }
                Err(e) => {
                    let _ = writeln!(md, "(metrics plot failed: {e})\n");
                }
            }
            let mut names: Vec<String> = Vec::new();
            for p in &points {
                for (n, _) in &p.components {
                    if !names.contains(n) {
                        names.push(n.clone());
                    }
                }
            }
            let series: Vec<Vec<f64>> = names
                .iter()
                .map(|n| {
                    points
                        .iter()
                        .map(|p| {
                            p.components
                                .iter()
                                .find(|(m, _)| m == n)
                                .map_or(0.0, |c| c.1)
                        })
                        .collect()
                })
                .collect();
            match line_plot(&plots.join("components.png"), &series, None) {
                Ok(()) => {
                    let legend: Vec<String> = names
                        .iter()
                        .enumerate()
                        .map(|(i, n)| format!("{} {n}", COLOUR_NAMES[i % COLOURS.len()]))
                        .collect();
                    let _ = writeln!(md, "Mean per-episode reward components of the chosen branch per stage ({}), scaled to the plot:\n\n![components](plots/components.png)\n", legend.join(", "));
                }
                Err(e) => {
                    let _ = writeln!(md, "(components plot failed: {e})\n");
                }
            }
        }
    }
    Ok(md)
}

const COLOURS: [RGBColor; 8] = [
    RGBColor(0, 150, 60),
    RGBColor(210, 30, 30),
    RGBColor(240, 140, 0),
    RGBColor(30, 90, 220),
    RGBColor(140, 50, 170),
    RGBColor(0, 160, 170),
    RGBColor(120, 120, 120),
    RGBColor(170, 110, 40),
];
const COLOUR_NAMES: [&str; 8] = [
    "green", "red", "orange", "blue", "purple", "teal", "grey", "brown",
];

/// Draws each series as a line over x = 1..n; the y range is `range`, or spans all
/// series and 0.
fn line_plot(path: &Path, series: &[Vec<f64>], range: Option<(f64, f64)>) -> Result<(), PlotError> {
    let n = series.iter().map(Vec::len).max().unwrap_or(0);
    let (mut lo, mut hi) = range.unwrap_or((0.0, 0.0));
    if range.is_none() {
        for v in series.iter().flatten().filter(|v| v.is_finite()) {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    if hi - lo < 1e-9 {
        hi = lo + 1.0;
    }
    let root = BitMapBackend::new(path, (640, 360)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .margin(16)
        .build_cartesian_2d(0.8f64..(n as f64 + 0.2).max(1.2), lo..hi)?;
    // Grid: one vertical line per stage, horizontal quarters.
    for x in 1..=n {
        let x = x as f64;
        chart.draw_series(LineSeries::new([(x, lo), (x, hi)], RGBColor(225, 225, 225)))?;
    }
    for q in 0..=4 {
        let y = lo + (hi - lo) * f64::from(q) / 4.0;
        chart.draw_series(LineSeries::new(
            [(0.8, y), (n as f64 + 0.2, y)],
            if q == 0 || q == 4 {
                RGBColor(160, 160, 160)
            } else {
                RGBColor(225, 225, 225)
            },
        ))?;
    }
    for (i, s) in series.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()];
        let pts: Vec<(f64, f64)> = s
            .iter()
            .enumerate()
            .map(|(k, v)| (k as f64 + 1.0, if v.is_finite() { *v } else { 0.0 }))
            .collect();
        chart.draw_series(LineSeries::new(pts.clone(), c.stroke_width(3)))?;
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 4, c.filled())))?;
    }
    root.present()
}
