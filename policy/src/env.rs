//! The environment interface the learners train against.
//!
//! The policy crate knows nothing of any simulator: anything that produces a flat `f32`
//! observation, takes a multi-discrete action and returns a reward can be learned.

use crate::error::EnvError;

/// What one environment step reports besides the observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutcome {
    /// The reward of the transition.
    pub reward: f64,
    /// The episode ended in a terminal state (no bootstrapping past it).
    pub terminated: bool,
    /// The episode was cut short (time limit); the state is not terminal.
    pub truncated: bool,
}

impl StepOutcome {
    /// True when the episode is over for either reason.
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// A reinforcement-learning environment with a flat observation and a multi-discrete action.
///
/// Observations are written into a caller-provided buffer of length
/// [`Env::observation_len`], so stepping need not allocate. An action is one index per head,
/// `action[i] < action_dims()[i]`.
pub trait Env: Send {
    /// Length of the flat observation vector.
    fn observation_len(&self) -> usize;

    /// Number of choices of each action head (e.g. `[5, 5, 3]` for the driving policy).
    fn action_dims(&self) -> &[usize];

    /// Starts a new episode from `seed` and writes the first observation into `obs`.
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError>;

    /// Applies `action` and writes the next observation into `obs`.
    ///
    /// When the returned outcome is done, `obs` holds the final observation of the episode;
    /// the caller resets the environment before stepping it again.
    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError>;
}

impl<E: Env + ?Sized> Env for Box<E> {
    fn observation_len(&self) -> usize {
        (**self).observation_len()
    }
    fn action_dims(&self) -> &[usize] {
        (**self).action_dims()
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        (**self).reset(seed, obs)
    }
    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        (**self).step(action, obs)
    }
}
