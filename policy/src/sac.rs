//! Discrete soft actor-critic (Christodoulou 2019) with automatic entropy tuning.
//!
//! Shaped like CleanRL's `sac_atari.py`: a categorical actor and twin Q-networks over the
//! joint action ([`JointAction`], see [`crate::dqn`] for why joint), target Q-networks
//! updated by Polyak averaging, expectations over actions computed exactly from the
//! policy's probabilities, and the temperature α learned towards a target entropy of
//! `target_entropy_scale · ln |A|`.

use std::path::Path;

use candle_core::{Device, Tensor, D};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{batch_rows, ActMode, Algorithm};
use crate::checkpoint::Group;
use crate::distributions::{argmax, sample_heads, JointAction};
use crate::error::{config_err, Result};
use crate::nets::{host_matrix, layer_sizes, to_host_flat, Activation, Mlp, ParamSet};
use crate::optim::{clip_factor, host_grads, Adam, AdamConfig};
use crate::replay::{
    load_checked, off_policy_methods, OffPolicy, OffPolicyConfig, OffPolicyState, ReplayBatch,
};

/// Every discrete-SAC hyperparameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SacConfig {
    /// Hidden-layer widths of the actor and of each Q-network.
    pub hidden: Vec<usize>,
    /// Hidden-layer activation.
    pub activation: Activation,
    /// Actor learning rate.
    pub policy_lr: f64,
    /// Q-network learning rate.
    pub q_lr: f64,
    /// Temperature learning rate.
    pub alpha_lr: f64,
    /// Adam epsilon.
    pub adam_eps: f64,
    /// Replay, minibatch, discount, target updates (`tau`: the Polyak rate of the target
    /// Q-networks) and when it learns; the gradient-norm limit holds for each network.
    #[serde(flatten)]
    pub off_policy: OffPolicyConfig,
    /// Learn α (else keep `initial_alpha`).
    pub autotune: bool,
    /// α at the start (and throughout without autotuning).
    pub initial_alpha: f64,
    /// Target entropy as a fraction of the maximum, `ln |A|`.
    pub target_entropy_scale: f64,
}

impl SacConfig {
    /// Values that learn CartPole (the test's): 64×64 networks, lr 3e-4 (α 3e-4), buffer
    /// 100,000, batch 128, γ 0.99, τ 0.005 every step, autotuned α towards
    /// 0.5 · ln |A|, learning from step 2,000, one gradient step per environment step.
    pub fn cartpole() -> Self {
        SacConfig {
            hidden: vec![64, 64],
            activation: Activation::Relu,
            policy_lr: 3e-4,
            q_lr: 3e-4,
            alpha_lr: 3e-4,
            adam_eps: 1e-8,
            off_policy: OffPolicyConfig {
                buffer_size: 100_000,
                batch_size: 128,
                gamma: 0.99,
                tau: 0.005,
                target_update_interval: 1,
                learning_starts: 2_000,
                train_frequency: 1,
                gradient_steps: 1,
                max_grad_norm: 0.0,
            },
            autotune: true,
            initial_alpha: 1.0,
            target_entropy_scale: 0.5,
        }
    }

    /// CleanRL `sac_atari.py` values (lr 3e-4, buffer 1,000,000, batch 64, hard target copy
    /// every 8,000 steps, target entropy 0.89 · ln |A|, learning every 4 steps from step
    /// 20,000) with the paper's 256×128 networks.
    pub fn cleanrl() -> Self {
        let c = Self::cartpole();
        SacConfig {
            hidden: vec![256, 128],
            off_policy: OffPolicyConfig {
                buffer_size: 1_000_000,
                batch_size: 64,
                tau: 1.0,
                target_update_interval: 2_000,
                learning_starts: 20_000,
                train_frequency: 4,
                ..c.off_policy
            },
            target_entropy_scale: 0.89,
            ..c
        }
    }

    fn validate(&self) -> Result<()> {
        let o = &self.off_policy;
        if o.batch_size == 0 || o.buffer_size == 0 || self.policy_lr <= 0.0 || self.q_lr <= 0.0 {
            return Err(config_err!(
                "SAC needs positive batch size, buffer size and learning rates"
            ));
        }
        if !(0.0..=1.0).contains(&o.gamma)
            || !(0.0..=1.0).contains(&o.tau)
            || self.initial_alpha <= 0.0
        {
            return Err(config_err!(
                "SAC gamma and tau must lie in [0, 1] and alpha be positive"
            ));
        }
        Ok(())
    }
}

/// The networks a SAC checkpoint holds (the network names among [`Sac::groups`]).
const NETS: [&str; 5] = ["actor", "q1", "q2", "q1_target", "q2_target"];

/// A discrete-SAC learner.
#[derive(Debug)]
pub struct Sac {
    config: SacConfig,
    actor: Mlp,
    q1: Mlp,
    q2: Mlp,
    q1_target: Mlp,
    q2_target: Mlp,
    log_alpha: ParamSet,
    actor_opt: Adam,
    q1_opt: Adam,
    q2_opt: Adam,
    alpha_opt: Adam,
    state: OffPolicyState,
    batch: ReplayBatch,
}

