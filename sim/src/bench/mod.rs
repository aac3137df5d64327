//! Benchmarks behind `cargo bench -p ogr-sim` and `ogr bench sim`: (a) world steps per
//! second at high density without the MPC, (b) MPC solve time (average, p50, p99,
//! maximum) in closed loop with its counters (solves, QP iterations, the time split
//! between condensing and the QP), and the same closed loop for each QP method and
//! number of control moves side by side, (c) full closed-loop steps per second (decode,
//! MPC, world step, signals, observation). Single-threaded; wall clock and thread CPU
//! time ([`crate::clock`]). The accuracy-versus-time table lives in [`mpc_table`].

pub mod mpc_table;

use crate::clock::thread_cpu_seconds;
use crate::env::{lane_keeping_driver, Env, EnvConfig};
use crate::error::SimError;
use crate::mpc::{MpcStats, QpMethod};
use crate::observation::OBS_LEN;
use crate::scenario::{self, Scenario, ScenarioOptions, Task};
use crate::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt;
use std::time::Instant;

/// Sorted-sample summary: (average, p50, p99, max).
pub fn summary(v: &[f64]) -> (f64, f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0, 0.0);
    }
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    let pick = |q: f64| v[((n as f64 - 1.0) * q).round() as usize];
    (
        v.iter().sum::<f64>() / n as f64,
        pick(0.5),
        pick(0.99),
        v[n - 1],
    )
}

/// How much work each benchmark does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchConfig {
    /// World steps per scenario for (a).
    pub world_steps: usize,
    /// Closed-loop steps per scenario for (b) and (c).
    pub closed_loop_steps: usize,
    /// First seed.
    pub seed: u64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        BenchConfig {
            world_steps: 100_000,
            closed_loop_steps: 10_000,
            seed: 1,
        }
    }
}

impl BenchConfig {
    /// A small configuration for smoke tests.
    pub fn quick() -> BenchConfig {
        BenchConfig {
            world_steps: 2_000,
            closed_loop_steps: 300,
            seed: 1,
        }
    }
}

/// Figures for one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioFigures {
    /// Scenario.
    pub scenario: Scenario,
    /// Task used (high density).
    pub task: Task,
    /// Mean number of surrounding vehicles on the map during (a).
    pub vehicles: f64,
    /// (a) world steps per second without the MPC (wall clock).
    pub world_steps_per_s: f64,
    /// (a) the same by thread CPU time.
    pub world_steps_per_cpu_s: f64,
    /// (c) closed-loop steps per second (wall clock).
    pub closed_loop_steps_per_s: f64,
    /// (c) the same by thread CPU time.
    pub closed_loop_steps_per_cpu_s: f64,
}

/// The benchmark results.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchReport {
    /// Per-scenario figures.
    pub scenarios: Vec<ScenarioFigures>,
    /// MPC horizon N.
    pub horizon: usize,
    /// MPC control moves.
    pub control_moves: usize,
    /// MPC solves timed.
    pub mpc_solves: usize,
    /// MPC failures (fallback used).
    pub mpc_failures: u64,
    /// Average solve time (µs).
    pub mpc_avg_us: f64,
    /// Median (µs).
    pub mpc_p50_us: f64,
    /// 99th percentile (µs).
    pub mpc_p99_us: f64,
    /// Maximum (µs).
    pub mpc_max_us: f64,
    /// Average thread CPU time per solve (µs).
    pub mpc_cpu_avg_us: f64,
    /// Median CPU time (µs).
    pub mpc_cpu_p50_us: f64,
    /// 99th percentile CPU time (µs).
    pub mpc_cpu_p99_us: f64,
    /// Maximum CPU time (µs).
    pub mpc_cpu_max_us: f64,
    /// QP method of the default controller.
    pub mpc_method: QpMethod,
    /// QP iterations: average and largest per solve.
    pub mpc_iterations: (f64, u32),
    /// Active-set solves finished by clarabel.
    pub mpc_qp_fallbacks: u64,
    /// Average wall time per solve of condensing (steps 1–5) and of the QP (step 6) (µs).
    pub mpc_split_us: (f64, f64),
    /// The overtaking closed loop for each QP method and number of control moves.
    pub mpc_variants: Vec<MpcVariant>,
}

/// One QP method at one number of control moves on the overtaking closed loop.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcVariant {
    /// QP method.
    pub method: QpMethod,
    /// Control moves.
    pub moves: usize,
    /// Solves.
    pub solves: u64,
    /// CPU time per solve (µs): average, p99, max.
    pub cpu_us: (f64, f64, f64),
    /// Average QP iterations per solve.
    pub iterations: f64,
    /// Average wall time per solve of condensing and of the QP (µs).
    pub split_us: (f64, f64),
    /// Failed solves.
    pub failures: u64,
}

/// Sums of an MPC's counters over episodes (they are zeroed at every reset).
#[derive(Debug, Clone, Copy, Default)]
struct MpcTotals {
    solves: u64,
    failures: u64,
    fallbacks: u64,
    iterations: u64,
    max_iterations: u32,
    condense_s: f64,
    qp_s: f64,
}

