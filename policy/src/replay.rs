//! The replay buffer and what DQN and discrete SAC share besides it: the state every
//! off-policy learner keeps beside its networks (shapes, schedule, RNG, counters, and
//! what of it a checkpoint records), and the off-policy training loop.

use std::ops::ControlFlow;

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::agent::{ActMode, Algorithm, Callback, Progress, TrainSummary};
use crate::checkpoint::{self, CheckpointMeta, Loaded};
use crate::distributions::JointAction;
use crate::env::Env;
use crate::error::Result;
use crate::nets::layer_sizes;
use crate::rollout::{ReturnWindow, StepBatch, VecEnv};

/// A fixed-capacity ring of transitions `(obs, joint action, reward, next obs, terminated)`.
#[derive(Debug, Clone)]
pub struct ReplayBuffer {
    capacity: usize,
    obs_len: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    actions: Vec<u32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    len: usize,
    pos: usize,
}

/// A sampled minibatch, on the host.
#[derive(Debug, Clone, Default)]
pub struct ReplayBatch {
    /// `(batch, obs_len)` observations.
    pub obs: Vec<f32>,
    /// `(batch, obs_len)` next observations (the final one when the episode ended).
    pub next_obs: Vec<f32>,
    /// Joint action indices.
    pub actions: Vec<u32>,
    /// Rewards.
    pub rewards: Vec<f32>,
    /// 1.0 where the transition ended in a terminal state (no bootstrap), else 0.0.
    pub terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// An empty buffer for `capacity` transitions of observations of length `obs_len`.
    pub fn new(capacity: usize, obs_len: usize) -> Self {
        let capacity = capacity.max(1);
        ReplayBuffer {
            capacity,
            obs_len,
            obs: vec![0.0; capacity * obs_len],
            next_obs: vec![0.0; capacity * obs_len],
            actions: vec![0; capacity],
            rewards: vec![0.0; capacity],
            terminated: vec![false; capacity],
            len: 0,
            pos: 0,
        }
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores one transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        action: usize,
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
    ) {
        let (p, l) = (self.pos, self.obs_len);
        self.obs[p * l..(p + 1) * l].copy_from_slice(obs);
        self.next_obs[p * l..(p + 1) * l].copy_from_slice(next_obs);
        self.actions[p] = action as u32;
        self.rewards[p] = reward;
        self.terminated[p] = terminated;
        self.pos = (p + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Draws `batch` transitions uniformly (with replacement) into `out`.
    pub fn sample(&self, batch: usize, rng: &mut impl Rng, out: &mut ReplayBatch) {
        let l = self.obs_len;
        out.obs.clear();
        out.next_obs.clear();
        out.actions.clear();
        out.rewards.clear();
        out.terminated.clear();
        for _ in 0..batch {
            let i = rng.random_range(0..self.len.max(1));
            out.obs.extend_from_slice(&self.obs[i * l..(i + 1) * l]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * l..(i + 1) * l]);
            out.actions.push(self.actions[i]);
            out.rewards.push(self.rewards[i]);
            out.terminated
                .push(if self.terminated[i] { 1.0 } else { 0.0 });
        }
    }
}

/// When an off-policy learner collects and learns.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Schedule {
    /// Environment steps of uniformly random actions before learning starts.
    pub learning_starts: u64,
    /// Learn after every this many steps of all environments.
    pub train_frequency: u64,
    /// Gradient steps each time it learns.
    pub gradient_steps: usize,
}

/// The settings every off-policy learner has beside its networks and its algorithm's
/// own: the replay buffer and minibatch, the discount, the target networks' updates and
/// when it collects and learns (flattened into [`crate::DqnConfig`] and
/// [`crate::SacConfig`], so their files read as before).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OffPolicyConfig {
    /// Replay capacity (transitions).
    pub buffer_size: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Discount factor γ.
    pub gamma: f64,
    /// Target update rate (1.0: a hard copy).
    pub tau: f64,
    /// Update the targets every this many gradient steps.
    pub target_update_interval: u64,
    /// Environment steps of random actions before learning.
    pub learning_starts: u64,
    /// Learn after every this many steps of all environments.
    pub train_frequency: u64,
    /// Gradient steps each time it learns.
    pub gradient_steps: usize,
    /// Gradient-norm limit (≤ 0: none).
    pub max_grad_norm: f64,
}

impl OffPolicyConfig {
    /// When a learner with these settings collects and learns.
    fn schedule(&self) -> Schedule {
        Schedule {
            learning_starts: self.learning_starts,
            train_frequency: self.train_frequency,
            gradient_steps: self.gradient_steps,
        }
    }
}

