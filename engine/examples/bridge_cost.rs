//! The simulator bridge's cost per step beside the outside simulator's own step time:
//! the lane keeper drives `--episodes` high-density episodes (OGR's MPC through
//! highway-env's ContinuousAction, or MetaDrive's vehicle with `--simulator
//! metadrive`), and the round trip of each step (request written, reply parsed) is
//! split into the adapter's timing of the simulator's step (highway-env's `_simulate`
//! and its reward, MetaDrive's `env.step`) and the rest — encoding, the pipe, the
//! adapter's reading and writing of states: the bridge. OGR's own work per step
//! (decoding, MPC, signals, observation) is timed apart.
//!
//!   cargo run -p ogr-engine --example bridge_cost -- [--episodes 5] [--task high/mode1]
//!       [--simulator highway-env|metadrive]
//!
//! Needs `scripts/highway-env-venv.sh` (or OGR_HIGHWAY_ENV_PYTHON), or
//! `scripts/metadrive-venv.sh` (or OGR_METADRIVE_PYTHON).

use ogr_engine::bridge::{Simulation, SimulatorName};
use ogr_sim::env::lane_keeping_driver;
use ogr_sim::{EnvConfig, Scenario, Task};
use std::time::{Duration, Instant};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let arg = |name: &str, default: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1).cloned())
            .unwrap_or_else(|| default.to_string())
    };
    let episodes: u64 = arg("--episodes", "5").parse()?;
    let task: Task = arg("--task", "high/mode1").parse()?;
    let simulator =
        <SimulatorName as clap::ValueEnum>::from_str(&arg("--simulator", "highway-env"), false)?;
    let mut sim = Simulation::new(simulator, Scenario::Overtaking, EnvConfig::default())?;
    let mut obs = vec![0.0f32; sim.observation_len()];
    let mut total = Duration::ZERO;
    for seed in 0..episodes {
        let mut signals = sim.reset(100 + seed, task, &mut obs)?;
        sim.bridge_mut().map(|b| b.take_times());
        loop {
            let t = Instant::now();
            let step = sim.step(lane_keeping_driver(&signals), &mut obs)?;
            total += t.elapsed();
            signals = step.signals;
            if step.outcome.is_some() {
                break;
            }
        }
        let times = sim.bridge_mut().map(|b| b.take_times()).unwrap_or_default();
        report(simulator, seed, &times, total);
        total = Duration::ZERO;
    }
    Ok(())
}

fn report(
    simulator: SimulatorName,
    seed: u64,
    t: &ogr_engine::bridge::BridgeTimes,
    total: Duration,
) {
    let n = t.steps.max(1) as f64;
    let us = |d: Duration| d.as_secs_f64() * 1e6 / n;
    let sim = us(t.simulator);
    let bridge = us(t.round_trip) - sim;
    let ogr = us(total) - us(t.round_trip);
    println!(
        "episode {seed}: {} steps; per step: {simulator} {sim:.0} µs, bridge {bridge:.0} µs ({:.1} %), OGR's own (MPC, signals, observation) {ogr:.0} µs",
        t.steps,
        100.0 * bridge / sim.max(1e-9)
    );
}