impl MpcTotals {
    fn add(&mut self, s: &MpcStats) {
        self.solves += s.solves;
        self.failures += s.failures;
        self.fallbacks += s.qp_fallbacks;
        self.iterations += s.iterations;
        self.max_iterations = self.max_iterations.max(s.max_iterations);
        self.condense_s += s.condense_s;
        self.qp_s += s.qp_s;
    }

    fn per_solve_us(&self) -> (f64, f64) {
        let n = self.solves.max(1) as f64;
        (self.condense_s / n * 1e6, self.qp_s / n * 1e6)
    }

    fn avg_iterations(&self) -> f64 {
        self.iterations as f64 / self.solves.max(1) as f64
    }
}

fn high(sc: Scenario) -> Task {
    sc.tasks()
        .into_iter()
        .rev()
        .find(|t| t.density == scenario::Density::High && t.mode.index() == 1)
        .unwrap_or(sc.default_task())
}

/// Runs all benchmarks.
pub fn run(cfg: &BenchConfig) -> Result<BenchReport, SimError> {
    let mut scenarios = Vec::new();
    let mut solve_times: Vec<f64> = Vec::new();
    let mut solve_cpu: Vec<f64> = Vec::new();
    let mut totals = MpcTotals::default();
    let env_cfg = EnvConfig::default();
    for sc in Scenario::ALL {
        let task = high(sc);
        // (a) World step, the ego rolling straight on at constant input.
        let mut seed = cfg.seed;
        let mut done = 0;
        let mut elapsed = 0.0;
        let mut cpu = 0.0;
        let mut vehicles = 0usize;
        while done < cfg.world_steps {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            seed += 1;
            let layout = scenario::build(sc, &task, &ScenarioOptions::default(), &mut rng)?;
            let mut w = World::new(layout, true, env_cfg.mpc.dt);
            // 200-step episodes (20 s) keep the traffic near its initial density.
            let n = 200.min(cfg.world_steps - done);
            let mut k = 0;
            while k < n {
                let chunk = 10.min(n - k);
                let t0 = Instant::now();
                let c0 = thread_cpu_seconds();
                for _ in 0..chunk {
                    w.step(0.0, 0.0);
                }
                cpu += thread_cpu_seconds() - c0;
                elapsed += t0.elapsed().as_secs_f64();
                vehicles += w.traffic.active_count() * chunk;
                k += chunk;
            }
            done += n;
        }
        let world_sps = done as f64 / elapsed.max(1e-12);
        // (b) + (c) Closed loop with the built-in driver through the MPC.
        let mut env = Env::new(sc, env_cfg.clone())?;
        let mut obs = vec![0.0f32; OBS_LEN];
        let mut steps = 0;
        let mut loop_time = 0.0;
        let mut loop_cpu = 0.0;
        let mut seed = cfg.seed;
        while steps < cfg.closed_loop_steps {
            let mut sig = env.reset(seed, task, &mut obs)?;
            seed += 1;
            loop {
                let a = lane_keeping_driver(&sig);
                let t0 = Instant::now();
                let c0 = thread_cpu_seconds();
                let st = env.step(a, &mut obs)?;
                loop_cpu += thread_cpu_seconds() - c0;
                loop_time += t0.elapsed().as_secs_f64();
                let ms = env.mpc_stats();
                solve_times.push(ms.last_solve_s * 1e6);
                solve_cpu.push(ms.last_solve_cpu_s * 1e6);
                steps += 1;
                sig = st.signals;
                if st.outcome.is_some() || steps >= cfg.closed_loop_steps {
                    break;
                }
            }
            totals.add(&env.mpc_stats());
        }
        scenarios.push(ScenarioFigures {
            scenario: sc,
            task,
            vehicles: vehicles as f64 / done.max(1) as f64,
            world_steps_per_s: world_sps,
            world_steps_per_cpu_s: done as f64 / cpu.max(1e-12),
            closed_loop_steps_per_s: steps as f64 / loop_time.max(1e-12),
            closed_loop_steps_per_cpu_s: steps as f64 / loop_cpu.max(1e-12),
        });
    }
    // The same closed loop with each QP method at 20 (no blocking), 10 and 5 moves.
    let mut variants = Vec::new();
    for method in [QpMethod::ActiveSet, QpMethod::Clarabel] {
        for moves in [20usize, 10, 5] {
            let mut c = env_cfg.clone();
            c.mpc.control_moves = moves;
            c.mpc.qp = method;
            variants.push(variant(c, cfg)?);
        }
    }
    let (avg, p50, p99, max) = summary(&solve_times);
    let (cavg, cp50, cp99, cmax) = summary(&solve_cpu);
    Ok(BenchReport {
        scenarios,
        horizon: env_cfg.mpc.horizon,
        control_moves: env_cfg.mpc.control_moves,
        mpc_solves: solve_times.len(),
        mpc_failures: totals.failures,
        mpc_avg_us: avg,
        mpc_p50_us: p50,
        mpc_p99_us: p99,
        mpc_max_us: max,
        mpc_cpu_avg_us: cavg,
        mpc_cpu_p50_us: cp50,
        mpc_cpu_p99_us: cp99,
        mpc_cpu_max_us: cmax,
        mpc_method: env_cfg.mpc.qp,
        mpc_iterations: (totals.avg_iterations(), totals.max_iterations),
        mpc_qp_fallbacks: totals.fallbacks,
        mpc_split_us: totals.per_solve_us(),
        mpc_variants: variants,
    })
}

