//! The story of a run, stage by stage, read from its memory and configuration: each
//! stage's plan and analyses, every branch's reward, curriculum, tests and failure, the
//! choice, review requests, faults and the backend's usage (`ogr inspect`).

use crate::memory::Memory;
use crate::run_dir::RunDir;
use crate::stage_loop::{self, TrainError};
use ogr_agents::tasks::{Scope, TaskMetrics};
use ogr_agents::Role;
use std::fmt::Write as _;
use std::path::Path;

/// `writeln!` into the story (a `String` never fails to take a line).
macro_rules! w {
    ($o:expr) => {{
        let _ = writeln!($o);
    }};
    ($o:expr, $($arg:tt)*) => {{
        let _ = writeln!($o, $($arg)*);
    }};
}

fn show(v: &serde_json::Value, key: &str) -> String {
    match v.get(key) {
        Some(serde_json::Value::String(s)) => s.clone(),
        Some(other) => other.to_string(),
        None => String::new(),
    }
}

/// The story of the run in `dir`, stage by stage: what `ogr inspect` prints.
pub fn tell(dir: &Path) -> Result<String, TrainError> {
    let rd = RunDir::new(dir);
    if !rd.memory().exists() {
        return Err(TrainError::NotARun(dir.to_path_buf()));
    }
    let memory = Memory::open(&rd.memory())?;
    let run = stage_loop::the_run(&memory, dir)?;
    let cfg = stage_loop::read_config(dir)?;
    let mut out = String::new();
    let o = &mut out;
    w!(
        o,
        "run {} — {}, seed {}, {} stage(s) × {} branch(es)\n",
        dir.display(),
        cfg.scenario,
        cfg.seed,
        cfg.schedule.stages(),
        cfg.branches
    );
    if let Some(r) = &cfg.reward_file {
        w!(
            o,
            "reward file {} (sha256 {}): every branch trains on it\n",
            r.source,
            r.sha256
        );
    }
    let history = memory.stage_history(run)?;
    let usage = crate::vlm_usage::usage(&memory, run)?;
    for st in memory.stage_statuses(run)? {
        let s = st.stage;
        w!(
            o,
            "== stage {s}{}",
            if st.completed.is_some() {
                ""
            } else {
                " (not completed)"
            }
        );
        if let Some(h) = history.iter().find(|h| h.stage == s) {
            w!(o, "plan: reward — {}", h.reward_objective);
            w!(o, "      curriculum — {}", h.curriculum_objective);
        }
        for (_, _, v) in memory.parsed_answers(run, s, Role::RewardAnalyst)? {
            w!(o, "reward analysis: {}", show(&v, "diagnosis"));
        }
        for (_, _, v) in memory
            .parsed_answers(run, s, Role::CurriculumAnalyst)?
            .into_iter()
            .take(1)
        {
            w!(
                o,
                "curriculum analysis: {} (verdict {})",
                show(&v, "assessment"),
                show(&v, "verdict")
            );
        }
        for b in 0..cfg.branches {
            let comps = memory.reward_components(run, s, b)?;
            let curriculum = memory.curriculum(run, s, b)?;
            let evals = memory.evaluations(run, s, b)?;
            let failure = memory.branch_failure(run, s, b)?;
            if comps.is_empty() && curriculum.is_empty() && failure.is_none() {
                continue;
            }
            let tasks: Vec<String> = curriculum
                .iter()
                .map(|t| format!("{} {:.2}", t.task, t.weight))
                .collect();
            w!(
                o,
                "branch {b}: reward [{}], curriculum [{}]",
                comps.join(", "),
                tasks.join(", ")
            );
            if let Some((m, score)) = evals.last() {
                w!(
                    o,
                    "  test on {}: SR {:.0}% CR {:.0}% TOR {:.0}% over {} episodes, mean score {}",
                    m.task,
                    100.0 * m.success_rate,
                    100.0 * m.collision_rate,
                    100.0 * m.timeout_rate,
                    m.episodes,
                    score.map_or("-".into(), |s| format!("{s:.1}"))
                );
            }
            let target = memory.target_test(run, s, Some(b))?;
            if let Some(t) = TaskMetrics::pooled(Scope::Target, &target) {
                w!(
                    o,
                    "  target test: SR {:.0}% CR {:.0}% TOR {:.0}% over {} episodes of {} task(s)",
                    100.0 * t.success_rate,
                    100.0 * t.collision_rate,
                    100.0 * t.timeout_rate,
                    t.episodes,
                    target.len()
                );
            }
            if let Some(f) = failure {
                w!(o, "  failed: {f}");
            }
        }
        match st.chosen_branch {
            Some(c) => w!(
                o,
                "choice: branch {c} — {}",
                st.choice_note.unwrap_or_default()
            ),
            None => w!(o, "choice: none — {}", st.choice_note.unwrap_or_default()),
        }
        for r in memory.reviews(run)?.iter().filter(|r| r.stage == s) {
            w!(
                o,
                "review request: branch {} wants `{}` ({})",
                r.branch,
                r.variable,
                r.request_id.as_deref().unwrap_or("not filed")
            );
        }
        for f in memory.faults(run)?.iter().filter(|f| f.stage == s) {
            w!(
                o,
                "fault{}: {} — {}",
                f.branch.map_or(String::new(), |b| format!(" (branch {b})")),
                f.kind,
                f.message
            );
        }
        w!(o, "{}", crate::vlm_usage::stage_line(&usage, s));
        for u in usage.iter().filter(|u| u.stage == s) {
            w!(
                o,
                "  {:<21} {} call(s), {} repair(s), {} fallback(s), {} error(s), largest prompt {} chars, {}",
                u.role.map_or("all", Role::name),
                u.calls,
                u.repairs,
                u.fallbacks,
                u.errors,
                u.max_prompt_chars,
                u.tokens()
            );
        }
        w!(o);
    }
    Ok(out)
}