impl Sac {
    off_policy_methods!(Algorithm::Sac);

    /// A fresh learner for observations of `obs_len` and these action heads.
    pub fn new(
        config: SacConfig,
        obs_len: usize,
        action_dims: &[usize],
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let joint = JointAction::new(action_dims)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes = layer_sizes(obs_len, &config.hidden, joint.size());
        let act = config.activation;
        let actor = Mlp::new("actor", &sizes, act, 0.01, &mut rng)?;
        let q1 = Mlp::new("q1", &sizes, act, 1.0, &mut rng)?;
        let q2 = Mlp::new("q2", &sizes, act, 1.0, &mut rng)?;
        let q1_target = q1.try_clone_as("q1_target")?;
        let q2_target = q2.try_clone_as("q2_target")?;
        let mut log_alpha = ParamSet::new();
        log_alpha.push("log_alpha", vec![config.initial_alpha.ln() as f32], &[1])?;
        let adam = |lr| AdamConfig {
            eps: config.adam_eps,
            ..AdamConfig::with_lr(lr)
        };
        let state = OffPolicyState::new(obs_len, joint, &config.off_policy, rng);
        Ok(Sac {
            actor_opt: Adam::new(actor.params(), adam(config.policy_lr)),
            q1_opt: Adam::new(q1.params(), adam(config.q_lr)),
            q2_opt: Adam::new(q2.params(), adam(config.q_lr)),
            alpha_opt: Adam::new(&log_alpha, adam(config.alpha_lr)),
            config,
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            state,
            batch: ReplayBatch::default(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &SacConfig {
        &self.config
    }

    /// Observation length the networks take.
    pub fn observation_len(&self) -> usize {
        self.state.obs_len
    }

    /// The current temperature α.
    pub fn alpha(&self) -> Result<f64> {
        Ok(f64::from(self.log_alpha.to_host()?[0][0]).exp())
    }

    /// The actor network (observation → logits over joint actions).
    pub fn actor(&self) -> &Mlp {
        &self.actor
    }

    /// An exact, independent copy (networks, optimisers, α, replay buffer, RNG, counters).
    pub fn try_clone(&self) -> Result<Self> {
        Ok(Sac {
            config: self.config.clone(),
            actor: self.actor.try_clone()?,
            q1: self.q1.try_clone()?,
            q2: self.q2.try_clone()?,
            q1_target: self.q1_target.try_clone()?,
            q2_target: self.q2_target.try_clone()?,
            log_alpha: self.log_alpha.try_clone()?,
            actor_opt: self.actor_opt.clone(),
            q1_opt: self.q1_opt.clone(),
            q2_opt: self.q2_opt.clone(),
            alpha_opt: self.alpha_opt.clone(),
            state: self.state.clone(),
            batch: ReplayBatch::default(),
        })
    }

    /// The checkpoint's parameter groups: the actor and the twin Q-networks with their
    /// optimisers, the target Q-networks, and α with its optimiser.
    fn groups(&self) -> [Group<'_>; 6] {
        [
            Group::trained("actor", self.actor.params(), &self.actor_opt),
            Group::trained("q1", self.q1.params(), &self.q1_opt),
            Group::trained("q2", self.q2.params(), &self.q2_opt),
            Group::fixed("q1_target", self.q1_target.params()),
            Group::fixed("q2_target", self.q2_target.params()),
            Group::trained("alpha", &self.log_alpha, &self.alpha_opt),
        ]
    }

    /// Loads a checkpoint written by [`Sac::save`] (with an empty replay buffer).
    pub fn load(dir: &Path) -> Result<Self> {
        let (loaded, mut sac) = load_checked(
            dir,
            Algorithm::Sac,
            &NETS,
            |c: &SacConfig| &c.hidden,
            Sac::new,
        )?;
        loaded.restore("actor", sac.actor.params(), Some(&mut sac.actor_opt))?;
        loaded.restore("q1", sac.q1.params(), Some(&mut sac.q1_opt))?;
        loaded.restore("q2", sac.q2.params(), Some(&mut sac.q2_opt))?;
        loaded.restore("q1_target", sac.q1_target.params(), None)?;
        loaded.restore("q2_target", sac.q2_target.params(), None)?;
        loaded.restore("alpha", &sac.log_alpha, Some(&mut sac.alpha_opt))?;
        sac.state.restore(&loaded)?;
        Ok(sac)
    }
}

impl OffPolicy for Sac {
    fn state(&mut self) -> &mut OffPolicyState {
        &mut self.state
    }

    fn joint_actions(&mut self, obs: &[f32], mode: ActMode) -> Result<Vec<usize>> {
        let n = batch_rows(obs, self.state.obs_len)?;
        let logits = to_host_flat(&self.actor.forward_host(obs, n)?)?;
        let size = self.state.joint.size();
        let mut choice = [0usize];
        Ok(logits
            .chunks(size)
            .map(|row| match mode {
                ActMode::Greedy => argmax(row),
                ActMode::Sample => {
                    sample_heads(row, &[size], &mut self.state.rng, &mut choice);
                    choice[0]
                }
            })
            .collect())
    }

    fn learn(&mut self) -> Result<()> {
        let c = self.config.clone();
        let o = &c.off_policy;
        let (b, l) = (o.batch_size, self.state.obs_len);
        self.state
            .replay
            .sample(b, &mut self.state.rng, &mut self.batch);
        let batch = &self.batch;
        let dev = &Device::Cpu;
        let alpha = self.alpha()?;
        let obs = host_matrix(&batch.obs, b, l)?;
        let next = host_matrix(&batch.next_obs, b, l)?;

        // 1. Soft TD target: r + γ (1 - d) Σ_a' π(a'|s') [min Q_target(s', a') - α log π(a'|s')].
        let next_logp = candle_nn::ops::log_softmax(&self.actor.forward(&next)?, D::Minus1)?;
        let next_p = next_logp.exp()?;
        let q_next = self
            .q1_target
            .forward(&next)?
            .minimum(&self.q2_target.forward(&next)?)?;
        let soft_v = (next_p * (q_next - (next_logp * alpha)?)?)?.sum(1)?;
        let soft_v = to_host_flat(&soft_v)?;
        let targets: Vec<f32> = (0..b)
            .map(|i| batch.rewards[i] + o.gamma as f32 * (1.0 - batch.terminated[i]) * soft_v[i])
            .collect();
        let target = Tensor::from_vec(targets, b, dev)?;

        // 2. Twin Q regression on the taken actions.
        let actions = Tensor::from_slice(&batch.actions, (b, 1), dev)?;
        let q1_all = self.q1.forward(&obs)?;
        let q2_all = self.q2.forward(&obs)?;
        let q1_loss = (q1_all.gather(&actions, 1)?.squeeze(1)? - &target)?
            .sqr()?
            .mean_all()?;
        let q2_loss = (q2_all.gather(&actions, 1)?.squeeze(1)? - &target)?
            .sqr()?
            .mean_all()?;
        let q_loss = (&q1_loss + &q2_loss)?;
        let grads = q_loss.backward()?;
        let g1 = host_grads(self.q1.params(), &grads)?;
        let g2 = host_grads(self.q2.params(), &grads)?;
        let (s1, _) = clip_factor(&[&g1], o.max_grad_norm);
        let (s2, _) = clip_factor(&[&g2], o.max_grad_norm);

        // 3. Actor: minimise Σ_a π(a|s) [α log π(a|s) - min Q(s, a)] with Q held fixed.
        //    The Q-values are those computed before this step's critic update (CleanRL
        //    evaluates them again after it; one small step apart, and it saves two passes).
        let min_q = q1_all.minimum(&q2_all)?.detach();
        let logp = candle_nn::ops::log_softmax(&self.actor.forward(&obs)?, D::Minus1)?;
        let p = logp.exp()?;
        let actor_loss = (&p * ((&logp * alpha)? - min_q)?)?.sum(1)?.mean_all()?;
        let grads = actor_loss.backward()?;
        let ga = host_grads(self.actor.params(), &grads)?;
        let (sa, _) = clip_factor(&[&ga], o.max_grad_norm);
        self.q1_opt.step(self.q1.params(), &g1, s1)?;
        self.q2_opt.step(self.q2.params(), &g2, s2)?;
        self.actor_opt.step(self.actor.params(), &ga, sa)?;

        // 4. Temperature: minimise -log α · (H_target - H(π(·|s))) on the policy's entropy.
        let entropy =
            to_host_flat(&(&p * &logp)?.sum(1)?.neg()?.mean_all()?.reshape(1)?)?[0] as f64;
        let target_entropy = c.target_entropy_scale * (self.state.joint.size() as f64).ln();
        if c.autotune {
            // d/d log α of -log α · (H_target - H) is -(H_target - H) = H - H_target.
            let grad = vec![vec![(entropy - target_entropy) as f32]];
            self.alpha_opt.step(&self.log_alpha, &grad, 1.0)?;
        }
        self.state.updates += 1;

        // 5. Polyak-average the target Q-networks.
        if self
            .state
            .updates
            .is_multiple_of(o.target_update_interval.max(1))
        {
            self.q1_target
                .params()
                .soft_update_from(self.q1.params(), o.tau)?;
            self.q2_target
                .params()
                .soft_update_from(self.q2.params(), o.tau)?;
        }
        self.state.stats = vec![
            ("q_loss", q_loss.to_scalar::<f32>()? as f64),
            ("actor_loss", actor_loss.to_scalar::<f32>()? as f64),
            ("entropy", entropy),
            ("alpha", alpha),
        ];
        Ok(())
    }
}
