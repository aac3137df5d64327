//! PPO learns a driving-shaped multi-discrete task: 24 observations, heads [5, 5, 3].
//!
//! Each one-step episode shows, in the first 13 observation slots, a one-hot code of the
//! right choice of every head; the reward is the fraction of heads chosen right. A policy
//! whose three heads do not each learn their own mapping cannot pass.

use ogr_policy::{ActMode, Env, EnvError, Ppo, PpoConfig, StepOutcome, VecEnv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

const DIMS: [usize; 3] = [5, 5, 3];

struct CodeBandit {
    rng: ChaCha8Rng,
    want: [usize; 3],
}

impl CodeBandit {
    fn draw(&mut self, obs: &mut [f32]) {
        obs.fill(0.0);
        let mut offset = 0;
        for (h, &d) in DIMS.iter().enumerate() {
            self.want[h] = self.rng.random_range(0..d);
            obs[offset + self.want[h]] = 1.0;
            offset += d;
        }
        // Distractors in the remaining slots.
        for o in &mut obs[offset..] {
            *o = self.rng.random_range(-1.0..1.0);
        }
    }
}

impl Env for CodeBandit {
    fn observation_len(&self) -> usize {
        24
    }
    fn action_dims(&self) -> &[usize] {
        &DIMS
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.draw(obs);
        Ok(())
    }
    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        let right = action
            .iter()
            .zip(&self.want)
            .filter(|(a, w)| a == w)
            .count();
        self.draw(obs);
        Ok(StepOutcome {
            reward: right as f64 / 3.0,
            terminated: true,
            truncated: false,
        })
    }
}

#[test]
fn ppo_learns_three_heads_at_once() {
    std::env::set_var("RAYON_NUM_THREADS", "1");
    let envs = (0..8)
        .map(|_| CodeBandit {
            rng: ChaCha8Rng::seed_from_u64(0),
            want: [0; 3],
        })
        .collect();
    let mut envs = VecEnv::new(envs, 3).unwrap().with_workers(2);
    let config = PpoConfig {
        num_steps: 32,
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        ..PpoConfig::cleanrl()
    };
    let mut ppo = Ppo::new(config, 24, &DIMS, 3).unwrap();
    let summary = ppo
        .train(&mut envs, 40_000, &mut ogr_policy::agent::keep_going)
        .unwrap();
    eprintln!("multi-discrete bandit: {summary:?}");
    // Random play scores (1/5 + 1/5 + 1/3) / 3 ≈ 0.24 on average; demand 0.9.
    let mean = summary.mean_return_last_20.unwrap();
    assert!(mean >= 0.9, "mean reward of the last 20 episodes {mean}");
    // Greedy actions decode the code exactly on fresh observations.
    let mut probe = CodeBandit {
        rng: ChaCha8Rng::seed_from_u64(99),
        want: [0; 3],
    };
    let mut obs = vec![0.0; 24];
    let mut right = 0;
    for _ in 0..100 {
        probe.draw(&mut obs);
        let a = ppo.act(&obs, ActMode::Greedy).unwrap();
        right += usize::from(a == probe.want);
    }
    assert!(right >= 95, "{right} of 100 greedy actions fully right");
}
