//! `report.md` of a run directory: the story of the run stage by stage (plan,
//! branches, choice, review requests, faults; the clips in [`clip_report`]), its
//! figures and learning curves (`figures`, drawn by [`plots`]) and, at the end, the
//! evaluation table of the final policy beside the untrained one. The stage loop
//! rewrites it after every stage; the experiments read runs through it.

pub mod clip_report;
mod figures;
pub mod glyphs;
pub mod plots;

use crate::memory::{Memory, MemoryError, RunId};
use crate::reward_file::RewardLanguage;
use crate::run_dir::RunDir;
use crate::train_config::TrainConfig;
use crate::trial::EvalTable;
use figures::{StageBranches, StagePoint};
use ogr_agents::tasks::{Scope, TaskMetrics};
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

/// Writes `report.md` and `plots/*.png`, `plots/*.svg` from the memory and the logs; `eval` adds the final table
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

/// What the stage handed on, for the per-stage figures: the target test (the test that
/// chose the branch, the same tasks in every stage) of the chosen branch, or of the
/// policy the stage started from when it kept that one; the chosen branch's reward
/// components in training (none when the stage kept its policy). None for a stage that
/// ran no target test or handed nothing on.
fn stage_point(
    memory: &Memory,
    run: RunId,
    stage: u32,
    chosen: Option<u32>,
) -> Result<Option<StagePoint>, MemoryError> {
    let rows = memory.target_test(run, stage, chosen)?;
    let Some(m) = TaskMetrics::pooled(Scope::Target, &rows) else {
        return Ok(None);
    };
    let components = match chosen {
        Some(c) => memory
            .component_trajectories(run, stage, c, u32::MAX, 1)?
            .into_iter()
            .map(|t| (t.name, t.mean))
            .collect(),
        None => Vec::new(),
    };
    Ok(Some(StagePoint {
        stage,
        sr: m.success_rate,
        cr: m.collision_rate,
        tor: m.timeout_rate,
        kept: chosen.is_none(),
        components,
    }))
}

