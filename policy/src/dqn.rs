//! Double DQN (van Hasselt et al. 2016) over the joint multi-discrete action.
//!
//! Shaped like CleanRL's `dqn.py`: a Q-network and a target network, a replay buffer, a
//! linear ε-greedy schedule; the target uses the online network to choose the next action
//! and the target network to value it. The action is the joint action
//! ([`JointAction`]): the driving policy's 5 × 5 × 3 heads make 75 Q-values, few enough to
//! take the exact maximum over combinations, and unlike a branching (per-head) Q-network it
//! assumes nothing about how the heads interact.

use std::path::Path;

use candle_core::{Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::agent::{batch_rows, ActMode, Algorithm};
use crate::checkpoint::Group;
use crate::distributions::{argmax, JointAction};
use crate::error::{config_err, Result};
use crate::nets::{host_matrix, layer_sizes, to_host_flat, Activation, Mlp};
use crate::optim::{clip_factor, host_grads, Adam, AdamConfig};
use crate::replay::{
    load_checked, off_policy_methods, OffPolicy, OffPolicyConfig, OffPolicyState, ReplayBatch,
};

/// Every DQN hyperparameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DqnConfig {
    /// Hidden-layer widths of the Q-network.
    pub hidden: Vec<usize>,
    /// Hidden-layer activation.
    pub activation: Activation,
    /// Adam learning rate.
    pub lr: f64,
    /// Adam epsilon.
    pub adam_eps: f64,
    /// Replay, minibatch, discount, target updates and when it learns (`tau` 1.0: a
    /// hard copy of the Q-network).
    #[serde(flatten)]
    pub off_policy: OffPolicyConfig,
    /// ε at the start.
    pub start_epsilon: f64,
    /// ε after the schedule.
    pub end_epsilon: f64,
    /// Environment steps over which ε falls linearly.
    pub exploration_steps: u64,
    /// Double DQN target (false: the classic max over the target network).
    pub double: bool,
}

impl DqnConfig {
    /// CleanRL `dqn.py` defaults (120×84 network, lr 2.5e-4, buffer 10,000, batch 128,
    /// hard target copy every 50 gradient steps (CleanRL's 500 environment steps), ε 1 → 0.05, learning from step 10,000, a gradient
    /// step every 10 environment steps) with ReLU, double-DQN targets, and the ε schedule
    /// over 100,000 steps (CleanRL: half of its 500,000).
    pub fn cleanrl() -> Self {
        DqnConfig {
            hidden: vec![120, 84],
            activation: Activation::Relu,
            lr: 2.5e-4,
            adam_eps: 1e-8,
            off_policy: OffPolicyConfig {
                buffer_size: 10_000,
                batch_size: 128,
                gamma: 0.99,
                tau: 1.0,
                target_update_interval: 50,
                learning_starts: 10_000,
                train_frequency: 10,
                gradient_steps: 1,
                max_grad_norm: 10.0,
            },
            start_epsilon: 1.0,
            end_epsilon: 0.05,
            exploration_steps: 100_000,
            double: true,
        }
    }

    /// The values the CartPole learning test uses: [`DqnConfig::cleanrl`] with one
    /// environment's schedule compressed for a 200,000-step budget.
    pub fn cartpole() -> Self {
        let c = Self::cleanrl();
        DqnConfig {
            exploration_steps: 50_000,
            off_policy: OffPolicyConfig {
                learning_starts: 5_000,
                ..c.off_policy
            },
            ..c
        }
    }

    fn validate(&self) -> Result<()> {
        let o = &self.off_policy;
        if o.batch_size == 0 || o.buffer_size == 0 || self.lr <= 0.0 {
            return Err(config_err!(
                "DQN needs a positive batch size, buffer size and lr"
            ));
        }
        if !(0.0..=1.0).contains(&o.gamma) || !(0.0..=1.0).contains(&o.tau) {
            return Err(config_err!("DQN gamma and tau must lie in [0, 1]"));
        }
        Ok(())
    }

    /// ε after `steps` environment steps.
    pub fn epsilon(&self, steps: u64) -> f64 {
        let frac = if self.exploration_steps == 0 {
            1.0
        } else {
            (steps as f64 / self.exploration_steps as f64).min(1.0)
        };
        self.start_epsilon + frac * (self.end_epsilon - self.start_epsilon)
    }
}

/// The networks a DQN checkpoint holds (the names of [`Dqn::groups`]).
const NETS: [&str; 2] = ["q", "q_target"];

/// A double-DQN learner.
#[derive(Debug)]
pub struct Dqn {
    config: DqnConfig,
    q: Mlp,
    target: Mlp,
    opt: Adam,
    state: OffPolicyState,
    batch: ReplayBatch,
}

impl Dqn {
    off_policy_methods!(Algorithm::Dqn);

    /// A fresh learner for observations of `obs_len` and these action heads.
    pub fn new(
        config: DqnConfig,
        obs_len: usize,
        action_dims: &[usize],
        seed: u64,
    ) -> Result<Self> {
        config.validate()?;
        let joint = JointAction::new(action_dims)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let sizes = layer_sizes(obs_len, &config.hidden, joint.size());
        let q = Mlp::new("q", &sizes, config.activation, 1.0, &mut rng)?;
        let target = q.try_clone_as("q_target")?;
        let opt = Adam::new(
            q.params(),
            AdamConfig {
                eps: config.adam_eps,
                ..AdamConfig::with_lr(config.lr)
            },
        );
        let state = OffPolicyState::new(obs_len, joint, &config.off_policy, rng);
        Ok(Dqn {
            config,
            q,
            target,
            opt,
            state,
            batch: ReplayBatch::default(),
        })
    }

