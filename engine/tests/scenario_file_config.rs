//! A run's `scenario_file`: validated with the rest of the configuration (its own
//! problems, its family against `scenario`), built by every simulator the run's
//! `sim_config` makes, and its task lists the run's target's.

use ogr_engine::train_config::{Preset, TrainConfig};
use ogr_sim::scenario::builtin;
use ogr_sim::{Env, Scenario};

fn cut_in() -> String {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenarios/four-lane-cut-in.toml"
    );
    std::fs::read_to_string(path).expect("example")
}

#[test]
fn the_file_is_validated_and_every_simulator_builds_it() {
    let mut cfg = TrainConfig::preset(Preset::Tiny);
    cfg.scenario_file = Some(cut_in());
    cfg.validate().expect("valid");
    let env = Env::new(Scenario::Overtaking, cfg.sim_config()).expect("env");
    assert_eq!(env.spec().name, "four-lane-cut-in");
    // The run's target keeps to the file's tasks (no high density) and target tasks.
    let target = cfg.target().expect("target");
    assert_eq!(target.tasks(), env.spec().tasks);
    assert_eq!(target.tasks().len(), 9);
    let weighted: Vec<String> = target
        .target_tasks()
        .iter()
        .map(|(t, _)| t.to_string())
        .collect();
    assert_eq!(weighted, ["medium/mode0", "medium/mode1", "medium/mode2"]);
    assert!(target
        .expert_curriculum()
        .iter()
        .all(|(t, _)| t.density != ogr_sim::scenario::Density::High));
    // Without one, the built-in scenario, as before.
    let plain = TrainConfig::preset(Preset::Tiny);
    let env = Env::new(Scenario::Overtaking, plain.sim_config()).expect("env");
    assert_eq!(
        env.spec(),
        builtin::spec(Scenario::Overtaking).expect("built-in")
    );

    cfg.scenario = "merging".into();
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("of the overtaking family"), "{e}");

    // An intersection file whose tasks lack the movement the run names.
    cfg.scenario = "intersection-right".into();
    let text = builtin::text(Scenario::Intersection)
        .replace(
            "movements = [\"left\", \"straight\", \"right\"]",
            "movements = [\"left\"]",
        )
        .replace(
            "target = [\"high/left\", \"high/straight\", \"high/right\"]",
            "target = [\"high/left\"]",
        );
    cfg.scenario_file = Some(text);
    let e = cfg.validate().unwrap_err().to_string();
    assert!(
        e.contains("lists no task of scenario = \"intersection-right\""),
        "{e}"
    );

    cfg.scenario = "overtaking".into();
    cfg.scenario_file = Some(cut_in().replace("max_steps = 300", "max_steps = -3"));
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("scenario_file:8: field `max_steps`"), "{e}");
}
