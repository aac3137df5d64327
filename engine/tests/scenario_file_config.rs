//! A run's `scenario_file`: validated with the rest of the configuration (its own
//! problems, its family against `scenario`), and built by every simulator the run's
//! `sim_config` makes.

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

    cfg.scenario = "overtaking".into();
    cfg.scenario_file = Some(cut_in().replace("max_steps = 300", "max_steps = -3"));
    let e = cfg.validate().unwrap_err().to_string();
    assert!(e.contains("scenario_file:8: field `max_steps`"), "{e}");
}
