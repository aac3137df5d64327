//! The paper's stage cadence: stages, orchestrator plans, reward and curriculum rounds.

use super::error::invalid;
use super::ConfigError;
use serde::{Deserialize, Serialize};

/// The paper's cadence, in training episodes per branch.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Schedule {
    /// Training episodes of each branch over the whole run (paper: 5,000).
    pub total_episodes: u32,
    /// The orchestrator plans every this many episodes (paper: 1,000).
    pub orchestrate_every: u32,
    /// Rewards are regenerated every this many episodes: one stage (paper: 1,000).
    pub reward_every: u32,
    /// Curricula are regenerated every this many episodes within a stage (paper: 100).
    pub curriculum_every: u32,
}

impl Schedule {
    /// Number of stages (reward rounds).
    pub fn stages(&self) -> u32 {
        self.total_episodes / self.reward_every.max(1)
    }

    /// Whether the orchestrator plans at the start of `stage` (1-based).
    pub fn orchestrates_at(&self, stage: u32) -> bool {
        let start = (stage - 1) * self.reward_every;
        start.is_multiple_of(self.orchestrate_every)
    }

    pub(super) fn check(&self) -> Result<(), ConfigError> {
        let s = self;
        if s.reward_every == 0 || s.curriculum_every == 0 || s.orchestrate_every == 0 {
            return Err(invalid("schedule: every `*_every` must be at least 1"));
        }
        if s.total_episodes == 0 || !s.total_episodes.is_multiple_of(s.reward_every) {
            return Err(invalid(format!(
                "schedule.total_episodes = {} must be a positive multiple of reward_every = {}",
                s.total_episodes, s.reward_every
            )));
        }
        if !s.orchestrate_every.is_multiple_of(s.reward_every) {
            return Err(invalid(format!(
                "schedule.orchestrate_every = {} must be a multiple of reward_every = {} (the orchestrator plans at stage boundaries)",
                s.orchestrate_every, s.reward_every
            )));
        }
        if !s.reward_every.is_multiple_of(s.curriculum_every) {
            return Err(invalid(format!(
                "schedule.reward_every = {} must be a multiple of curriculum_every = {}",
                s.reward_every, s.curriculum_every
            )));
        }
        Ok(())
    }
}
