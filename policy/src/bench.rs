//! Throughput and latency figures of the learners (`cargo bench -p ogr-policy`, or the
//! CLI's `ogr bench policy`).
//!
//! Run with a fast allocator (the bench binary uses mimalloc) and, for networks this small,
//! `RAYON_NUM_THREADS=1`: candle's gemm otherwise spreads every small matmul over threads,
//! which costs more than it saves on a 2-core machine.

use std::fmt;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::agent::{keep_going, ActMode};
use crate::cartpole::CartPole;
use crate::distributions::sample_heads;
use crate::error::Result;
use crate::ppo::{Ppo, PpoConfig, RolloutBuffer};
use crate::rollout::VecEnv;

/// CleanRL-shaped PyTorch CPU PPO on CartPole on the project's 2-core machine (64×64
/// network, 4 environments, one thread), as measured for issue 4: the reference the
/// throughput goal (3×) is stated against.
pub const PYTORCH_REFERENCE_STEPS_PER_S: f64 = 5_500.0;

/// What to measure and how long.
#[derive(Debug, Clone, Copy)]
pub struct BenchOptions {
    /// Environment steps of the PPO training-throughput run.
    pub ppo_steps: u64,
    /// Repetitions of the paper-network update measurements.
    pub update_reps: usize,
    /// Repetitions of the inference-latency measurement.
    pub inference_reps: usize,
    /// Epochs of the paper-settings update phase (the paper: 50).
    pub phase_epochs: usize,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            ppo_steps: 100_000,
            update_reps: 5,
            inference_reps: 20_000,
            phase_epochs: 50,
        }
    }
}

impl BenchOptions {
    /// A run of a few seconds, for smoke tests.
    pub fn quick() -> Self {
        BenchOptions {
            ppo_steps: 4_096,
            update_reps: 1,
            inference_reps: 200,
            phase_epochs: 1,
        }
    }
}

/// The figures, printed by its `Display`.
#[derive(Debug, Clone)]
pub struct BenchReport {
    /// `RAYON_NUM_THREADS` as seen by candle (or "unset").
    pub rayon_threads: String,
    /// PPO training throughput on CartPole, CleanRL settings (env steps per second,
    /// collection and updates included).
    pub ppo_steps_per_s: f64,
    /// Environment steps of that run.
    pub ppo_steps: u64,
    /// One gradient step of the paper's networks on a 2,048-sample minibatch (ms).
    pub paper_grad_step_ms: f64,
    /// A full PPO update phase with the paper's settings (`phase_epochs` epochs, paper: 50,
    /// × 4 minibatches of 512) on a 2,048-sample rollout (ms).
    pub paper_update_phase_ms: f64,
    /// Epochs of that phase.
    pub phase_epochs: usize,
    /// Sampling actions for 8 observations with the paper's actor (µs, median).
    pub paper_inference_8_us: f64,
    /// Sampling actions for 8 observations with the 64×64 actor (µs, median).
    pub small_inference_8_us: f64,
    /// `try_clone` of the paper-sized PPO learner, weights and Adam state (µs, median).
    pub paper_clone_us: f64,
    /// One step of 8 environments that each cost ~50 µs, on 1 worker thread (µs, median).
    pub vec_step_1_worker_us: f64,
    /// The same on 2 worker threads (µs, median).
    pub vec_step_2_workers_us: f64,
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ogr-policy benchmarks (candle CPU, RAYON_NUM_THREADS={})",
            self.rayon_threads
        )?;
        writeln!(
            f,
            "  PPO training on CartPole (4 envs, 128-step rollouts, 4 epochs, 4 minibatches, 64x64 ReLU): \
             {:.0} env steps/s over {} steps = {:.1}x the {:.0} steps/s PyTorch reference",
            self.ppo_steps_per_s,
            self.ppo_steps,
            self.ppo_steps_per_s / PYTORCH_REFERENCE_STEPS_PER_S,
            PYTORCH_REFERENCE_STEPS_PER_S
        )?;
        writeln!(
            f,
            "  paper network (actor 24-256-128-13, critic 24-256-128-1), one gradient step on a 2048-sample batch: {:.2} ms",
            self.paper_grad_step_ms
        )?;
        writeln!(
            f,
            "  paper network, full update phase ({} epochs x 4 minibatches of 512) on a 2048-sample rollout: {:.1} ms",
            self.phase_epochs, self.paper_update_phase_ms
        )?;
        writeln!(
            f,
            "  batched inference, 8 observations (forward + sampling): paper actor {:.1} us, 64x64 actor {:.1} us",
            self.paper_inference_8_us, self.small_inference_8_us
        )?;
        writeln!(
            f,
            "  exact copy (try_clone) of the paper-sized PPO learner with its Adam state: {:.0} us",
            self.paper_clone_us
        )?;
        writeln!(
            f,
            "  VecEnv step of 8 environments costing ~50 us each: {:.0} us on 1 worker, {:.0} us on 2 workers",
            self.vec_step_1_worker_us, self.vec_step_2_workers_us
        )
    }
}