/// State every off-policy learner keeps beside its networks.
#[derive(Debug, Clone)]
pub(crate) struct OffPolicyState {
    /// Observation length the networks take.
    pub obs_len: usize,
    /// The joint action over the heads.
    pub joint: JointAction,
    /// When it collects and learns.
    pub schedule: Schedule,
    pub replay: ReplayBuffer,
    pub rng: ChaCha8Rng,
    pub env_steps: u64,
    pub updates: u64,
    pub returns: ReturnWindow,
    pub stats: Vec<(&'static str, f64)>,
}

impl OffPolicyState {
    /// A fresh state: an empty replay buffer of the configured size, no steps, no
    /// updates.
    pub fn new(
        obs_len: usize,
        joint: JointAction,
        config: &OffPolicyConfig,
        rng: ChaCha8Rng,
    ) -> Self {
        OffPolicyState {
            obs_len,
            joint,
            schedule: config.schedule(),
            replay: ReplayBuffer::new(config.buffer_size, obs_len),
            rng,
            env_steps: 0,
            updates: 0,
            returns: ReturnWindow::new(100),
            stats: Vec::new(),
        }
    }

    /// One action per head for each joint action, `(n, heads)` flat.
    pub fn heads(&self, joint_actions: &[usize]) -> Vec<usize> {
        let heads = self.joint.dims().len();
        let mut out = vec![0; joint_actions.len() * heads];
        for (j, o) in joint_actions.iter().zip(out.chunks_mut(heads)) {
            self.joint.decode(*j, o);
        }
        out
    }

    /// The checkpoint metadata of a learner of `algorithm` with `config` in this state.
    pub fn meta<C: Serialize>(&self, algorithm: Algorithm, config: &C) -> Result<CheckpointMeta> {
        CheckpointMeta::new(
            algorithm,
            self.obs_len,
            self.joint.dims(),
            self.env_steps,
            self.updates,
            config,
            &self.rng,
        )
    }

