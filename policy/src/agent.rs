//! Types shared by every learner: algorithm names, acting modes, training progress.

use std::ops::ControlFlow;

use serde::{Deserialize, Serialize};

use crate::rollout::ReturnWindow;

/// The learning algorithm behind a policy (recorded in checkpoints).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algorithm {
    /// Proximal policy optimisation, [`crate::ppo::Ppo`].
    Ppo,
    /// Double DQN, [`crate::dqn::Dqn`].
    Dqn,
    /// Discrete soft actor-critic, [`crate::sac::Sac`].
    Sac,
}

impl std::fmt::Display for Algorithm {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Algorithm::Ppo => "ppo",
            Algorithm::Dqn => "dqn",
            Algorithm::Sac => "sac",
        })
    }
}

/// How a policy chooses actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActMode {
    /// The most likely action (greedy in Q for DQN); deterministic, for evaluation.
    Greedy,
    /// The behaviour policy: a draw from the policy (ε-greedy for DQN), from the learner's
    /// seeded RNG.
    Sample,
}

/// A snapshot handed to the training callback after every iteration (PPO: one rollout and
/// update; DQN/SAC: one step of all environments that finished an episode or a log period).
#[derive(Debug, Clone, Copy)]
pub struct Progress<'a> {
    /// Environment steps taken by this learner so far (over all calls to `train`).
    pub env_steps: u64,
    /// Environment steps taken in the current call to `train`.
    pub call_env_steps: u64,
    /// Gradient updates applied so far.
    pub updates: u64,
    /// Returns of the most recent episodes.
    pub returns: &'a ReturnWindow,
    /// Algorithm-specific figures of the last update (losses, entropy, ε, α, ...).
    pub stats: &'a [(&'static str, f64)],
    /// Time spent in gradient updates since the last report.
    pub update_time: std::time::Duration,
}

impl Progress<'_> {
    /// Mean return of the last `n` finished episodes, once `n` have finished.
    pub fn mean_return_last(&self, n: usize) -> Option<f64> {
        self.returns.mean_last(n)
    }
}

/// The training callback: return `ControlFlow::Break(())` to stop early.
pub type Callback<'a> = &'a mut dyn FnMut(&Progress<'_>) -> ControlFlow<()>;

/// A callback that never stops training.
pub fn keep_going(_: &Progress<'_>) -> ControlFlow<()> {
    ControlFlow::Continue(())
}

/// What a call to `train` did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainSummary {
    /// Environment steps taken in this call.
    pub env_steps: u64,
    /// Episodes finished in this call.
    pub episodes: u64,
    /// The callback asked to stop before the step budget was spent.
    pub stopped_early: bool,
    /// Mean return of the last 20 episodes at the end, if 20 have finished.
    pub mean_return_last_20: Option<f64>,
}

/// Checks a flat observation batch and returns the number of rows.
pub(crate) fn batch_rows(obs: &[f32], obs_len: usize) -> crate::error::Result<usize> {
    if obs_len == 0 || obs.is_empty() || !obs.len().is_multiple_of(obs_len) {
        return Err(crate::error::config_err!(
            "observation batch of {} values is not a whole number of rows of {obs_len}",
            obs.len()
        ));
    }
    Ok(obs.len() / obs_len)
}
