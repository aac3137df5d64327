//! ogr-policy: the reinforcement-learning executor of OGR.
//!
//! PPO (the paper's default learner), double DQN and discrete SAC, written with candle on
//! the CPU and generic over a small environment trait, [`Env`]: a flat `f32` observation
//! written into the caller's buffer, a multi-discrete action (one index per head), a reward
//! and terminated / truncated flags. The crate knows nothing of the driving simulator or of
//! the reward sandbox; the engine implements [`Env`] for its world.
//!
//! * [`Ppo`] with [`PpoConfig::paper`] (the paper's hyperparameters),
//!   [`PpoConfig::cleanrl`] (CleanRL's) and [`PpoConfig::cartpole`] (tuned for the test);
//! * [`Dqn`] and [`Sac`] over the joint action, for the paper's compatibility study;
//! * [`VecEnv`]: `N` environments stepped on worker threads, observations batched for one
//!   forward pass, every episode seed derived from one master seed;
//! * checkpoints (`save` / `load`: `model.safetensors` + `meta.json`) and exact copies
//!   (`try_clone`) for branching a stage from the current best policy;
//! * [`CartPole`], Gymnasium's CartPole-v1, the reference problem.
//!
//! Every random draw (weights, actions, minibatches, episode seeds) comes from seeded
//! ChaCha8 generators on the host, so a run is reproducible, whatever the thread count.
//!
//! Performance: use a fast allocator in the binary (mimalloc makes small-tensor training
//! about 1.7× faster) and, for networks this small, `RAYON_NUM_THREADS=1` (candle's gemm
//! otherwise spreads each small matmul over threads, which costs more than it saves on a
//! 2-core machine). `cargo bench -p ogr-policy` prints the figures, see [`mod@bench`].
//!
//! ```
//! use ogr_policy::{agent::keep_going, ActMode, CartPole, Ppo, PpoConfig, VecEnv};
//! # fn main() -> ogr_policy::Result<()> {
//! let envs = (0..4).map(|_| CartPole::new()).collect();
//! let mut envs = VecEnv::new(envs, 1)?.with_workers(2);
//! let mut ppo = Ppo::new(PpoConfig::cleanrl(), 4, &[2], 1)?;
//! ppo.train(&mut envs, 1_024, &mut keep_going)?;
//!
//! let action = ppo.act(&[0.0, 0.0, 0.01, 0.0], ActMode::Greedy)?; // one row in, one action out
//! let dir = std::env::temp_dir().join("ogr-policy-doc-example");
//! ppo.save(&dir)?;
//! let mut restored = Ppo::load(&dir)?;
//! assert_eq!(restored.act(&[0.0, 0.0, 0.01, 0.0], ActMode::Greedy)?, action);
//! let _branch = ppo.try_clone()?; // an exact, independent copy to train a branch from
//! # std::fs::remove_dir_all(&dir).ok();
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod agent;
pub mod bench;
pub mod cartpole;
pub mod checkpoint;
pub(crate) mod dense;
pub mod distributions;
pub mod dqn;
pub mod env;
pub mod error;
pub mod gae;
pub(crate) mod host_mlp;
pub mod kernels;
pub mod learner;
pub mod nets;
pub mod normalize;
pub mod onnx;
pub mod optim;
pub mod ppo;
pub(crate) mod ppo_loss;
pub mod replay;
pub mod rollout;
pub mod sac;
pub mod update_threads;

pub use agent::{ActMode, Algorithm, Progress, TrainSummary};
pub use cartpole::CartPole;
pub use dqn::{Dqn, DqnConfig};
pub use env::{Env, StepOutcome};
pub use error::{EnvError, PolicyError, Result};
pub use learner::Learner;
pub use ppo::{Ppo, PpoConfig, UpdateStats};
pub use replay::OffPolicyConfig;
pub use rollout::{EpisodeRecord, VecEnv};
pub use sac::{Sac, SacConfig};
