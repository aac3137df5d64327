//! Proximal policy optimisation (Schulman et al. 2017) with multi-discrete heads.
//!
//! Shaped like CleanRL's single-file `ppo.py`: every hyperparameter sits in [`PpoConfig`],
//! and [`Ppo::train`] runs the algorithm's steps in order, one comment per step. Actor and
//! critic are separate MLPs with separate Adam optimisers (the paper's two learning rates).

use std::ops::ControlFlow;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{batch_rows, ActMode, Algorithm, Callback, Progress, TrainSummary};
use crate::checkpoint::{self, CheckpointMeta, Group};
use crate::distributions::{argmax_heads, sample_heads};
use crate::env::Env;
use crate::error::{config_err, Result};
use crate::gae::gae;
use crate::host_mlp::HostMlp;
use crate::nets::{layer_sizes, to_host_flat, Activation, Mlp};
use crate::normalize::{NormalizeSettings, Normalizer};
use crate::optim::{clip_factor, Adam, AdamConfig};
use crate::ppo_loss::{
    policy_grad, reference, value_grad, LossCoefs, Minibatch, MinibatchBuffers, PolicyTerms,
    RolloutRows,
};
use crate::rollout::{ReturnWindow, StepBatch, VecEnv};
use crate::update_threads::{self, UpdateThreads};

/// Every PPO hyperparameter. The number of parallel environments is that of the
/// [`VecEnv`] passed to [`Ppo::train`] (CleanRL: 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PpoConfig {
    /// Hidden-layer widths of the actor.
    pub actor_hidden: Vec<usize>,
    /// Hidden-layer widths of the critic.
    pub critic_hidden: Vec<usize>,
    /// Hidden-layer activation of both networks.
    pub activation: Activation,
    /// Actor learning rate.
    pub actor_lr: f64,
    /// Critic learning rate.
    pub critic_lr: f64,
    /// Adam's epsilon.
    pub adam_eps: f64,
    /// Anneal both learning rates linearly to zero over each call to `train`.
    pub anneal_lr: bool,
    /// Steps per environment in one rollout.
    pub num_steps: usize,
    /// Discount factor γ.
    pub gamma: f64,
    /// GAE's λ.
    pub gae_lambda: f64,
    /// Passes over each rollout.
    pub update_epochs: usize,
    /// Minibatches per pass.
    pub num_minibatches: usize,
    /// Normalise advantages per minibatch.
    pub norm_adv: bool,
    /// Surrogate clipping ε.
    pub clip_coef: f64,
    /// Clip the value loss around the old values (with `clip_coef`).
    pub clip_vloss: bool,
    /// Weight of the entropy bonus.
    pub ent_coef: f64,
    /// Weight of the value loss.
    pub vf_coef: f64,
    /// Gradient-norm limit (≤ 0: no clipping), see `clip_per_network`.
    pub max_grad_norm: f64,
    /// Clip the actor's and the critic's global gradient norms separately. CleanRL clips
    /// both together (one optimiser); with two networks the critic's much larger gradient
    /// then shrinks the actor's steps about a hundredfold (approximate KL ~1e-5 instead of
    /// ~1e-3 measured on CartPole), so the presets clip per network.
    pub clip_per_network: bool,
    /// Stop a rollout's epochs early once the approximate KL exceeds this.
    pub target_kl: Option<f64>,
    /// On a time-limit truncation, add `γ · V(final observation)` to the reward instead of
    /// treating the state as terminal (CleanRL treats it as terminal).
    pub bootstrap_truncated: bool,
    /// Normalise observations by their running mean and variance ([`crate::normalize`]),
    /// saved with the checkpoint.
    #[serde(default)]
    pub norm_obs: bool,
    /// Divide rewards by the running standard deviation of the discounted return
    /// ([`crate::normalize`]), so the critic learns returns of order one.
    #[serde(default)]
    pub norm_reward: bool,
    /// Clip of normalised observations.
    #[serde(default = "default_clip")]
    pub clip_obs: f64,
    /// Clip of scaled rewards.
    #[serde(default = "default_clip")]
    pub clip_reward: f64,
    /// Threads of the update (`auto`: two when a core is spare); the result is the same.
    #[serde(default)]
    pub update_threads: UpdateThreads,
}

/// Stable-Baselines3's clip of normalised observations and rewards.
fn default_clip() -> f64 {
    10.0
}

impl PpoConfig {
    /// The coefficients the loss reads.
    pub(crate) fn loss_coefs(&self) -> LossCoefs {
        LossCoefs {
            clip_coef: self.clip_coef,
            ent_coef: self.ent_coef,
            vf_coef: self.vf_coef,
            clip_vloss: self.clip_vloss,
        }
    }

