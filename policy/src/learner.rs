//! One type over the three learners, for code that picks the algorithm at run time (the
//! paper's compatibility study) or loads whatever checkpoint it is given.

use std::path::Path;

use crate::agent::{ActMode, Algorithm, Callback, TrainSummary};
use crate::checkpoint;
use crate::dqn::{Dqn, DqnConfig};
use crate::env::Env;
use crate::error::Result;
use crate::ppo::{Ppo, PpoConfig};
use crate::rollout::{EpisodeRecord, VecEnv};
use crate::sac::{Sac, SacConfig};

/// A PPO, DQN or discrete-SAC learner.
#[derive(Debug)]
pub enum Learner {
    /// Proximal policy optimisation.
    Ppo(Box<Ppo>),
    /// Double DQN.
    Dqn(Box<Dqn>),
    /// Discrete SAC.
    Sac(Box<Sac>),
}

impl Learner {
    /// A fresh learner of `algorithm` with that algorithm's paper-sized defaults
    /// ([`PpoConfig::paper`], [`DqnConfig::cleanrl`] or [`SacConfig::cleanrl`], the two
    /// off-policy ones with the paper's 256×128 hidden layers).
    pub fn with_defaults(
        algorithm: Algorithm,
        obs_len: usize,
        action_dims: &[usize],
        seed: u64,
    ) -> Result<Self> {
        Ok(match algorithm {
            Algorithm::Ppo => Learner::Ppo(Box::new(Ppo::new(
                PpoConfig::paper(),
                obs_len,
                action_dims,
                seed,
            )?)),
            Algorithm::Dqn => {
                let config = DqnConfig {
                    hidden: vec![256, 128],
                    ..DqnConfig::cleanrl()
                };
                Learner::Dqn(Box::new(Dqn::new(config, obs_len, action_dims, seed)?))
            }
            Algorithm::Sac => Learner::Sac(Box::new(Sac::new(
                SacConfig::cleanrl(),
                obs_len,
                action_dims,
                seed,
            )?)),
        })
    }

    /// Loads any checkpoint, dispatching on the algorithm recorded in it.
    pub fn load(dir: &Path) -> Result<Self> {
        Ok(match checkpoint::read_meta(dir)?.algorithm {
            Algorithm::Ppo => Learner::Ppo(Box::new(Ppo::load(dir)?)),
            Algorithm::Dqn => Learner::Dqn(Box::new(Dqn::load(dir)?)),
            Algorithm::Sac => Learner::Sac(Box::new(Sac::load(dir)?)),
        })
    }

    /// Which algorithm this is.
    pub fn algorithm(&self) -> Algorithm {
        match self {
            Learner::Ppo(_) => Algorithm::Ppo,
            Learner::Dqn(_) => Algorithm::Dqn,
            Learner::Sac(_) => Algorithm::Sac,
        }
    }

    /// Length of the observation the networks take.
    pub fn observation_len(&self) -> usize {
        match self {
            Learner::Ppo(l) => l.observation_len(),
            Learner::Dqn(l) => l.observation_len(),
            Learner::Sac(l) => l.observation_len(),
        }
    }

    /// Environment steps trained so far.
    pub fn env_steps(&self) -> u64 {
        match self {
            Learner::Ppo(l) => l.env_steps(),
            Learner::Dqn(l) => l.env_steps(),
            Learner::Sac(l) => l.env_steps(),
        }
    }

    /// One action per observation row (`(n, heads)` flat).
    pub fn act(&mut self, obs: &[f32], mode: ActMode) -> Result<Vec<usize>> {
        match self {
            Learner::Ppo(l) => l.act(obs, mode),
            Learner::Dqn(l) => l.act(obs, mode),
            Learner::Sac(l) => l.act(obs, mode),
        }
    }

    /// Trains on `envs` for up to `max_env_steps` environment steps.
    pub fn train<E: Env>(
        &mut self,
        envs: &mut VecEnv<E>,
        max_env_steps: u64,
        callback: Callback<'_>,
    ) -> Result<TrainSummary> {
        match self {
            Learner::Ppo(l) => l.train(envs, max_env_steps, callback),
            Learner::Dqn(l) => l.train(envs, max_env_steps, callback),
            Learner::Sac(l) => l.train(envs, max_env_steps, callback),
        }
    }

    /// Saves a checkpoint into directory `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        match self {
            Learner::Ppo(l) => l.save(dir),
            Learner::Dqn(l) => l.save(dir),
            Learner::Sac(l) => l.save(dir),
        }
    }

    /// An exact, independent copy.
    pub fn try_clone(&self) -> Result<Self> {
        Ok(match self {
            Learner::Ppo(l) => Learner::Ppo(Box::new(l.try_clone()?)),
            Learner::Dqn(l) => Learner::Dqn(Box::new(l.try_clone()?)),
            Learner::Sac(l) => Learner::Sac(Box::new(l.try_clone()?)),
        })
    }

    /// Plays `episodes` episodes in `envs` with actions chosen in `mode` (no learning);
    /// see [`VecEnv::run_episodes`].
    pub fn evaluate<E: Env>(
        &mut self,
        envs: &mut VecEnv<E>,
        episodes: usize,
        mode: ActMode,
    ) -> Result<Vec<EpisodeRecord>> {
        envs.run_episodes(&mut |obs| self.act(obs, mode), episodes)
    }

    /// Reseeds the learner's RNG (e.g. so that branches copied from one policy explore
    /// differently).
    pub fn reseed(&mut self, seed: u64) {
        match self {
            Learner::Ppo(l) => l.reseed(seed),
            Learner::Dqn(l) => l.reseed(seed),
            Learner::Sac(l) => l.reseed(seed),
        }
    }
}
