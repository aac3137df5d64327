//! Benchmarks behind `cargo bench -p ogr-sim` and `ogr bench sim`: (a) world steps per
//! second at high density without the MPC, (b) MPC solve time (average, p50, p99,
//! maximum) in closed loop, (c) full closed-loop steps per second (decode, MPC, world
//! step, signals, observation). Single-threaded; wall-clock timing with `Instant`.

pub mod mpc_table;

use crate::clock::thread_cpu_seconds;
use crate::env::{lane_keeping_driver, Env, EnvConfig};
use crate::error::SimError;
use crate::observation::OBS_LEN;
use crate::scenario::{self, Scenario, ScenarioOptions, Task};
use crate::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::fmt;
use std::time::Instant;

/// Sorted-sample summary: (average, p50, p99, max).
fn summary(v: &mut [f64]) -> (f64, f64, f64, f64) {
    if v.is_empty() {
        return (0.0, 0.0, 0.0, 0.0);
    }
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
    /// Move-blocking comparison on the overtaking closed loop: (control moves, CPU avg,
    /// p99, max in µs, failures).
    pub mpc_variants: Vec<(usize, f64, f64, f64, u64)>,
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
    let mut failures = 0;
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
            failures += env.stats().mpc_failures;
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
    // Move-blocking comparison: the same closed loop with 20 (no blocking), 10 and 5 moves.
    let mut variants = Vec::new();
    for moves in [20usize, 10, 5] {
        let mut c = env_cfg.clone();
        c.mpc.control_moves = moves;
        let mut env = Env::new(Scenario::Overtaking, c)?;
        let mut obs = vec![0.0f32; OBS_LEN];
        let mut cpu = Vec::new();
        let mut fails = 0;
        let mut seed = cfg.seed;
        let task = high(Scenario::Overtaking);
        while cpu.len() < cfg.closed_loop_steps / 3 {
            let mut sig = env.reset(seed, task, &mut obs)?;
            seed += 1;
            loop {
                let st = env.step(lane_keeping_driver(&sig), &mut obs)?;
                cpu.push(env.mpc_stats().last_solve_cpu_s * 1e6);
                sig = st.signals;
                if st.outcome.is_some() || cpu.len() >= cfg.closed_loop_steps / 3 {
                    break;
                }
            }
            fails += env.stats().mpc_failures;
        }
        let (a, _, p, m) = summary(&mut cpu);
        variants.push((moves, a, p, m, fails));
    }
    let (avg, p50, p99, max) = summary(&mut solve_times);
    let (cavg, cp50, cp99, cmax) = summary(&mut solve_cpu);
    Ok(BenchReport {
        scenarios,
        horizon: env_cfg.mpc.horizon,
        control_moves: env_cfg.mpc.control_moves,
        mpc_solves: solve_times.len(),
        mpc_failures: failures,
        mpc_avg_us: avg,
        mpc_p50_us: p50,
        mpc_p99_us: p99,
        mpc_max_us: max,
        mpc_cpu_avg_us: cavg,
        mpc_cpu_p50_us: cp50,
        mpc_cpu_p99_us: cp99,
        mpc_cpu_max_us: cmax,
        mpc_variants: variants,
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
            "(b) MPC solve, N = {}, {} control moves, {} solves, {} failures:",
            self.horizon, self.control_moves, self.mpc_solves, self.mpc_failures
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
        for (m, a, p, x, fl) in &self.mpc_variants {
            writeln!(
                f,
                "    {m:>2} moves ({:>2} QP variables), overtaking: CPU avg {a:.1} us, p99 {p:.1} us, max {x:.1} us, {fl} failures",
                2 * m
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
