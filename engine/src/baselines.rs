//! What the baselines use instead of agents: the expert reward (a hand-written Rhai
//! script, `engine/rewards/expert.rhai`, with unit cases beside it), the fixed task
//! distributions (the target task; the paper's expert curriculum) and the fixed plan of
//! the methods without an orchestrator.

use ogr_agents::context::Plan;
use ogr_agents::tasks::{Curriculum, TaskWeight};
use ogr_sim::Task;

/// The expert reward's text.
pub const EXPERT_REWARD: &str = include_str!("../rewards/expert.rhai");

/// The expert reward's unit cases (TOML, see `ogr reward test`).
pub const EXPERT_REWARD_CASES: &str = include_str!("../rewards/expert.cases.toml");

/// A curriculum of fixed weights.
pub fn fixed_curriculum(weights: &[(Task, f64)]) -> Curriculum {
    Curriculum {
        tasks: weights
            .iter()
            .map(|(t, w)| TaskWeight {
                task: *t,
                weight: *w,
            })
            .collect(),
    }
}

/// The plan of every stage of a method without an orchestrator (and the fallback when
/// the orchestrator gives no usable answer on the first stage): objectives in words,
/// no diagnosis, reward changes, pace or focus tasks.
pub fn fixed_plan() -> Plan {
    Plan {
        reward_objective: "Reach the goal safely and efficiently: progress, safe gaps, no collisions, smooth control.".into(),
        curriculum_objective: "Start on the easiest tasks and advance as the success rate allows.".into(),
        // No directives: each analyst works from its own reading of the metrics.
        ..Plan::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ogr_sandbox::cases::{parse_cases, run_cases};
    use ogr_sandbox::{Limits, RewardProgram, ScriptSource};

    #[test]
    fn the_expert_reward_passes_its_unit_cases() {
        let registry = ogr_agents::glue::load_registry(
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
        )
        .unwrap();
        let src = ScriptSource::rhai("expert.rhai", EXPERT_REWARD);
        let mut program = RewardProgram::compile(&src, &registry, &Limits::default()).unwrap();
        let cases = parse_cases(EXPERT_REWARD_CASES, "expert.cases.toml").unwrap();
        let report = run_cases(&mut program, &registry, &cases);
        assert!(report.len() >= 8);
        for r in &report {
            assert!(r.passed(), "{r:?}");
        }
    }
}