/// The run's `config.toml`, when it reads.
fn recorded_config(rd: &RunDir) -> Option<TrainConfig> {
    let text = std::fs::read_to_string(rd.config()).ok()?;
    TrainConfig::from_toml(&text, "config.toml").ok()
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
    let cfg = recorded_config(rd);
    if let Some(r) = cfg.as_ref().and_then(|c| c.registry.as_ref()) {
        let _ = writeln!(
            md,
            "Observation registry: `{}` (sha256 `{}`).\n",
            r.source, r.sha256
        );
    }
    // Every switch of registry during the run, stage by stage.
    let mut before = cfg.as_ref().and_then(|c| c.registry.clone());
    for (stage, r) in memory.stage_registries(run)? {
        if before.as_ref().is_some_and(|b| *b != r) {
            let _ = writeln!(
                md,
                "From stage {stage} on, the registry read is `{}` (sha256 `{}`).\n",
                r.source, r.sha256
            );
        }
        before = Some(r);
    }
    if let Some(r) = cfg.as_ref().and_then(|c| c.reward_file.as_ref()) {
        let kept = rd.own_reward(RewardLanguage::of(Path::new(&r.source)));
        let _ = writeln!(
            md,
            "Reward: the reward file `{}` (sha256 `{}`, kept as `{}`), trained on by every branch instead of a generated reward.\n",
            r.source,
            r.sha256,
            rd.relative(&kept)
        );
    }
    if let Some((fin, init)) = eval {
        let _ = writeln!(md, "## Evaluation (greedy policy, same seeds)\n");
        let policy = rd.best_policy(memory, run)?;
        let _ = writeln!(
            md,
            "Final policy: `{}` (safetensors and `meta.json` with the observation normaliser; `ogr eval {}` evaluates it again)\n\n{}",
            rd.relative(&policy),
            rd.root().display(),
            fin.markdown("density")
        );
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
    let usage = crate::vlm_usage::usage(memory, run)?;
    let mut points = Vec::new();
    let mut stages = Vec::new();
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
            let _ = writeln!(md, "- curriculum objective: {}", h.curriculum_objective);
        }
        let _ = writeln!(
            md,
            "- agents: {}\n",
            crate::vlm_usage::stage_line(&usage, st.stage)
        );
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
                TaskMetrics::pooled(Scope::Target, &memory.target_test(run, st.stage, Some(b))?);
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
                m.as_ref().map_or("-".into(), |m| m.task.to_string()),
                rate(&m, |m| m.success_rate),
                rate(&m, |m| m.collision_rate),
                rate(&m, |m| m.timeout_rate),
                rate(&target, |m| m.success_rate),
                rate(&target, |m| m.collision_rate),
                score.flatten().map_or("-".into(), |s| format!("{s:.1}")),
            );
            b += 1;
        }
        stages.push(StageBranches {
            stage: st.stage,
            branches: b,
            chosen: st.chosen_branch,
        });
        if let Some(note) = &st.choice_note {
            let _ = writeln!(md, "\nChoice: {note}\n");
        }
        md.push_str(&clip_report::section(rd, memory, run, st.stage)?);
        if let Some(p) = stage_point(memory, run, st.stage, st.chosen_branch)? {
            points.push(p);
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
    let _ = writeln!(md, "## Agent calls\n");
    if usage.is_empty() {
        let _ = writeln!(md, "None.\n");
    } else {
        let _ = writeln!(
            md,
            "Per stage and role: the backend (and model) that answered, calls (first asks and repair rounds), repairs, backend errors, fallbacks, the largest prompt in characters and the tokens the backend counted.\n"
        );
        md.push_str(&crate::vlm_usage::table(&usage));
        md.push('\n');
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
    md.push_str(&figures::section(rd, &points, &stages));
    Ok(md)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(sr: f64) -> TaskMetrics {
        TaskMetrics {
            task: "high/mode1".parse().unwrap(),
            episodes: 20,
            success_rate: sr,
            collision_rate: 1.0 - sr,
            timeout_rate: 0.0,
            off_road_rate: 0.0,
            mean_return: 0.0,
        }
    }

    /// The per-stage figure draws the target test of what each stage handed on — the
    /// chosen branch's, or the kept parent's — never a branch's own in-training test.
    #[test]
    fn the_stage_figure_reads_the_target_test_of_what_each_stage_handed_on() {
        let dir = tempfile::tempdir().unwrap();
        let memory = Memory::open(&dir.path().join("memory.sqlite")).unwrap();
        let run = memory.start_run("r", "overtaking", 7, "").unwrap();
        // Stage 1 chose branch 0: in-training test 100 %, target test 45 %.
        memory
            .record_evaluation(run, 1, 0, &metrics(1.0), None)
            .unwrap();
        memory
            .record_target_test(run, 1, Some(0), &[metrics(0.45)], &[])
            .unwrap();
        memory.record_choice(run, 1, 0).unwrap();
        // Stage 2 picked branch 1 (target 50 %) but kept its parent (target 60 %).
        memory
            .record_evaluation(run, 2, 1, &metrics(0.1), None)
            .unwrap();
        memory
            .record_target_test(run, 2, Some(1), &[metrics(0.5)], &[])
            .unwrap();
        memory
            .record_target_test(run, 2, None, &[metrics(0.6)], &[])
            .unwrap();
        let one = stage_point(&memory, run, 1, Some(0)).unwrap().unwrap();
        assert_eq!((one.sr, one.kept), (0.45, false));
        let two = stage_point(&memory, run, 2, None).unwrap().unwrap();
        assert_eq!((two.sr, two.kept), (0.6, true));
        assert!(two.components.is_empty());
        // A stage without a target test has no point.
        assert!(stage_point(&memory, run, 3, None).unwrap().is_none());
    }
}
