//! Shared test inputs: the shipped registry.

use ogr_agents::glue::load_registry;
use ogr_sandbox::Registry;
use std::path::Path;

/// The shipped registry, loaded against the simulator's catalogue.
pub fn registry() -> Registry {
    load_registry(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"))
        .expect("the shipped registry loads")
}

/// A trial episode of `task` with seed `seed` that ended in `outcome` (summary numbers
/// left neutral).
pub fn episode(task: &str, outcome: ogr_sim::Outcome, seed: u64) -> crate::trial::TrialEpisode {
    let task: ogr_sim::Task = task.parse().expect("a task name");
    crate::trial::TrialEpisode {
        task,
        seed,
        outcome,
        info: ogr_agents::context::ClipInfo {
            branch: 0,
            task,
            outcome,
            steps: 1,
            mean_speed_ratio: 0.0,
            min_ttc: 10.0,
            mean_abs_jerk: 0.0,
            lane_changes: 0,
            progress_ratio: 0.0,
            behaviour: ogr_agents::behaviour::BehaviourSummary::default(),
        },
    }
}