/// An environment whose step burns about `cost_us` microseconds of CPU.
struct Busy {
    cost_us: u64,
    state: f32,
}

impl crate::env::Env for Busy {
    fn observation_len(&self) -> usize {
        DRIVING_OBS
    }
    fn action_dims(&self) -> &[usize] {
        &DRIVING_ACTIONS
    }
    fn reset(
        &mut self,
        seed: u64,
        obs: &mut [f32],
    ) -> std::result::Result<(), crate::error::EnvError> {
        self.state = (seed % 7) as f32;
        obs.fill(self.state);
        Ok(())
    }
    fn step(
        &mut self,
        action: &[usize],
        obs: &mut [f32],
    ) -> std::result::Result<crate::env::StepOutcome, crate::error::EnvError> {
        let t = Instant::now();
        while t.elapsed().as_micros() < u128::from(self.cost_us) {
            self.state = std::hint::black_box(self.state * 0.999 + action[0] as f32);
        }
        obs.fill(self.state);
        Ok(crate::env::StepOutcome {
            reward: 0.0,
            terminated: false,
            truncated: false,
        })
    }
}

fn vec_step_us(workers: usize, reps: usize) -> Result<f64> {
    let envs = (0..8)
        .map(|_| Busy {
            cost_us: 50,
            state: 0.0,
        })
        .collect();
    let mut envs = VecEnv::new(envs, 0)?.with_workers(workers);
    let actions = vec![0usize; 8 * DRIVING_ACTIONS.len()];
    let mut out = crate::rollout::StepBatch::default();
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        envs.step(&actions, &mut out)?;
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok(median(times))
}

/// Observation length and action heads of the driving policy (5 tracked objects).
const DRIVING_OBS: usize = 24;
const DRIVING_ACTIONS: [usize; 3] = [5, 5, 3];

fn synthetic_rollout(ppo: &mut Ppo, samples: usize, rng: &mut ChaCha8Rng) -> Result<RolloutBuffer> {
    synthetic_rollout_of(ppo, DRIVING_OBS, samples, rng)
}

fn synthetic_rollout_of(
    ppo: &mut Ppo,
    obs_len: usize,
    samples: usize,
    rng: &mut ChaCha8Rng,
) -> Result<RolloutBuffer> {
    let obs: Vec<f32> = (0..samples * obs_len)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let logits = crate::nets::to_host_flat(&ppo.actor().forward_host(&obs, samples)?)?;
    let width = logits.len() / samples;
    let mut actions = vec![0; samples * DRIVING_ACTIONS.len()];
    let mut log_probs = Vec::with_capacity(samples);
    for (row, out) in logits
        .chunks(width)
        .zip(actions.chunks_mut(DRIVING_ACTIONS.len()))
    {
        log_probs.push(sample_heads(row, &DRIVING_ACTIONS, rng, out));
    }
    let values = ppo.values(&obs)?;
    Ok(RolloutBuffer {
        obs,
        actions,
        log_probs,
        values,
        rewards: (0..samples).map(|_| rng.random_range(-1.0..1.0)).collect(),
        dones: vec![false; samples],
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn inference_us(ppo: &mut Ppo, obs_len: usize, reps: usize) -> Result<f64> {
    let obs: Vec<f32> = (0..8 * obs_len).map(|i| (i as f32 * 0.37).sin()).collect();
    for _ in 0..reps.min(100) {
        ppo.act(&obs, ActMode::Sample)?;
    }
    let mut times = Vec::with_capacity(reps);
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        std::hint::black_box(ppo.act(&obs, ActMode::Sample)?);
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    Ok(median(times))
}

/// How [`update_phase_ms`] runs the update.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum UpdatePath {
    /// Through candle's autograd, one graph per minibatch (the update before issue 20).
    Candle,
    /// Fused on host buffers, one thread.
    Fused,
    /// Fused, the actor and the critic on two threads (a stage's last branch).
    FusedTwoThreads,
}

impl UpdatePath {
    /// Every path, the yardstick first.
    pub const ALL: [UpdatePath; 3] = [
        UpdatePath::Candle,
        UpdatePath::Fused,
        UpdatePath::FusedTwoThreads,
    ];

    /// The word that selects it on a command line.
    pub fn key(self) -> &'static str {
        match self {
            UpdatePath::Candle => "candle",
            UpdatePath::Fused => "fused",
            UpdatePath::FusedTwoThreads => "two-threads",
        }
    }

    /// A short label.
    pub fn name(self) -> &'static str {
        match self {
            UpdatePath::Candle => "candle autograd",
            UpdatePath::Fused => "fused, 1 thread",
            UpdatePath::FusedTwoThreads => "fused, 2 threads",
        }
    }
}

