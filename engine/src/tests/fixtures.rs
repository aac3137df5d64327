//! Shared test inputs: the shipped registry and a scenario as the agents see it.

use ogr_agents::context::ScenarioInfo;
use ogr_agents::glue::sim_catalogue;
use ogr_sandbox::Registry;
use ogr_sim::Scenario;
use std::path::PathBuf;

/// The shipped registry, loaded against the simulator's catalogue.
pub fn registry() -> Registry {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml");
    Registry::load(&path, &sim_catalogue())
        .expect("the shipped registry loads against the simulator's catalogue")
}

pub fn scenario(s: Scenario) -> ScenarioInfo {
    ScenarioInfo::new(s, ScenarioInfo::default_text(s))
}