    /// The paper's values (OGR, section V-A): actor and critic MLPs of 256 then 128 units,
    /// Adam, actor lr 5e-4, critic lr 1e-3, γ = 0.99, ε = 0.2, 50 epochs per update. What the
    /// paper does not state is taken from [`PpoConfig::cleanrl`].
    pub fn paper() -> Self {
        PpoConfig {
            actor_hidden: vec![256, 128],
            critic_hidden: vec![256, 128],
            actor_lr: 5e-4,
            critic_lr: 1e-3,
            gamma: 0.99,
            clip_coef: 0.2,
            update_epochs: 50,
            anneal_lr: false,
            ..Self::cleanrl()
        }
    }

    /// CleanRL `ppo.py` defaults (64×64 networks, lr 2.5e-4 annealed, 128 steps, GAE 0.95,
    /// 4 minibatches, 4 epochs, clip 0.2 with value clipping, entropy 0.01, value 0.5, grad
    /// norm 0.5), except ReLU for tanh (much cheaper on candle's CPU backend),
    /// bootstrapping on truncation, and gradient clipping per network (see
    /// [`PpoConfig::clip_per_network`]).
    pub fn cleanrl() -> Self {
        PpoConfig {
            actor_hidden: vec![64, 64],
            critic_hidden: vec![64, 64],
            activation: Activation::Relu,
            actor_lr: 2.5e-4,
            critic_lr: 2.5e-4,
            adam_eps: 1e-5,
            anneal_lr: true,
            num_steps: 128,
            gamma: 0.99,
            gae_lambda: 0.95,
            update_epochs: 4,
            num_minibatches: 4,
            norm_adv: true,
            clip_coef: 0.2,
            clip_vloss: true,
            ent_coef: 0.01,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            clip_per_network: true,
            target_kl: None,
            bootstrap_truncated: true,
            norm_obs: false,
            norm_reward: false,
            clip_obs: default_clip(),
            clip_reward: default_clip(),
            update_threads: UpdateThreads::Auto,
        }
    }

    /// RL Baselines3 Zoo's tuned CartPole-v1 values (8 environments of 32 steps, one
    /// minibatch of 256, 20 epochs, lr 1e-3 annealed, γ = 0.98, λ = 0.8, no entropy bonus)
    /// on top of [`PpoConfig::cleanrl`]; the learning test uses them.
    pub fn cartpole() -> Self {
        PpoConfig {
            num_steps: 32,
            gamma: 0.98,
            gae_lambda: 0.8,
            update_epochs: 20,
            num_minibatches: 1,
            ent_coef: 0.0,
            actor_lr: 1e-3,
            critic_lr: 1e-3,
            ..Self::cleanrl()
        }
    }

    fn validate(&self) -> Result<()> {
        if self.num_steps == 0 || self.update_epochs == 0 || self.num_minibatches == 0 {
            return Err(config_err!(
                "PPO needs num_steps, update_epochs and num_minibatches above zero"
            ));
        }
        if !(0.0..=1.0).contains(&self.gamma) || !(0.0..=1.0).contains(&self.gae_lambda) {
            return Err(config_err!("PPO gamma and gae_lambda must lie in [0, 1]"));
        }
        if self.actor_lr <= 0.0 || self.critic_lr <= 0.0 || self.clip_coef <= 0.0 {
            return Err(config_err!(
                "PPO learning rates and clip_coef must be positive"
            ));
        }
        if self.clip_obs.is_nan()
            || self.clip_obs <= 0.0
            || self.clip_reward.is_nan()
            || self.clip_reward <= 0.0
        {
            return Err(config_err!("PPO clip_obs and clip_reward must be positive"));
        }
        if self.target_kl.is_some_and(|k| k.is_nan() || k <= 0.0) {
            return Err(config_err!("PPO target_kl must be positive when set"));
        }
        Ok(())
    }

    /// The normalisation this config asks for.
    pub fn normalize_settings(&self) -> NormalizeSettings {
        NormalizeSettings {
            obs: self.norm_obs,
            reward: self.norm_reward,
            clip_obs: self.clip_obs,
            clip_reward: self.clip_reward,
            gamma: self.gamma,
        }
    }
}

/// What one update measured: means over the minibatches of its last epoch, and the
/// rollout's explained variance.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    /// The clipped surrogate loss.
    pub policy_loss: f64,
    /// The value loss (half the mean squared error, clipped when `clip_vloss`).
    pub value_loss: f64,
    /// Mean entropy of the action heads (summed over heads).
    pub entropy: f64,
    /// Approximate KL divergence from the rollout's policy (k3 estimator).
    pub approx_kl: f64,
    /// Fraction of samples whose ratio left the clip range.
    pub clipfrac: f64,
    /// The actor's global gradient norm before clipping.
    pub grad_norm: f64,
    /// 1 − Var\[return − value\] / Var\[return\] of the rollout's values before the update
    /// (1: the critic predicts the returns; 0: no better than their mean).
    pub explained_variance: f64,
    /// The actor's learning rate in this update.
    pub actor_lr: f64,
    /// Epochs run (fewer than `update_epochs` when `target_kl` stopped the update).
    pub epochs: usize,
    /// Wall time of the update (s).
    pub seconds: f64,
}