/// Milliseconds of one whole update phase (median of `reps`) of a PPO learner with the
/// paper's networks and `epochs` × `minibatches` over a synthetic rollout of `samples`
/// observations of `obs_len` (the driving action heads), run the `path` way.
pub fn update_phase_ms(
    obs_len: usize,
    samples: usize,
    minibatches: usize,
    epochs: usize,
    reps: usize,
    path: UpdatePath,
) -> Result<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let config = PpoConfig {
        update_epochs: epochs.max(1),
        num_minibatches: minibatches.max(1),
        ..PpoConfig::paper()
    };
    let mut ppo = Ppo::new(config, obs_len, &DRIVING_ACTIONS, 0)?;
    let rollout = synthetic_rollout_of(&mut ppo, obs_len, samples, &mut rng)?;
    let (adv, ret) = (rollout.rewards.clone(), rollout.values.clone());
    let mut times = Vec::new();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        match path {
            UpdatePath::Candle => ppo.update_through_candle(&rollout, &adv, &ret)?,
            UpdatePath::Fused => drop(ppo.update_on(&rollout, &adv, &ret, false)?),
            UpdatePath::FusedTwoThreads => drop(ppo.update_on(&rollout, &adv, &ret, true)?),
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(times))
}

/// Runs every measurement.
pub fn run(options: BenchOptions) -> Result<BenchReport> {
    let rayon_threads = std::env::var("RAYON_NUM_THREADS").unwrap_or_else(|_| "unset".into());

    // PPO training throughput, CleanRL's CartPole settings.
    let mut envs = VecEnv::new((0..4).map(|_| CartPole::new()).collect(), 0)?;
    let mut ppo = Ppo::new(PpoConfig::cleanrl(), 4, &[2], 0)?;
    let t = Instant::now();
    let summary = ppo.train(&mut envs, options.ppo_steps, &mut keep_going)?;
    let ppo_steps_per_s = summary.env_steps as f64 / t.elapsed().as_secs_f64();

    // The paper's networks on driving-shaped data.
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let one_step = PpoConfig {
        update_epochs: 1,
        num_minibatches: 1,
        ..PpoConfig::paper()
    };
    let mut paper = Ppo::new(one_step, DRIVING_OBS, &DRIVING_ACTIONS, 0)?;
    let rollout = synthetic_rollout(&mut paper, 2048, &mut rng)?;
    let (adv, ret) = (rollout.rewards.clone(), rollout.values.clone());
    paper.update(&rollout, &adv, &ret)?;
    let mut steps = Vec::new();
    for _ in 0..options.update_reps.max(1) * 4 {
        let t = Instant::now();
        paper.update(&rollout, &adv, &ret)?;
        steps.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let paper_grad_step_ms = median(steps);

    let phase = PpoConfig {
        update_epochs: options.phase_epochs.max(1),
        ..PpoConfig::paper()
    };
    let mut full = Ppo::new(phase, DRIVING_OBS, &DRIVING_ACTIONS, 0)?;
    let mut phases = Vec::new();
    for _ in 0..options.update_reps.max(1) {
        let t = Instant::now();
        full.update(&rollout, &adv, &ret)?;
        phases.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let paper_update_phase_ms = median(phases);

    let paper_inference_8_us = inference_us(&mut full, DRIVING_OBS, options.inference_reps)?;
    let small_inference_8_us = inference_us(&mut ppo, 4, options.inference_reps)?;
    let mut clones = Vec::new();
    for _ in 0..(options.update_reps * 20).max(1) {
        let t = Instant::now();
        std::hint::black_box(full.try_clone()?);
        clones.push(t.elapsed().as_secs_f64() * 1e6);
    }
    let paper_clone_us = median(clones);
    let vec_reps = (options.inference_reps / 20).max(5);
    let vec_step_1_worker_us = vec_step_us(1, vec_reps)?;
    let vec_step_2_workers_us = vec_step_us(2, vec_reps)?;
    Ok(BenchReport {
        rayon_threads,
        ppo_steps_per_s,
        ppo_steps: summary.env_steps,
        paper_grad_step_ms,
        paper_update_phase_ms,
        phase_epochs: options.phase_epochs.max(1),
        paper_inference_8_us,
        small_inference_8_us,
        paper_clone_us,
        vec_step_1_worker_us,
        vec_step_2_workers_us,
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn quick_bench_runs_and_prints() {
        let report = super::run(super::BenchOptions::quick()).unwrap();
        let text = report.to_string();
        assert!(
            report.ppo_steps_per_s > 0.0 && text.contains("env steps/s"),
            "{text}"
        );
    }
}