    /// The hyperparameters.
    pub fn config(&self) -> &DqnConfig {
        &self.config
    }

    /// Observation length the networks take.
    pub fn observation_len(&self) -> usize {
        self.state.obs_len
    }

    /// The online Q-network (observation → one value per joint action).
    pub fn q_network(&self) -> &Mlp {
        &self.q
    }

    /// Q-values of each observation row, `(n, joint actions)` flat.
    pub fn q_values(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let n = batch_rows(obs, self.state.obs_len)?;
        to_host_flat(&self.q.forward_host(obs, n)?)
    }

    /// An exact, independent copy (networks, optimiser, replay buffer, RNG, counters).
    pub fn try_clone(&self) -> Result<Self> {
        Ok(Dqn {
            config: self.config.clone(),
            q: self.q.try_clone()?,
            target: self.target.try_clone()?,
            opt: self.opt.clone(),
            state: self.state.clone(),
            batch: ReplayBatch::default(),
        })
    }

    /// The checkpoint's parameter groups: the Q-network with its optimiser, the target.
    fn groups(&self) -> [Group<'_>; 2] {
        [
            Group::trained("q", self.q.params(), &self.opt),
            Group::fixed("q_target", self.target.params()),
        ]
    }

    /// Loads a checkpoint written by [`Dqn::save`] (with an empty replay buffer).
    pub fn load(dir: &Path) -> Result<Self> {
        let (loaded, mut dqn) = load_checked(
            dir,
            Algorithm::Dqn,
            &NETS,
            |c: &DqnConfig| &c.hidden,
            Dqn::new,
        )?;
        loaded.restore("q", dqn.q.params(), Some(&mut dqn.opt))?;
        loaded.restore("q_target", dqn.target.params(), None)?;
        dqn.state.restore(&loaded)?;
        Ok(dqn)
    }
}

impl OffPolicy for Dqn {
    fn state(&mut self) -> &mut OffPolicyState {
        &mut self.state
    }

    fn joint_actions(&mut self, obs: &[f32], mode: ActMode) -> Result<Vec<usize>> {
        let q = self.q_values(obs)?;
        let eps = self.config.epsilon(self.state.env_steps);
        let size = self.state.joint.size();
        Ok(q.chunks(size)
            .map(|row| {
                if mode == ActMode::Sample && self.state.rng.random::<f64>() < eps {
                    self.state.rng.random_range(0..size)
                } else {
                    argmax(row)
                }
            })
            .collect())
    }

    fn learn(&mut self) -> Result<()> {
        let c = &self.config;
        let o = &c.off_policy;
        let (b, l, a) = (o.batch_size, self.state.obs_len, self.state.joint.size());
        self.state
            .replay
            .sample(b, &mut self.state.rng, &mut self.batch);
        let batch = &self.batch;
        // TD target: r + γ (1 - terminated) Q_target(s', argmax_a Q_online(s', a)).
        let next = host_matrix(&batch.next_obs, b, l)?;
        let q_next_target = to_host_flat(&self.target.forward(&next)?)?;
        let q_next_online = if c.double {
            Some(to_host_flat(&self.q.forward(&next)?)?)
        } else {
            None
        };
        let targets: Vec<f32> = (0..b)
            .map(|i| {
                let row_t = &q_next_target[i * a..(i + 1) * a];
                let best = match &q_next_online {
                    Some(online) => row_t[argmax(&online[i * a..(i + 1) * a])],
                    None => row_t[argmax(row_t)],
                };
                batch.rewards[i] + o.gamma as f32 * (1.0 - batch.terminated[i]) * best
            })
            .collect();
        // Regress Q(s, a) on the target (mean squared error).
        let obs = host_matrix(&batch.obs, b, l)?;
        let actions = Tensor::from_slice(&batch.actions, (b, 1), &Device::Cpu)?;
        let q = self.q.forward(&obs)?.gather(&actions, 1)?.squeeze(1)?;
        let target = Tensor::from_vec(targets, b, &Device::Cpu)?;
        let loss = (q - target)?.sqr()?.mean_all()?;
        let grads = loss.backward()?;
        let g = host_grads(self.q.params(), &grads)?;
        let (scale, _) = clip_factor(&[&g], o.max_grad_norm);
        self.opt.step(self.q.params(), &g, scale)?;
        self.state.updates += 1;
        // Refresh the target network.
        if self
            .state
            .updates
            .is_multiple_of(o.target_update_interval.max(1))
        {
            if o.tau >= 1.0 {
                self.target.params().copy_from(self.q.params())?;
            } else {
                self.target
                    .params()
                    .soft_update_from(self.q.params(), o.tau)?;
            }
        }
        self.state.stats = vec![
            ("td_loss", loss.to_scalar::<f32>()? as f64),
            ("epsilon", c.epsilon(self.state.env_steps)),
        ];
        Ok(())
    }
}
