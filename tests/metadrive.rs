//! The simulator bridge against the real MetaDrive (installed by
//! `scripts/metadrive-venv.sh` into a venv cached under target/): the shipped adapter
//! places OGR's task on MetaDrive's road, Bullet drives the ego from OGR's MPC command
//! (and gives the acceleration commanded: the adapter's inverse of its vehicle model),
//! an episode replays from its seed, and an executor the adapter lacks is refused by
//! name. Without Python the tests say so loudly and skip, unless `OGR_REQUIRE_METADRIVE`
//! is set (scripts/test.sh sets it), when they fail. (A whole `ogr train --simulator
//! metadrive` run is measured in docs/SIMULATORS.md, not here: minutes of Bullet.)

use ogr_engine::bridge::adapter::Adapter;
use ogr_engine::bridge::{metadrive, Bridge, Simulation, SimulatorName, REPLY_TIMEOUT};
use ogr_sim::env::lane_keeping_driver;
use ogr_sim::{Env, EnvConfig, Scenario, Signal, SimError, Task};
use std::path::{Path, PathBuf};

#[path = "common/venv.rs"]
mod venv;

fn python() -> Option<PathBuf> {
    venv::installed(
        "scripts/metadrive-venv.sh",
        "OGR_REQUIRE_METADRIVE",
        "MetaDrive",
    )
}

fn connect(python: &Path, simulator: SimulatorName) -> Result<Simulation, SimError> {
    let env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let adapter = Adapter::spawn(
        "metadrive",
        python,
        &metadrive::ADAPTER.args(),
        REPLY_TIMEOUT,
    )?;
    let bridge = Bridge::connect(adapter, simulator, env.spec())?;
    Ok(Simulation::bridged(env, bridge))
}

/// The ego's and the first vehicle's poses after `steps` lane-keeping steps of `task`.
fn drive(sim: &mut Simulation, task: &str, seed: u64, steps: usize) -> Vec<f64> {
    let task: Task = task.parse().unwrap();
    let mut obs = vec![0.0f32; sim.observation_len()];
    let mut signals = sim.reset(seed, task, &mut obs).unwrap();
    let (count, _) = metadrive::traffic(task.density);
    let w = sim.world().unwrap();
    assert_eq!(w.traffic.vehicles.len(), count, "the task's vehicles");
    let (x0, y0, v0) = (w.ego.x, w.ego.y, w.ego.v);
    for k in 0..steps {
        let step = sim.step(lane_keeping_driver(&signals), &mut obs).unwrap();
        signals = step.signals;
        assert!(obs.iter().all(|v| v.is_finite()));
        assert!(signals.get(Signal::SimReward).is_finite());
        assert!(
            step.outcome.is_none(),
            "the lane keeper's episode ended at step {k}: {:?}",
            step.outcome
        );
    }
    let w = sim.world().unwrap();
    let t = steps as f64 * w.dt;
    assert!(
        w.ego.x - x0 > 0.5 * v0 * t,
        "Bullet moved the ego along the road: {x0:.1} → {:.1} m in {t} s",
        w.ego.x
    );
    assert!(
        (w.ego.y - y0).abs() < 0.5,
        "the ego kept its lane: y {y0:.2} → {:.2} m",
        w.ego.y
    );
    assert!(w.ego_lane().is_some(), "on one of OGR's lanes");
    let first = w.traffic.poses[0].pos;
    vec![w.ego.x, w.ego.y, w.ego.v, first.x, first.y]
}

#[test]
fn metadrive_drives_ogrs_task_and_replays_it() {
    let Some(python) = python() else { return };
    let mut sim = connect(&python, SimulatorName::MetaDrive).unwrap();
    let hello = sim.bridge_mut().unwrap().hello().clone();
    assert_eq!(
        (hello.simulator.as_str(), hello.version.as_str()),
        ("metadrive", "0.3.0.1")
    );
    let first = drive(&mut sim, "medium/mode1", 3, 40);
    assert_eq!(
        first,
        drive(&mut sim, "medium/mode1", 3, 40),
        "same seed, same episode"
    );
    assert_ne!(
        first,
        drive(&mut sim, "medium/mode1", 4, 40),
        "another seed, another one"
    );
    let times = sim.bridge_mut().unwrap().take_times();
    assert!(
        times.steps == 120 && times.simulator < times.round_trip,
        "{times:?}"
    );
}

#[test]
fn an_executor_metadrive_lacks_is_refused_by_name() {
    let Some(python) = python() else { return };
    let e = connect(&python, SimulatorName::HighwayEnvMeta)
        .unwrap_err()
        .to_string();
    assert!(e.contains("metadrive") && e.contains("not `meta`"), "{e}");
}

#[test]
fn bullet_produces_the_acceleration_ogr_commands() {
    let Some(python) = python() else { return };
    let mut a = Adapter::spawn(
        "metadrive",
        &python,
        &metadrive::ADAPTER.args(),
        REPLY_TIMEOUT,
    )
    .unwrap();
    let _: serde_json::Value = a
        .request(&serde_json::json!({"op": "hello", "protocol": 1}))
        .unwrap();
    let _: serde_json::Value = a
        .request(&serde_json::json!({
            "op": "reset", "seed": 1, "task_name": "empty/mode0", "task": {},
            "map": {"kind": "straight", "lanes": 3, "lane_width": 3.5, "length_m": 700.0,
                    "speed_limit_mps": 20.0},
            "ego": {"x": 100.0, "y": -3.5, "heading": 0.0, "speed": 12.0, "accel": 0.0},
            "executor": "continuous", "dt": 0.1, "wheelbase": 2.7,
        }))
        .unwrap();
    for (accel, steps) in [(1.5, 10), (0.0, 5), (-3.0, 10)] {
        for k in 0..steps {
            let r: serde_json::Value = a
                .request(&serde_json::json!({"op": "step", "accel": accel, "steer": 0.0}))
                .unwrap();
            let got = r["ego"]["accel"].as_f64().unwrap();
            if k > 0 {
                assert!(
                    (got - accel).abs() < 0.1,
                    "commanded {accel} m/s², Bullet gave {got} at step {k}"
                );
            }
        }
    }
}