impl UpdateStats {
    /// The figures as (name, value) pairs, for logs and [`Progress::stats`].
    pub fn named(&self) -> [(&'static str, f64); 10] {
        [
            ("policy_loss", self.policy_loss),
            ("value_loss", self.value_loss),
            ("entropy", self.entropy),
            ("approx_kl", self.approx_kl),
            ("clipfrac", self.clipfrac),
            ("grad_norm", self.grad_norm),
            ("explained_variance", self.explained_variance),
            ("actor_lr", self.actor_lr),
            ("epochs", self.epochs as f64),
            ("update_seconds", self.seconds),
        ]
    }
}

/// 1 − Var[y − ŷ] / Var[y] (NaN when the targets do not vary).
fn explained_variance(predicted: &[f32], target: &[f32]) -> f64 {
    let n = target.len().max(1) as f64;
    let var = |xs: &mut dyn Iterator<Item = f64>| {
        let v: Vec<f64> = xs.collect();
        let mean = v.iter().sum::<f64>() / n;
        v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n
    };
    let var_y = var(&mut target.iter().map(|&y| y as f64));
    let var_res = var(&mut target.iter().zip(predicted).map(|(&y, &p)| (y - p) as f64));
    if var_y == 0.0 {
        f64::NAN
    } else {
        1.0 - var_res / var_y
    }
}

/// One epoch's sums over its minibatches, for [`UpdateStats`].
#[derive(Debug, Clone, Copy, Default)]
struct EpochSums {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clipfrac: f64,
    grad_norm: f64,
    count: usize,
}

impl EpochSums {
    /// Adds one minibatch's policy figures and the actor's (or the global) gradient norm.
    fn add_policy(&mut self, t: PolicyTerms, grad_norm: f64) {
        self.policy_loss += t.loss;
        self.entropy += t.entropy;
        self.approx_kl += t.approx_kl;
        self.clipfrac += t.clipfrac;
        self.grad_norm += grad_norm;
        self.count += 1;
    }
}

/// The actor's gradient of the clipped surrogate and the entropy bonus on `mb`, into
/// `actor.grads`; the minibatch's figures.
fn actor_gradients(
    actor: &mut HostMlp,
    dims: &[usize],
    mb: &Minibatch<'_>,
    c: &LossCoefs,
) -> PolicyTerms {
    actor.gradients(mb.obs, mb.rows(), |z, d| policy_grad(z, dims, mb, c, d))
}

/// The critic's gradient of `vf_coef` times the value loss on `mb`, into
/// `critic.grads`; the value loss.
fn critic_gradients(critic: &mut HostMlp, mb: &Minibatch<'_>, c: &LossCoefs) -> f64 {
    critic.gradients(mb.obs, mb.rows(), |v, d| value_grad(v, mb, c, d))
}

/// A PPO actor-critic: the networks, their optimisers, the RNG, the step counts and the
/// normalisation state.
#[derive(Debug)]
pub struct Ppo {
    config: PpoConfig,
    obs_len: usize,
    action_dims: Vec<usize>,
    actor: Mlp,
    critic: Mlp,
    actor_opt: Adam,
    critic_opt: Adam,
    rng: ChaCha8Rng,
    env_steps: u64,
    updates: u64,
    returns: ReturnWindow,
    normalizer: Normalizer,
    /// Scratch for normalised observations (not part of the state).
    scratch: Vec<f32>,
}

/// One rollout's transitions, time-major (`t * num_envs + e`).
#[derive(Debug, Default)]
pub(crate) struct RolloutBuffer {
    pub obs: Vec<f32>,
    pub actions: Vec<usize>,
    pub log_probs: Vec<f32>,
    pub values: Vec<f32>,
    pub rewards: Vec<f32>,
    pub dones: Vec<bool>,
}

impl RolloutBuffer {
    /// The rows a minibatch is gathered from.
    fn rows(&self) -> RolloutRows<'_> {
        RolloutRows {
            obs: &self.obs,
            actions: &self.actions,
            log_probs: &self.log_probs,
            values: &self.values,
        }
    }
}

