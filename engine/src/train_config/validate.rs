//! The values a run cannot start with, refused with the field and the bound.

use super::error::invalid;
use super::{ConfigError, TrainConfig, MAX_DECISION_INTERVAL, MAX_TEST_EPISODES};
use ogr_agents::Role;

impl TrainConfig {
    /// Checks the values a run cannot start with.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let target = self.target()?;
        if let Some(text) = &self.scenario_file {
            let spec = ogr_sim::scenario::file::parse(text, "scenario_file")
                .map_err(|e| invalid(e.to_string().trim_end().to_string()))?;
            if spec.kind() != target.scenario {
                return Err(invalid(format!(
                    "scenario_file `{}` is of the {} family, but scenario = \"{}\"",
                    spec.name,
                    spec.kind(),
                    self.scenario
                )));
            }
            if target.tasks().is_empty() {
                return Err(invalid(format!(
                    "scenario_file `{}` lists no task of scenario = \"{}\"",
                    spec.name, self.scenario
                )));
            }
        }
        self.schedule.check()?;
        let positive = [
            ("branches", self.branches as usize),
            ("envs_per_branch", self.envs_per_branch),
            ("test_episodes", self.test_episodes as usize),
            ("frames_per_clip", self.frames_per_clip),
            ("clip_stride", self.clip_stride),
            ("eval_episodes", self.eval_episodes as usize),
            ("decision_interval", self.decision_interval),
        ];
        for (field, v) in positive {
            if v == 0 {
                return Err(invalid(format!("{field} must be at least 1")));
            }
        }
        if self.decision_interval > MAX_DECISION_INTERVAL {
            return Err(invalid(format!(
                "decision_interval = {} exceeds {MAX_DECISION_INTERVAL} simulation steps",
                self.decision_interval
            )));
        }
        if self.target_test_episodes > MAX_TEST_EPISODES {
            return Err(invalid(format!(
                "target_test_episodes = {} exceeds {MAX_TEST_EPISODES}",
                self.target_test_episodes
            )));
        }
        if self.keep_parent && self.target_test_episodes == 0 {
            return Err(invalid(
                "keep_parent = true needs a target test: set target_test_episodes to at least 1",
            ));
        }
        if self.clips_per_branch > self.test_episodes {
            return Err(invalid(format!(
                "clips_per_branch = {} exceeds test_episodes = {}",
                self.clips_per_branch, self.test_episodes
            )));
        }
        let roles = std::iter::once(None).chain(Role::ALL.map(Some));
        for role in roles {
            let (tokens, chars) = match role {
                Some(r) => (self.vlm.max_tokens.get(r), self.vlm.prompt_chars.get(r)),
                None => (self.vlm.max_tokens.default, self.vlm.prompt_chars.default),
            };
            let name = role.map_or("default", Role::name);
            if tokens == 0 {
                return Err(invalid(format!("vlm.max_tokens.{name} must be at least 1")));
            }
            if chars == 0 {
                return Err(invalid(format!(
                    "vlm.prompt_chars.{name} must be at least 1"
                )));
            }
        }
        for (field, v) in [
            ("branch_cpus", self.branch_cpus),
            ("branch_gpus", self.branch_gpus),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(format!(
                    "{field} = {v} is not a non-negative number"
                )));
            }
        }
        if !(self.temperature.is_finite() && self.temperature >= 0.0) {
            return Err(invalid(format!(
                "temperature = {} is not a non-negative number",
                self.temperature
            )));
        }
        Ok(())
    }
}