/// The overtaking closed loop (a third of `cfg.closed_loop_steps`) under `env_cfg`.
fn variant(env_cfg: EnvConfig, cfg: &BenchConfig) -> Result<MpcVariant, SimError> {
    let (method, moves) = (env_cfg.mpc.qp, env_cfg.mpc.control_moves);
    let mut env = Env::new(Scenario::Overtaking, env_cfg)?;
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut cpu = Vec::new();
    let mut totals = MpcTotals::default();
    let mut seed = cfg.seed;
    let task = high(Scenario::Overtaking);
    let steps = cfg.closed_loop_steps / 3;
    while cpu.len() < steps {
        let mut sig = env.reset(seed, task, &mut obs)?;
        seed += 1;
        loop {
            let st = env.step(lane_keeping_driver(&sig), &mut obs)?;
            cpu.push(env.mpc_stats().last_solve_cpu_s * 1e6);
            sig = st.signals;
            if st.outcome.is_some() || cpu.len() >= steps {
                break;
            }
        }
        totals.add(&env.mpc_stats());
    }
    let (a, _, p, m) = summary(&cpu);
    Ok(MpcVariant {
        method,
        moves,
        solves: totals.solves,
        cpu_us: (a, p, m),
        iterations: totals.avg_iterations(),
        split_us: totals.per_solve_us(),
        failures: totals.failures,
    })
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "ogr-sim benchmarks (one thread; wall clock, and thread CPU time in brackets)"
        )?;
        writeln!(f, "(a) world step, high density, no MPC:")?;
        for s in &self.scenarios {
            writeln!(
                f,
                "    {:<13} {:<14} {:>5.1} SVs on map  {:>9.0} steps/s  [{:>9.0} steps/CPU-s]",
                s.scenario.name(),
                s.task.to_string(),
                s.vehicles,
                s.world_steps_per_s,
                s.world_steps_per_cpu_s
            )?;
        }
        writeln!(
            f,
            "(b) MPC solve, N = {}, {} control moves, {} QP: {} solves, {} failures, {} clarabel fallbacks, {:.2} QP iterations avg ({} max):",
            self.horizon,
            self.control_moves,
            self.mpc_method.name(),
            self.mpc_solves,
            self.mpc_failures,
            self.mpc_qp_fallbacks,
            self.mpc_iterations.0,
            self.mpc_iterations.1
        )?;
        writeln!(
            f,
            "    wall: avg {:.1} us, p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            self.mpc_avg_us, self.mpc_p50_us, self.mpc_p99_us, self.mpc_max_us
        )?;
        writeln!(
            f,
            "    CPU:  avg {:.1} us, p50 {:.1} us, p99 {:.1} us, max {:.1} us",
            self.mpc_cpu_avg_us, self.mpc_cpu_p50_us, self.mpc_cpu_p99_us, self.mpc_cpu_max_us
        )?;
        writeln!(
            f,
            "    wall split per solve: condensing {:.1} us, QP {:.1} us",
            self.mpc_split_us.0, self.mpc_split_us.1
        )?;
        writeln!(
            f,
            "    overtaking closed loop by QP method and control moves:"
        )?;
        for v in &self.mpc_variants {
            writeln!(
                f,
                "    {:<10} {:>2} moves ({:>2} QP variables): CPU avg {:.1} us, p99 {:.1} us, max {:.1} us; {:.2} iterations; split {:.1} / {:.1} us; {} solves, {} failures",
                v.method.name(),
                v.moves,
                2 * v.moves,
                v.cpu_us.0,
                v.cpu_us.1,
                v.cpu_us.2,
                v.iterations,
                v.split_us.0,
                v.split_us.1,
                v.solves,
                v.failures
            )?;
        }
        writeln!(
            f,
            "(c) closed-loop step (decode, MPC, world step, signals, observation):"
        )?;
        for s in &self.scenarios {
            writeln!(
                f,
                "    {:<13} {:<14} {:>9.0} steps/s  [{:>9.0} steps/CPU-s]",
                s.scenario.name(),
                s.task.to_string(),
                s.closed_loop_steps_per_s,
                s.closed_loop_steps_per_cpu_s
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn quick_bench_runs_and_prints() {
        let r = super::run(&super::BenchConfig::quick()).expect("bench");
        let text = r.to_string();
        assert!(text.contains("(a)") && text.contains("(b)") && text.contains("(c)"));
        assert_eq!(r.scenarios.len(), 3);
        assert!(r.mpc_solves > 0 && r.mpc_failures == 0);
    }
}