impl Ppo {
    /// A fresh actor-critic for observations of `obs_len` and these action heads, with
    /// weights and action sampling drawn from `seed`.
    pub fn new(
        config: PpoConfig,
        obs_len: usize,
        action_dims: &[usize],
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        if obs_len == 0 || action_dims.is_empty() || action_dims.contains(&0) {
            return Err(config_err!(
                "PPO needs a non-empty observation and action heads, got {obs_len} and {action_dims:?}"
            ));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let logits: usize = action_dims.iter().sum();
        let sizes = |hidden: &[usize], out: usize| layer_sizes(obs_len, hidden, out);
        // CleanRL's initialisation: orthogonal, gain 0.01 on the policy head, 1 on the value.
        let actor = Mlp::new(
            "actor",
            &sizes(&config.actor_hidden, logits),
            config.activation,
            0.01,
            &mut rng,
        )?;
        let critic = Mlp::new(
            "critic",
            &sizes(&config.critic_hidden, 1),
            config.activation,
            1.0,
            &mut rng,
        )?;
        let adam = |lr| AdamConfig {
            eps: config.adam_eps,
            ..AdamConfig::with_lr(lr)
        };
        let actor_opt = Adam::new(actor.params(), adam(config.actor_lr));
        let critic_opt = Adam::new(critic.params(), adam(config.critic_lr));
        let normalizer = Normalizer::new(obs_len, &config.normalize_settings());
        Ok(Ppo {
            config,
            obs_len,
            action_dims: action_dims.to_vec(),
            actor,
            critic,
            actor_opt,
            critic_opt,
            rng,
            env_steps: 0,
            updates: 0,
            returns: ReturnWindow::new(100),
            normalizer,
            scratch: Vec::new(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &PpoConfig {
        &self.config
    }

    /// Observation length the networks take.
    pub fn observation_len(&self) -> usize {
        self.obs_len
    }

    /// Action heads.
    pub fn action_dims(&self) -> &[usize] {
        &self.action_dims
    }

    /// Environment steps trained so far.
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }

    /// Gradient updates (minibatch steps) applied so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The actor network (observation → concatenated head logits).
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// The critic network (observation → value).
    pub fn critic(&self) -> &Mlp {
        &self.critic
    }

    /// Reseeds the action-sampling RNG (e.g. to give each branch its own draws).
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }

    /// An exact, independent copy: weights, optimiser moments, RNG position and counters.
    pub fn try_clone(&self) -> Result<Self> {
        Ok(Ppo {
            config: self.config.clone(),
            obs_len: self.obs_len,
            action_dims: self.action_dims.clone(),
            actor: self.actor.try_clone()?,
            critic: self.critic.try_clone()?,
            actor_opt: self.actor_opt.clone(),
            critic_opt: self.critic_opt.clone(),
            rng: self.rng.clone(),
            env_steps: self.env_steps,
            updates: self.updates,
            returns: self.returns.clone(),
            normalizer: self.normalizer.clone(),
            scratch: Vec::new(),
        })
    }

    /// The normalisation state (observation and return moments).
    pub fn normalizer(&self) -> &Normalizer {
        &self.normalizer
    }

    /// Chooses one action per observation row of `obs` (`(n, observation_len)` flat);
    /// returns `(n, heads)` flat.
    pub fn act(&mut self, obs: &[f32], mode: ActMode) -> Result<Vec<usize>> {
        let n = batch_rows(obs, self.obs_len)?;
        let mut x = std::mem::take(&mut self.scratch);
        self.normalizer.apply(obs, self.config.clip_obs, &mut x);
        let logits = to_host_flat(&self.actor.forward_host(&x, n)?);
        self.scratch = x;
        let logits = logits?;
        let (heads, width) = (self.action_dims.len(), logits.len() / n);
        let mut actions = vec![0; n * heads];
        for (row, out) in logits.chunks(width).zip(actions.chunks_mut(heads)) {
            match mode {
                ActMode::Greedy => argmax_heads(row, &self.action_dims, out),
                ActMode::Sample => {
                    sample_heads(row, &self.action_dims, &mut self.rng, out);
                }
            }
        }
        Ok(actions)
    }

    /// The actor's logits of each observation row (normalised as in [`Ppo::act`]):
    /// `(n, sum of action_dims)` flat, the heads' logits side by side. What an exported
    /// policy (`crate::onnx`) must reproduce.
    pub fn logits(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let n = batch_rows(obs, self.obs_len)?;
        let mut x = Vec::with_capacity(obs.len());
        self.normalizer.apply(obs, self.config.clip_obs, &mut x);
        to_host_flat(&self.actor.forward_host(&x, n)?)
    }

    /// The critic's value of each observation row (in the units of the scaled rewards
    /// when `norm_reward` is on).
    pub fn values(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let n = batch_rows(obs, self.obs_len)?;
        if self.normalizer.normalizes_obs() {
            let mut x = Vec::with_capacity(obs.len());
            self.normalizer.apply(obs, self.config.clip_obs, &mut x);
            return self.values_normalized(&x, n);
        }
        self.values_normalized(obs, n)
    }

    /// The critic's values of `n` rows that are already normalised.
    fn values_normalized(&self, x: &[f32], n: usize) -> Result<Vec<f32>> {
        to_host_flat(&self.critic.forward_host(x, n)?)
    }

    /// Trains on `envs` for up to `max_env_steps` environment steps (rounded up to whole
    /// rollouts), calling `callback` after every rollout-and-update; it may stop early.
    pub fn train<E: Env>(
        &mut self,
        envs: &mut VecEnv<E>,
        max_env_steps: u64,
        callback: Callback<'_>,
    ) -> Result<TrainSummary> {
        envs.check_shapes(self.obs_len, &self.action_dims)?;
        let _training = update_threads::Training::start();
        let c = self.config.clone();
        let n = envs.len();
        let batch = n * c.num_steps;
        let iterations = max_env_steps.div_ceil(batch as u64).max(1);
        let start_steps = self.env_steps;
        let start_episodes = self.returns.episodes();
        let mut buf = RolloutBuffer::default();
        let mut step_out = StepBatch::default();
        let mut stopped_early = false;
        envs.drain_episodes();

        for iteration in 0..iterations {
            // 1. Anneal the learning rates linearly over this call's iterations.
            if c.anneal_lr {
                let frac = 1.0 - iteration as f64 / iterations as f64;
                self.actor_opt.config.lr = frac * c.actor_lr;
                self.critic_opt.config.lr = frac * c.critic_lr;
            }

            // 2. Roll out num_steps steps in every environment with batched inference.
            self.collect(envs, &mut buf, &mut step_out)?;
            let last_values = self.values(envs.observations())?;

            // 3. Advantages by GAE(λ) and the value targets.
            let (advantages, returns) = gae(
                &buf.rewards,
                &buf.values,
                &buf.dones,
                &last_values,
                n,
                c.gamma as f32,
                c.gae_lambda as f32,
            );

            // 4. Optimise the clipped surrogate, value loss and entropy bonus over shuffled
            //    minibatches for update_epochs passes (fewer when target_kl is reached).
            let stats = self.update(&buf, &advantages, &returns)?;

            // 5. Report and let the caller stop.
            let episodes = envs.drain_episodes();
            self.returns.extend(&episodes);
            let named = stats.named();
            let progress = Progress {
                env_steps: self.env_steps,
                call_env_steps: self.env_steps - start_steps,
                updates: self.updates,
                returns: &self.returns,
                stats: &named,
                update_time: std::time::Duration::from_secs_f64(stats.seconds),
            };
            if let ControlFlow::Break(()) = callback(&progress) {
                stopped_early = true;
                break;
            }
        }
        Ok(TrainSummary {
            env_steps: self.env_steps - start_steps,
            episodes: self.returns.episodes() - start_episodes,
            stopped_early,
            mean_return_last_20: self.returns.mean_last(20),
        })
    }

    /// Fills `buf` with one rollout of `num_steps` steps of every environment: the
    /// observations as the policy saw them (normalised when `norm_obs`), the rewards as
    /// it learns from them (scaled when `norm_reward`).
    fn collect<E: Env>(
        &mut self,
        envs: &mut VecEnv<E>,
        buf: &mut RolloutBuffer,
        step_out: &mut StepBatch,
    ) -> Result<()> {
        let (n, heads, obs_len) = (envs.len(), self.action_dims.len(), self.obs_len);
        let gamma = self.config.gamma as f32;
        let settings = self.config.normalize_settings();
        buf.obs.clear();
        buf.actions.clear();
        buf.log_probs.clear();
        buf.values.clear();
        buf.rewards.clear();
        buf.dones.clear();
        let mut actions = vec![0usize; n * heads];
        let mut truncated_rows = Vec::new();
        let mut rewards = vec![0.0f64; n];
        let mut dones = vec![false; n];
        let mut x = std::mem::take(&mut self.scratch);
        for _ in 0..self.config.num_steps {
            // The observations, normalised by (and merged into) the running moments.
            self.normalizer
                .observe(envs.observations(), settings.clip_obs, &mut x);
            buf.obs.extend_from_slice(&x);
            // Batched inference: one forward pass of each network for all environments.
            let logits = to_host_flat(&self.actor.forward_host(&x, n)?)?;
            let values = self.values_normalized(&x, n)?;
            let width = logits.len() / n;
            for (row, out) in logits.chunks(width).zip(actions.chunks_mut(heads)) {
                let lp = sample_heads(row, &self.action_dims, &mut self.rng, out);
                buf.log_probs.push(lp);
            }
            buf.values.extend_from_slice(&values);
            buf.actions.extend_from_slice(&actions);
            envs.step(&actions, step_out)?;
            self.env_steps += n as u64;
            truncated_rows.clear();
            for (e, out) in step_out.outcomes.iter().enumerate() {
                rewards[e] = out.reward;
                dones[e] = out.done();
                if out.truncated && !out.terminated && self.config.bootstrap_truncated {
                    truncated_rows.push(e);
                }
            }
            self.normalizer
                .scale_rewards(&mut rewards, &dones, &settings);
            buf.rewards.extend(rewards.iter().map(|&r| r as f32));
            buf.dones.extend_from_slice(&dones);
            // A time-limit cut is not a terminal state: bootstrap from the final observation.
            if !truncated_rows.is_empty() {
                let mut rows = Vec::with_capacity(truncated_rows.len() * obs_len);
                for &e in &truncated_rows {
                    rows.extend_from_slice(&step_out.final_obs[e * obs_len..(e + 1) * obs_len]);
                }
                let v = self.values(&rows)?;
                let base = buf.rewards.len() - n;
                for (&e, v) in truncated_rows.iter().zip(v) {
                    buf.rewards[base + e] += gamma * v;
                }
            }
        }
        self.scratch = x;
        Ok(())
    }

    /// The optimisation phase; returns the last epoch's mean statistics. On the threads
    /// [`PpoConfig::update_threads`] asks for; the result is the same.
    pub(crate) fn update(
        &mut self,
        buf: &RolloutBuffer,
        advantages: &[f32],
        returns: &[f32],
    ) -> Result<UpdateStats> {
        let parallel = self.config.update_threads.parallel();
        self.update_on(buf, advantages, returns, parallel)
    }

    /// [`Ppo::update`] with the actor and the critic on two threads when `parallel`.
    ///
    /// The networks are copied to the host once ([`HostMlp`]), every minibatch step runs
    /// there with the loss's gradient written out by hand ([`crate::ppo_loss`]) and Adam
    /// in place, and the weights go back at the end: no tensor and no allocation of ours
    /// per minibatch. When each network's gradient is clipped on its own (the presets),
    /// the two networks never meet within an epoch, so each runs a whole epoch on its
    /// thread; clipping them together steps both after every minibatch, on one thread.
    pub(crate) fn update_on(
        &mut self,
        buf: &RolloutBuffer,
        advantages: &[f32],
        returns: &[f32],
        parallel: bool,
    ) -> Result<UpdateStats> {
        let start = std::time::Instant::now();
        let c = &self.config;
        let total = buf.values.len();
        let mb_size = total.div_ceil(c.num_minibatches);
        let mut order: Vec<usize> = (0..total).collect();
        let dims = &self.action_dims;
        let mut actor = HostMlp::new(&self.actor)?;
        let mut critic = HostMlp::new(&self.critic)?;
        let (actor_opt, critic_opt) = (&mut self.actor_opt, &mut self.critic_opt);
        let (mut actor_mb, mut critic_mb) =
            (MinibatchBuffers::default(), MinibatchBuffers::default());
        let mut last = EpochSums::default();
        let mut epochs = 0usize;
        for epoch in 0..c.update_epochs {
            epochs = epoch + 1;
            // Shuffle the rollout with the learner's RNG (Fisher–Yates).
            for i in (1..total).rev() {
                order.swap(i, self.rng.random_range(0..=i));
            }
            let minibatches = order.chunks(mb_size);
            let mut sums = EpochSums::default();
            if c.clip_per_network {
                // Each network's epoch: per minibatch its part of the loss (the clipped
                // surrogate and the entropy bonus; the value loss), its gradient, the
                // clip of its norm and its Adam step.
                let (actor_side, critic_side) = update_threads::both(
                    parallel,
                    || -> Result<EpochSums> {
                        let mut sums = EpochSums::default();
                        for idx in minibatches.clone() {
                            let mb =
                                actor_mb.gather(buf.rows(), advantages, returns, idx, c.norm_adv);
                            let terms = actor_gradients(&mut actor, dims, &mb, &c.loss_coefs());
                            let (scale, norm) = clip_factor(&[&actor.grads], c.max_grad_norm);
                            actor_opt.step_host(&mut actor.params, &actor.grads, scale)?;
                            sums.add_policy(terms, norm);
                        }
                        Ok(sums)
                    },
                    || -> Result<f64> {
                        let mut v_loss = 0.0;
                        for idx in minibatches.clone() {
                            let mb =
                                critic_mb.gather(buf.rows(), advantages, returns, idx, c.norm_adv);
                            v_loss += critic_gradients(&mut critic, &mb, &c.loss_coefs());
                            let (scale, _) = clip_factor(&[&critic.grads], c.max_grad_norm);
                            critic_opt.step_host(&mut critic.params, &critic.grads, scale)?;
                        }
                        Ok(v_loss)
                    },
                );
                sums = actor_side?;
                sums.value_loss = critic_side?;
            } else {
                // One global norm over both gradients: both networks step together.
                for idx in minibatches {
                    let mb = actor_mb.gather(buf.rows(), advantages, returns, idx, c.norm_adv);
                    let terms = actor_gradients(&mut actor, dims, &mb, &c.loss_coefs());
                    sums.value_loss += critic_gradients(&mut critic, &mb, &c.loss_coefs());
                    let (scale, norm) =
                        clip_factor(&[&actor.grads, &critic.grads], c.max_grad_norm);
                    actor_opt.step_host(&mut actor.params, &actor.grads, scale)?;
                    critic_opt.step_host(&mut critic.params, &critic.grads, scale)?;
                    sums.add_policy(terms, norm);
                }
            }
            self.updates += sums.count as u64;
            last = sums;
            if let Some(target) = c.target_kl {
                if last.approx_kl / last.count as f64 > target && epoch + 1 < c.update_epochs {
                    break;
                }
            }
        }
        actor.store(&self.actor)?;
        critic.store(&self.critic)?;
        let k = last.count.max(1) as f64;
        Ok(UpdateStats {
            policy_loss: last.policy_loss / k,
            value_loss: last.value_loss / k,
            entropy: last.entropy / k,
            approx_kl: last.approx_kl / k,
            clipfrac: last.clipfrac / k,
            grad_norm: last.grad_norm / k,
            explained_variance: explained_variance(&buf.values, returns),
            actor_lr: self.actor_opt.config.lr,
            epochs,
            seconds: start.elapsed().as_secs_f64(),
        })
    }

    /// The update as it was before the fused path: the same minibatches, each through
    /// candle's autograd ([`crate::ppo_loss::reference`]) and [`Adam::step`] on the
    /// networks' tensors. The bench's yardstick (per-network clipping, no `target_kl`).
    pub(crate) fn update_through_candle(
        &mut self,
        buf: &RolloutBuffer,
        advantages: &[f32],
        returns: &[f32],
    ) -> Result<()> {
        let c = &self.config;
        let total = buf.values.len();
        let mut order: Vec<usize> = (0..total).collect();
        let mut gathered = MinibatchBuffers::default();
        for _ in 0..c.update_epochs {
            for i in (1..total).rev() {
                order.swap(i, self.rng.random_range(0..=i));
            }
            for idx in order.chunks(total.div_ceil(c.num_minibatches)) {
                let mb = gathered.gather(buf.rows(), advantages, returns, idx, c.norm_adv);
                let (ga, gc, _, _) = reference::grads(
                    &self.actor,
                    &self.critic,
                    &self.action_dims,
                    &mb,
                    &c.loss_coefs(),
                )?;
                let (scale_a, _) = clip_factor(&[&ga], c.max_grad_norm);
                let (scale_c, _) = clip_factor(&[&gc], c.max_grad_norm);
                self.actor_opt.step(self.actor.params(), &ga, scale_a)?;
                self.critic_opt.step(self.critic.params(), &gc, scale_c)?;
                self.updates += 1;
            }
        }
        Ok(())
    }

    /// Saves weights, optimiser state, config and counters into directory `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        let mut meta = CheckpointMeta::new(
            Algorithm::Ppo,
            self.obs_len,
            &self.action_dims,
            self.env_steps,
            self.updates,
            &self.config,
            &self.rng,
        )?;
        let s = self.config.normalize_settings();
        if s.obs || s.reward {
            meta.normalizer = Some(self.normalizer.clone());
        }
        checkpoint::save(
            dir,
            meta,
            &[
                Group {
                    name: "actor",
                    params: self.actor.params(),
                    optimizer: Some(&self.actor_opt),
                },
                Group {
                    name: "critic",
                    params: self.critic.params(),
                    optimizer: Some(&self.critic_opt),
                },
            ],
        )
    }

    /// Loads a PPO checkpoint written by [`Ppo::save`], checking algorithm and shapes.
    pub fn load(dir: &Path) -> Result<Self> {
        let loaded = checkpoint::load(dir, Algorithm::Ppo)?;
        let config: PpoConfig = loaded.config()?;
        let meta = &loaded.meta;
        // Check the shapes against the file before allocating anything from the metadata.
        let (obs_len, logits) = (meta.observation_len, meta.action_dims.iter().sum());
        loaded.expect_mlp("actor", &layer_sizes(obs_len, &config.actor_hidden, logits))?;
        loaded.expect_mlp("critic", &layer_sizes(obs_len, &config.critic_hidden, 1))?;
        let mut ppo = Ppo::new(config, obs_len, &meta.action_dims, 0)
            .map_err(|e| checkpoint::in_checkpoint(dir, e))?;
        loaded.restore("actor", ppo.actor.params(), Some(&mut ppo.actor_opt))?;
        loaded.restore("critic", ppo.critic.params(), Some(&mut ppo.critic_opt))?;
        ppo.rng = loaded.rng()?;
        let settings = ppo.config.normalize_settings();
        if settings.obs || settings.reward {
            let state = meta
                .normalizer
                .as_ref()
                .filter(|n| n.fits(obs_len, &settings));
            ppo.normalizer = state.cloned().ok_or_else(|| {
                checkpoint::in_checkpoint(
                    dir,
                    config_err!(
                        "the config normalises observations or rewards, but meta.json holds no normalisation state that fits it"
                    ),
                )
            })?;
        }
        ppo.env_steps = meta.env_steps;
        ppo.updates = meta.updates;
        Ok(ppo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A paper-network learner (smaller hidden layers) and a random rollout of 300
    /// samples for it: 3 minibatches, the last one shorter.
    fn learner_and_rollout(config: PpoConfig) -> (Ppo, RolloutBuffer, Vec<f32>, Vec<f32>) {
        let (obs_len, dims, samples) = (12, [5, 5, 3], 300);
        let config = PpoConfig {
            actor_hidden: vec![32, 16],
            critic_hidden: vec![32, 16],
            update_epochs: 3,
            num_minibatches: 3,
            ..config
        };
        let mut ppo = Ppo::new(config, obs_len, &dims, 4).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let obs: Vec<f32> = (0..samples * obs_len)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let logits = to_host_flat(&ppo.actor.forward_host(&obs, samples).unwrap()).unwrap();
        let mut actions = vec![0; samples * dims.len()];
        let log_probs = logits
            .chunks(13)
            .zip(actions.chunks_mut(3))
            .map(|(row, out)| sample_heads(row, &dims, &mut rng, out))
            .collect();
        let values = ppo.values(&obs).unwrap();
        let adv: Vec<f32> = (0..samples).map(|_| rng.random_range(-1.0..1.0)).collect();
        let ret: Vec<f32> = values.iter().zip(&adv).map(|(v, a)| v + a).collect();
        let buf = RolloutBuffer {
            obs,
            actions,
            log_probs,
            values,
            rewards: vec![0.0; samples],
            dones: vec![false; samples],
        };
        ppo.rng = ChaCha8Rng::seed_from_u64(1);
        (ppo, buf, adv, ret)
    }

    fn weights(ppo: &Ppo) -> Vec<Vec<f32>> {
        let mut w = ppo.actor.params().to_host().unwrap();
        w.extend(ppo.critic.params().to_host().unwrap());
        w
    }

    #[test]
    fn two_threads_give_bit_identical_weights_and_stats() {
        for clip_per_network in [true, false] {
            let config = PpoConfig {
                clip_per_network,
                ..PpoConfig::paper()
            };
            let (mut one, buf, adv, ret) = learner_and_rollout(config);
            let mut two = one.try_clone().unwrap();
            let before = weights(&one);
            let s1 = one.update_on(&buf, &adv, &ret, false).unwrap();
            let s2 = two.update_on(&buf, &adv, &ret, true).unwrap();
            assert_ne!(weights(&one), before, "the update changed nothing");
            assert_eq!(weights(&one), weights(&two));
            assert_eq!(one.actor_opt.moments(), two.actor_opt.moments());
            assert_eq!(one.critic_opt.moments(), two.critic_opt.moments());
            assert_eq!(
                UpdateStats { seconds: 0.0, ..s1 },
                UpdateStats { seconds: 0.0, ..s2 }
            );
            assert_eq!((one.updates, s1.epochs), (9, 3));
        }
    }

    #[test]
    fn configs_without_update_threads_load_as_auto_and_the_names_parse() {
        let mut v = serde_json::to_value(PpoConfig::paper()).unwrap();
        v.as_object_mut().unwrap().remove("update_threads");
        let old: PpoConfig = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(old, PpoConfig::paper());
        v["update_threads"] = "two".into();
        let two: PpoConfig = serde_json::from_value(v.clone()).unwrap();
        assert_eq!(two.update_threads, UpdateThreads::Two);
        v["update_threads"] = "three".into();
        let err = serde_json::from_value::<PpoConfig>(v)
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown variant `three`"), "{err}");
    }

    #[test]
    fn the_fused_update_follows_the_candle_update() {
        let (mut fused, buf, adv, ret) = learner_and_rollout(PpoConfig::paper());
        let mut candle = fused.try_clone().unwrap();
        let before = weights(&fused);
        fused.update_on(&buf, &adv, &ret, false).unwrap();
        candle.update_through_candle(&buf, &adv, &ret).unwrap();
        // The same minibatches and nine Adam steps of at most lr each: the two paths
        // differ only by rounding, far less than the distance either moved.
        let (f, c) = (weights(&fused), weights(&candle));
        let mut moved = 0f32;
        for ((f, c), b) in f.iter().zip(&c).zip(&before) {
            for ((&f, &c), &b) in f.iter().zip(c).zip(b) {
                moved = moved.max((f - b).abs());
                assert!((f - c).abs() < 2e-5, "fused {f} vs candle {c}");
            }
        }
        assert!(moved > 1e-3, "the update moved the weights by only {moved}");
        assert_eq!(fused.rng, candle.rng);
    }
}
