//! The paper's three scenarios as shipped scenario files (`sim/scenarios/*.toml`),
//! embedded in the binary and parsed once.

use super::file::{self, ScenarioErrors};
use super::{Scenario, ScenarioSpec};
use crate::error::SimError;
use std::sync::OnceLock;

/// The shipped file of `scenario`.
pub fn text(scenario: Scenario) -> &'static str {
    match scenario {
        Scenario::Overtaking => include_str!("../../scenarios/overtaking.toml"),
        Scenario::Merging => include_str!("../../scenarios/merging.toml"),
        Scenario::Intersection => include_str!("../../scenarios/intersection.toml"),
    }
}

/// The name the shipped file of `scenario` goes by in messages.
pub fn file_name(scenario: Scenario) -> String {
    format!("<built-in>/{}.toml", scenario.name())
}

/// The parsed shipped file of `scenario` (parsed on first use).
pub fn spec(scenario: Scenario) -> Result<&'static ScenarioSpec, SimError> {
    static SPECS: [OnceLock<Result<ScenarioSpec, ScenarioErrors>>; 3] =
        [OnceLock::new(), OnceLock::new(), OnceLock::new()];
    SPECS[scenario as usize]
        .get_or_init(|| file::parse(text(scenario), &file_name(scenario)))
        .as_ref()
        .map_err(|e| SimError::Build(e.to_string()))
}
