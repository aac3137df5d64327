//! Trains the paper's network on a synthetic driving-shaped environment, for profiling.
//!
//! `cargo run --release -p ogr-policy --example profile_paper -- [epochs] [minibatches]`

use ogr_policy::{Env, EnvError, Ppo, PpoConfig, StepOutcome, VecEnv};

#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// 24 observations, [5, 5, 3] actions, reward for matching a target pattern.
struct Synthetic {
    t: u64,
}

impl Env for Synthetic {
    fn observation_len(&self) -> usize {
        24
    }
    fn action_dims(&self) -> &[usize] {
        &[5, 5, 3]
    }
    fn reset(&mut self, seed: u64, obs: &mut [f32]) -> Result<(), EnvError> {
        self.t = seed % 97;
        obs.iter_mut()
            .enumerate()
            .for_each(|(i, o)| *o = ((self.t + i as u64) as f32 * 0.1).sin());
        Ok(())
    }
    fn step(&mut self, action: &[usize], obs: &mut [f32]) -> Result<StepOutcome, EnvError> {
        self.t += 1;
        obs.iter_mut()
            .enumerate()
            .for_each(|(i, o)| *o = ((self.t + i as u64) as f32 * 0.1).sin());
        let reward = if action[0] == (self.t % 5) as usize {
            1.0
        } else {
            0.0
        };
        Ok(StepOutcome {
            reward,
            terminated: false,
            truncated: self.t.is_multiple_of(200),
        })
    }
}

fn main() -> ogr_policy::Result<()> {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let config = PpoConfig {
        num_steps: 2048,
        update_epochs: args.first().copied().unwrap_or(10),
        num_minibatches: args.get(1).copied().unwrap_or(1),
        ..PpoConfig::paper()
    };
    let mut envs = VecEnv::new(vec![Synthetic { t: 0 }], 0)?;
    let mut ppo = Ppo::new(config, 24, &[5, 5, 3], 0)?;
    let t = std::time::Instant::now();
    ppo.train(&mut envs, 2048 * 3, &mut ogr_policy::agent::keep_going)?;
    println!(
        "{} updates in {:.2} s",
        ppo.updates(),
        t.elapsed().as_secs_f64()
    );
    Ok(())
}
