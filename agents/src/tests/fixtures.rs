//! Shared test inputs: the real registry and contexts for each role.

use crate::backend::heuristic::core_names;
use crate::context::*;
use crate::glue::load_registry;
use crate::tasks::TaskMetrics;
use ogr_sandbox::Registry;
use ogr_sim::Scenario;
use std::path::PathBuf;

/// The shipped registry, loaded against the simulator's catalogue.
pub fn registry() -> Registry {
    load_registry(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"))
        .expect("the shipped registry loads against the simulator's catalogue")
}

pub fn scenario(s: Scenario) -> ScenarioInfo {
    ScenarioInfo::with_default_text(s)
}

pub fn metrics(task: &str, sr: f64, cr: f64, tor: f64) -> TaskMetrics {
    TaskMetrics {
        task: task.parse().unwrap(),
        episodes: 50,
        success_rate: sr,
        collision_rate: cr,
        timeout_rate: tor,
        off_road_rate: (1.0 - sr - cr - tor).max(0.0),
        mean_return: 10.0 * sr - 5.0,
    }
}

pub fn trajectories() -> Vec<ComponentTrajectory> {
    core_names()
        .enumerate()
        .map(|(i, n)| ComponentTrajectory {
            name: n.to_string(),
            mean: 1.0 + i as f64,
            min: 0.0,
            max: 2.0 + i as f64,
            episodes: 50,
            trend: vec![0.5, 1.0 + i as f64],
        })
        .collect()
}

pub fn reward_analyst(s: Scenario, m: Vec<TaskMetrics>) -> RewardAnalystContext {
    RewardAnalystContext {
        plan: Plan::default(),
        scenario: scenario(s),
        stage: 2,
        objective: "Balance progress and safety.".into(),
        variables: variables_of(&registry()),
        trajectories: if m.is_empty() { vec![] } else { trajectories() },
        metrics: m,
        previous_script: None,
        dialogue: vec![],
    }
}

pub fn reward_generator(
    s: Scenario,
    analysis: RewardAnalysis,
    m: Vec<TaskMetrics>,
) -> RewardGeneratorContext {
    RewardGeneratorContext {
        plan: Plan::default(),
        scenario: scenario(s),
        stage: 2,
        variables: variables_of(&registry()),
        analysis,
        trajectories: trajectories(),
        metrics: m,
        previous_script: None,
        dialogue: vec![],
    }
}

/// Every component of `script` (compiled against the shipped registry) on a default
/// frame with the variables `set` changed, by name.
pub fn component_values(script: &str, set: &[(&str, f64)]) -> Vec<(String, f64)> {
    let registry = registry();
    let mut p = ogr_sandbox::RewardProgram::compile(
        &ogr_sandbox::ScriptSource::rhai("t.rhai", script),
        &registry,
        &ogr_sandbox::Limits::default(),
    )
    .expect("compiles");
    let mut frame = ogr_sandbox::Frame::defaults(&registry);
    for (name, v) in set {
        frame.set(registry.index_of(name).expect(name), *v);
    }
    p.evaluate(&frame).expect("evaluates");
    p.components()
        .iter()
        .cloned()
        .zip(p.values().iter().copied())
        .collect()
}

pub use crate::scripted::Scripted;
