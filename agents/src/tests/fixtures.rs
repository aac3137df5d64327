//! Shared test inputs: the real registry and contexts for each role.

use crate::backend::heuristic::core_names;
use crate::context::*;
use crate::glue::load_registry;
use crate::tasks::TaskMetrics;
use crate::vlm::{Vlm, VlmError, VlmRequest, VlmResponse};
use ogr_sandbox::Registry;
use ogr_sim::Scenario;
use std::path::PathBuf;
use std::sync::Mutex;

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
        task: task.into(),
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

/// A backend that serves a fixed list of replies in order and keeps the requests it
/// saw: a test double for the repair loop (it is not a model and says so in its name).
pub struct Scripted {
    pub replies: Mutex<Vec<String>>,
    pub seen: Mutex<Vec<VlmRequest>>,
}

impl Scripted {
    pub fn new(replies: &[&str]) -> Self {
        Self {
            replies: Mutex::new(replies.iter().rev().map(|s| s.to_string()).collect()),
            seen: Mutex::new(Vec::new()),
        }
    }
}

impl Vlm for Scripted {
    fn call(&self, req: &VlmRequest) -> Result<VlmResponse, VlmError> {
        self.seen.lock().unwrap().push(req.clone());
        let text = self
            .replies
            .lock()
            .unwrap()
            .pop()
            .ok_or(VlmError::Config("scripted replies ran out".into()))?;
        Ok(VlmResponse {
            text,
            usage: Default::default(),
            latency: Default::default(),
        })
    }
    fn name(&self) -> String {
        "scripted-test-double".into()
    }
}
