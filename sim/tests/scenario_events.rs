//! Scripted events of a scenario file, on the shipped example
//! (`examples/scenarios/four-lane-cut-in.toml`): a named car placed where the file says
//! cuts into the ego's lane when the ego comes within 25 m and brakes to 6 m/s when it
//! comes within 15 m; without events it keeps its lane and speed.

use ogr_sim::scenario::{build_spec, file, ScenarioOptions, ScenarioSpec, Task};
use ogr_sim::world::World;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn example() -> ScenarioSpec {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenarios/four-lane-cut-in.toml");
    file::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Per step: (ego–cutter distance before the step, cutter lane, cutter speed).
fn drive(spec: &ScenarioSpec, seed: u64) -> Vec<(f64, usize, f64)> {
    let task: Task = "empty/mode1".parse().expect("task");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let layout = build_spec(spec, &task, &ScenarioOptions::default(), &mut rng).expect("build");
    let mut w = World::new(layout, true, 0.1);
    let mut out = Vec::new();
    for _ in 0..250 {
        let d = (w.traffic.poses[0].pos - w.ego_pose().pos).norm();
        w.step(0.0, 0.0);
        let c = &w.traffic.vehicles[0];
        out.push((d, c.lane, c.v));
        if w.ego_collision {
            break;
        }
    }
    out
}

#[test]
fn the_cut_in_and_the_brake_fire_on_their_distances() {
    let spec = example();
    assert_eq!(spec.vehicles[0].name, "cutter");
    for seed in 0..4 {
        let run = drive(&spec, seed);
        // The named car starts where the file puts it: lane 2, 40 m ahead, at 10 m/s.
        assert_eq!(run[0].1, 2, "seed {seed}");
        let cut = run
            .iter()
            .position(|&(d, lane, _)| lane == 1 && d <= 25.0)
            .unwrap_or_else(|| panic!("seed {seed}: no cut-in"));
        assert!(
            run[..cut].iter().all(|&(d, lane, _)| lane == 2 && d > 25.0),
            "seed {seed}: moved before its trigger"
        );
        let brake = run
            .iter()
            .position(|&(d, _, _)| d <= 15.0)
            .unwrap_or_else(|| panic!("seed {seed}: the ego never closed in"));
        assert!(brake > cut, "seed {seed}");
        // Before the brake it holds its speed; then it sheds 0.4 m/s a step to 6 m/s.
        assert!(
            run[..brake].iter().all(|r| (r.2 - 10.0).abs() < 1e-9),
            "seed {seed}"
        );
        let (v0, v1) = (run[brake - 1].2, run[brake].2);
        assert!((v0 - v1 - 0.4).abs() < 1e-9, "seed {seed}: {v0} -> {v1}");
        let after: Vec<f64> = run[brake..].iter().map(|r| r.2).collect();
        assert!(
            after.iter().all(|&v| v >= 6.0 - 1e-9),
            "seed {seed}: {after:?}"
        );
        assert!(
            after.iter().any(|&v| (v - 6.0).abs() < 1e-9),
            "seed {seed}: never reached 6 m/s"
        );
    }
}

#[test]
fn without_events_the_named_car_keeps_its_lane_and_speed() {
    let mut spec = example();
    spec.events.clear();
    let run = drive(&spec, 1);
    assert!(run
        .iter()
        .all(|&(_, lane, v)| lane == 2 && (v - 10.0).abs() < 1e-9));
}

#[test]
fn a_timed_lane_change_fires_at_its_time() {
    use ogr_sim::scenario::spec::{EventAction, EventSpec, Trigger};
    let mut spec = example();
    spec.events = vec![EventSpec {
        vehicle: 0,
        trigger: Trigger::Time(1.0),
        action: EventAction::ChangeLane { left: false },
    }];
    let run = drive(&spec, 2);
    // Time 1.0 s is the start of step 10 (0.1 s steps): lane 3 from then on.
    assert!(run[..10].iter().all(|r| r.1 == 2), "{:?}", &run[..12]);
    assert!(run[10..].iter().all(|r| r.1 == 3), "{:?}", &run[..12]);
}

#[test]
fn the_format_doc_shows_the_example_as_shipped() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let doc = std::fs::read_to_string(root.join("docs/SCENARIOS.md")).expect("doc");
    let file = std::fs::read_to_string(root.join("examples/scenarios/four-lane-cut-in.toml"))
        .expect("example");
    let shown = doc
        .split("```toml\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("a toml block");
    let body = &file[file.find("name = ").expect("name")..];
    assert_eq!(
        shown, body,
        "docs/SCENARIOS.md's example differs from the shipped file"
    );
}