    /// Takes the RNG position and counters of a loaded checkpoint (its replay buffer
    /// stays empty: checkpoints do not record it).
    pub fn restore(&mut self, loaded: &Loaded) -> Result<()> {
        self.rng = loaded.rng()?;
        self.env_steps = loaded.meta.env_steps;
        self.updates = loaded.meta.updates;
        Ok(())
    }
}

/// Reads the checkpoint of an off-policy learner of `algorithm` in `dir` and builds a
/// fresh learner from its recorded config and shapes with `build` (`new`), to restore
/// the weights into. First it checks that the file holds each of `nets` as an MLP of
/// the sizes the config (`hidden` of it) makes, so a corrupt metadata file cannot make
/// it allocate more than the weights file holds.
pub(crate) fn load_checked<C: DeserializeOwned, L>(
    dir: &std::path::Path,
    algorithm: Algorithm,
    nets: &[&str],
    hidden: impl Fn(&C) -> &[usize],
    build: impl FnOnce(C, usize, &[usize], u64) -> Result<L>,
) -> Result<(Loaded, L)> {
    let loaded = checkpoint::load(dir, algorithm)?;
    let config: C = loaded.config()?;
    let meta = &loaded.meta;
    let joint =
        JointAction::new(&meta.action_dims).map_err(|e| checkpoint::in_checkpoint(dir, e))?;
    let sizes = layer_sizes(meta.observation_len, hidden(&config), joint.size());
    for net in nets {
        loaded.expect_mlp(net, &sizes)?;
    }
    let learner = build(config, meta.observation_len, &meta.action_dims, 0)
        .map_err(|e| checkpoint::in_checkpoint(dir, e))?;
    Ok((loaded, learner))
}

/// The public methods every off-policy learner has in the same form (over its `state`
/// and `config` fields and its `groups` method), written once for [`crate::Dqn`] and
/// [`crate::Sac`]: `impl Dqn { off_policy_methods!(Algorithm::Dqn); … }`.
macro_rules! off_policy_methods {
    ($algorithm:expr) => {
        /// Environment steps trained so far.
        pub fn env_steps(&self) -> u64 {
            self.state.env_steps
        }

        /// Gradient steps so far.
        pub fn updates(&self) -> u64 {
            self.state.updates
        }

        /// Reseeds the RNG behind exploration and minibatches (e.g. so that branches
        /// copied from one policy explore differently).
        pub fn reseed(&mut self, seed: u64) {
            self.state.rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        }

        /// One action per observation row, `(n, heads)` flat: the greedy one, or one of
        /// the behaviour policy (ε-greedy for DQN, a draw from the actor for SAC).
        pub fn act(&mut self, obs: &[f32], mode: crate::ActMode) -> crate::Result<Vec<usize>> {
            let joint = crate::replay::OffPolicy::joint_actions(self, obs, mode)?;
            Ok(self.state.heads(&joint))
        }

        /// Saves networks, optimiser state, config and counters (not the replay buffer).
        pub fn save(&self, dir: &std::path::Path) -> crate::Result<()> {
            let meta = self.state.meta($algorithm, &self.config)?;
            crate::checkpoint::save(dir, meta, &self.groups())
        }

        /// Trains on `envs` for up to `max_env_steps` environment steps.
        pub fn train<E: crate::Env>(
            &mut self,
            envs: &mut crate::VecEnv<E>,
            max_env_steps: u64,
            callback: crate::agent::Callback<'_>,
        ) -> crate::Result<crate::TrainSummary> {
            crate::replay::train_off_policy(self, envs, max_env_steps, callback)
        }
    };
}
pub(crate) use off_policy_methods;

/// The algorithm-specific half of an off-policy learner.
pub(crate) trait OffPolicy {
    fn state(&mut self) -> &mut OffPolicyState;
    /// One joint action per observation row of `obs`: the greedy one, or one of the
    /// behaviour policy.
    fn joint_actions(&mut self, obs: &[f32], mode: ActMode) -> Result<Vec<usize>>;
    /// One gradient step from the replay buffer.
    fn learn(&mut self) -> Result<()>;
}

/// Collects transitions into the replay buffer and learns on the schedule, reporting to
/// `callback` whenever episodes finish.
pub(crate) fn train_off_policy<L: OffPolicy, E: Env>(
    learner: &mut L,
    envs: &mut VecEnv<E>,
    max_env_steps: u64,
    callback: Callback<'_>,
) -> Result<TrainSummary> {
    let state = learner.state();
    let (joint, obs_len, schedule) = (state.joint.clone(), state.obs_len, state.schedule);
    envs.check_shapes(obs_len, joint.dims())?;
    let n = envs.len();
    let heads = joint.dims().len();
    let start_steps = learner.state().env_steps;
    let start_episodes = learner.state().returns.episodes();
    let mut prev_obs = vec![0.0; n * obs_len];
    let mut head_actions = vec![0usize; n * heads];
    let mut out = StepBatch::default();
    let mut vector_steps = 0u64;
    let mut stopped_early = false;
    let mut update_time = std::time::Duration::ZERO;
    envs.drain_episodes();
    while learner.state().env_steps - start_steps < max_env_steps {
        // 1. Act: uniformly at random until learning starts, then the behaviour policy.
        prev_obs.copy_from_slice(envs.observations());
        let joint_actions = if learner.state().env_steps < schedule.learning_starts {
            let rng = &mut learner.state().rng;
            (0..n).map(|_| rng.random_range(0..joint.size())).collect()
        } else {
            learner.joint_actions(&prev_obs, ActMode::Sample)?
        };
        for (j, out) in joint_actions.iter().zip(head_actions.chunks_mut(heads)) {
            joint.decode(*j, out);
        }
        // 2. Step every environment and store the transitions (the final observation
        //    where an episode ended; only true terminations stop the bootstrap).
        envs.step(&head_actions, &mut out)?;
        let next = envs.observations();
        let state = learner.state();
        for (e, (o, &action)) in out.outcomes.iter().zip(&joint_actions).enumerate() {
            let rows = e * obs_len..(e + 1) * obs_len;
            let next_row = if o.done() {
                &out.final_obs[rows.clone()]
            } else {
                &next[rows.clone()]
            };
            state.replay.push(
                &prev_obs[rows],
                action,
                o.reward as f32,
                next_row,
                o.terminated,
            );
        }
        state.env_steps += n as u64;
        vector_steps += 1;
        // 3. Learn on the schedule.
        if state.env_steps >= schedule.learning_starts
            && vector_steps.is_multiple_of(schedule.train_frequency.max(1))
        {
            let t = std::time::Instant::now();
            for _ in 0..schedule.gradient_steps {
                learner.learn()?;
            }
            update_time += t.elapsed();
        }
        // 4. Record finished episodes and report.
        let episodes = envs.drain_episodes();
        if !episodes.is_empty() {
            let state = learner.state();
            state.returns.extend(&episodes);
            let progress = Progress {
                env_steps: state.env_steps,
                call_env_steps: state.env_steps - start_steps,
                updates: state.updates,
                returns: &state.returns,
                stats: &state.stats,
                update_time: std::mem::take(&mut update_time),
            };
            if let ControlFlow::Break(()) = callback(&progress) {
                stopped_early = true;
                break;
            }
        }
    }
    let state = learner.state();
    Ok(TrainSummary {
        env_steps: state.env_steps - start_steps,
        episodes: state.returns.episodes() - start_episodes,
        stopped_early,
        mean_return_last_20: state.returns.mean_last(20),
    })
}
