//! The simulator bridge against the real highway-env (installed by
//! `scripts/highway-env-venv.sh` into a venv cached under target/): the protocol round
//! trip through the shipped adapter with both executors, and a tiny
//! `ogr train --simulator highway-env` run. Without Python the tests say so loudly and
//! skip, unless `OGR_REQUIRE_HIGHWAY_ENV` is set (scripts/test.sh sets it), when they fail.

use ogr_engine::bridge::adapter::Adapter;
use ogr_engine::bridge::{highway_env, Bridge, Simulation, SimulatorName, REPLY_TIMEOUT};
use ogr_sim::env::lane_keeping_driver;
use ogr_sim::{Env, EnvConfig, Outcome, Scenario, Signal, Task};
use std::path::{Path, PathBuf};
use std::process::Command;

#[path = "common/venv.rs"]
mod venv;

/// The venv's Python, or None (said loudly) without Python.
fn python() -> Option<PathBuf> {
    venv::installed(
        "scripts/highway-env-venv.sh",
        "OGR_REQUIRE_HIGHWAY_ENV",
        "highway-env",
    )
}

fn bridged(python: &Path, simulator: SimulatorName) -> Simulation {
    let env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let adapter = Adapter::spawn(
        "highway-env",
        python,
        &highway_env::ADAPTER.args(),
        REPLY_TIMEOUT,
    )
    .unwrap();
    let bridge = Bridge::connect(adapter, simulator, env.spec()).unwrap();
    assert_eq!(bridge.hello().simulator, "highway-env");
    Simulation::bridged(env, bridge)
}

/// Drives one episode with the lane keeper; returns (steps, outcome, vehicles seen).
fn drive(sim: &mut Simulation, task: &str, seed: u64, steps: usize) -> (usize, Option<Outcome>) {
    let task: Task = task.parse().unwrap();
    let mut obs = vec![0.0f32; sim.observation_len()];
    let mut signals = sim.reset(seed, task, &mut obs).unwrap();
    let (count, _) = highway_env::traffic(task.density);
    assert_eq!(
        sim.world().unwrap().traffic.vehicles.len(),
        count,
        "highway-env placed the task's vehicles"
    );
    let x0 = sim.world().unwrap().ego.x;
    for k in 0..steps {
        let step = sim.step(lane_keeping_driver(&signals), &mut obs).unwrap();
        signals = step.signals;
        let r = signals.get(Signal::SimReward);
        assert!(
            (0.0..=1.0).contains(&r),
            "highway-env's reward {r} at step {k}"
        );
        assert!(obs.iter().all(|v| v.is_finite()));
        if step.outcome.is_some() {
            return (k + 1, step.outcome);
        }
    }
    let w = sim.world().unwrap();
    assert!(
        w.ego.x > x0 + 5.0,
        "the ego moved along the road: {x0} → {}",
        w.ego.x
    );
    assert!(w.ego_lane().is_some(), "the ego is on one of OGR's lanes");
    (steps, None)
}

#[test]
fn the_protocol_round_trips_with_the_real_adapter() {
    let Some(python) = python() else { return };
    let mut sim = bridged(&python, SimulatorName::HighwayEnv);
    let (n, outcome) = drive(&mut sim, "medium/mode0", 3, 60);
    assert!(n >= 20, "ended after {n} steps: {outcome:?}");
    // The same seed and task replay the same episode (highway-env reseeded per reset).
    let first: Vec<f64> = {
        let w = sim.world().unwrap();
        vec![w.ego.x, w.ego.y, w.traffic.poses[0].pos.x]
    };
    drive(&mut sim, "medium/mode0", 3, n.min(60));
    let w = sim.world().unwrap();
    assert_eq!(first, vec![w.ego.x, w.ego.y, w.traffic.poses[0].pos.x]);
    let times = sim.bridge_mut().unwrap().take_times();
    assert!(
        times.steps > 0 && times.simulator < times.round_trip,
        "{times:?}"
    );

    // The meta-action executor: highway-env's own controllers drive the ego.
    let mut meta = bridged(&python, SimulatorName::HighwayEnvMeta);
    let (n, outcome) = drive(&mut meta, "low/mode1", 5, 40);
    assert!(n >= 20, "ended after {n} steps: {outcome:?}");
}

#[test]
fn a_tiny_training_run_on_highway_env_completes() {
    let Some(python) = python() else { return };
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args([
            "train",
            "--simulator",
            "highway-env",
            "--preset",
            "tiny",
            "--seed",
            "7",
            "--out",
        ])
        .arg(&run)
        .env(highway_env::ADAPTER.python_var, &python)
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{text}");
    assert!(text.contains("final policy"), "{text}");
    let config = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(config.contains("simulator = \"highway-env\""), "{config}");
    assert!(run.join("report.md").exists());

    let out = Command::new(env!("CARGO_BIN_EXE_ogr"))
        .args(["registry", "signals", "--simulator", "highway-env"])
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let table = String::from_utf8_lossy(&out.stdout);
    let row = table
        .lines()
        .find(|l| l.starts_with("sv_collision"))
        .unwrap();
    assert!(row.contains("no: highway-env resolves"), "{row}");
    let row = table.lines().find(|l| l.starts_with("sim_reward")).unwrap();
    assert!(row.contains("yes"), "{row}");
}
