//! The simulator bridge without highway-env: adapters that die, garble or refuse are
//! clear errors naming the simulator (real child processes, `sh` scripts), and a
//! registry variable a simulator cannot fill becomes a structured review request
//! through the agents' missing-variable path. The real highway-env: `tests/highway_env.rs`.

use ogr_agents::agents::{AcceptAll, Agents, Call};
use ogr_agents::context::{RewardAnalysis, TermSpec};
use ogr_agents::prompts::Prompts;
use ogr_agents::scripted::Scripted;
use ogr_engine::bridge::adapter::Adapter;
use ogr_engine::bridge::catalogue::{registry_for, unfilled};
use ogr_engine::bridge::{Bridge, SimulatorName, REPLY_TIMEOUT};
use ogr_sandbox::Limits;
use ogr_sim::{Env, EnvConfig, Scenario, Signal, SimError};
use std::path::Path;
use std::time::Duration;

const HELLO: &str = r#"{"ok": true, "simulator": "fake", "protocol": 1, "executors": ["continuous"], "maps": ["straight"]}"#;

/// An adapter that is the shell script `script` (it reads requests with `read`).
fn shell(script: &str, timeout: Duration) -> Result<Adapter, SimError> {
    Adapter::spawn(
        "fake-sim",
        Path::new("/bin/sh"),
        &["-c".into(), script.into()],
        timeout,
    )
}

fn connect(script: &str) -> Result<Bridge, SimError> {
    let env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    Bridge::connect(
        shell(script, Duration::from_secs(10))?,
        SimulatorName::HighwayEnv,
        env.spec(),
    )
}

fn message(e: SimError) -> String {
    assert!(matches!(e, SimError::External { .. }), "{e:?}");
    e.to_string()
}

#[test]
fn an_adapter_that_dies_at_once_is_an_error_naming_it_and_its_stderr() {
    let e = message(connect("echo 'ImportError: no module highway_env' >&2; exit 3").unwrap_err());
    assert!(e.starts_with("simulator `fake-sim`:"), "{e}");
    assert!(e.contains("no module highway_env"), "{e}");
}

#[test]
fn an_adapter_that_answers_garbage_is_an_error_quoting_it() {
    let e = message(connect("read l; echo 'Traceback (most recent call last):'").unwrap_err());
    assert!(e.contains("not JSON") && e.contains("Traceback"), "{e}");
    let e = message(connect(r#"read l; echo '{"simulator": "x"}'"#).unwrap_err());
    assert!(e.contains("no `ok`"), "{e}");
    let e =
        message(connect(r#"read l; echo '{"ok": false, "error": "bad config key"}'"#).unwrap_err());
    assert!(e.contains("refused: bad config key"), "{e}");
    let e = message(
        connect(r#"read l; echo '{"ok": true, "simulator": "x", "protocol": 9}'"#).unwrap_err(),
    );
    assert!(e.contains("protocol 9"), "{e}");
}

#[test]
fn an_adapter_that_dies_mid_episode_is_an_error_not_a_panic() {
    // Greets, then exits on the first reset.
    let script = format!("read l; echo '{HELLO}'; read l; echo 'killed' >&2; exit 9");
    let bridge = connect(&script).unwrap();
    let env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let mut sim = ogr_engine::bridge::Simulation::bridged(env, bridge);
    let mut obs = vec![0.0f32; sim.observation_len()];
    let e = message(
        sim.reset(1, "low/mode0".parse().unwrap(), &mut obs)
            .unwrap_err(),
    );
    assert!(
        e.contains("closed its output") || e.contains("cannot write"),
        "{e}"
    );
    assert!(e.contains("killed"), "{e}");
}

#[test]
fn a_silent_adapter_is_a_timeout_not_a_hang() {
    let e = message(
        Bridge::connect(
            shell("sleep 30", Duration::from_millis(300)).unwrap(),
            SimulatorName::HighwayEnv,
            Env::new(Scenario::Overtaking, EnvConfig::default())
                .unwrap()
                .spec(),
        )
        .unwrap_err(),
    );
    assert!(e.contains("no reply within 0.3 s"), "{e}");
    assert!(REPLY_TIMEOUT >= Duration::from_secs(30));
}

#[test]
fn a_missing_program_is_an_error_naming_it() {
    let e = message(
        Adapter::spawn(
            "fake-sim",
            Path::new("/no/such/python"),
            &[],
            Duration::from_secs(1),
        )
        .unwrap_err(),
    );
    assert!(e.contains("/no/such/python"), "{e}");
}

#[test]
fn an_intersection_is_refused_by_name() {
    let env = Env::new(Scenario::Intersection, EnvConfig::default()).unwrap();
    let script = format!("read l; echo '{HELLO}'; sleep 5");
    let e = message(
        Bridge::connect(
            shell(&script, Duration::from_secs(10)).unwrap(),
            SimulatorName::HighwayEnv,
            env.spec(),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("intersection family") && e.contains("straight roads"),
        "{e}"
    );
}

fn registry() -> ogr_sandbox::Registry {
    ogr_agents::glue::load_registry(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"),
    )
    .unwrap()
}

#[test]
fn each_catalogue_drops_only_what_its_simulator_cannot_fill() {
    let r = registry();
    assert_eq!(registry_for(SimulatorName::Ogr, &r), (r.clone(), vec![]));
    assert_eq!(
        registry_for(SimulatorName::HighwayEnv, &r).1,
        Vec::<String>::new()
    );
    assert_eq!(
        registry_for(SimulatorName::HighwayEnvMeta, &r).1,
        ["target_speed"]
    );
    assert!(unfilled(SimulatorName::Ogr, Signal::SimReward).is_some());
    assert!(unfilled(SimulatorName::HighwayEnv, Signal::SimReward).is_none());
    assert!(unfilled(SimulatorName::HighwayEnv, Signal::SvCollision).is_some());
    // MetaDrive: OGR's MPC drives it, so only other vehicles' contacts are its own.
    assert_eq!(
        registry_for(SimulatorName::MetaDrive, &r).1,
        Vec::<String>::new()
    );
    assert!(unfilled(SimulatorName::MetaDrive, Signal::SimReward).is_none());
    let why = unfilled(SimulatorName::MetaDrive, Signal::SvCollision).unwrap();
    assert!(why.contains("MetaDrive"), "{why}");
}

#[test]
fn a_variable_the_simulator_cannot_fill_becomes_a_review_request() {
    // With DiscreteMetaAction there is no OGR reference speed: a reward that reads
    // `target_speed` on highway-env-meta is a review request, and the generator is asked
    // to do without it; on highway-env (the MPC executor) the same script is accepted.
    const WANTS: &str = "```rhai\nfn reward(obs) {\n    #{ progress: obs.progress_step, track: -abs(obs.ego_speed - obs.target_speed) }\n}\n```";
    const WITHOUT: &str =
        "```rhai\nfn reward(obs) {\n    #{ progress: obs.progress_step, time: -0.01 }\n}\n```";
    let prompts = Prompts::embedded();
    let analysis = RewardAnalysis {
        serves_plan: String::new(),
        diagnosis: "start".into(),
        terms: vec![TermSpec {
            name: "progress".into(),
            meaning: "m".into(),
            kind: "dense".into(),
            range: [-1.0, 1.0],
            emphasis: 1.0,
        }],
    };
    let full = registry();
    let (meta, dropped) = registry_for(SimulatorName::HighwayEnvMeta, &full);
    let ctx = |registry: &ogr_sandbox::Registry| ogr_agents::context::RewardGeneratorContext {
        plan: Default::default(),
        scenario: ogr_agents::context::ScenarioInfo::with_default_text(Scenario::Overtaking),
        stage: 1,
        variables: ogr_agents::context::variables_of(registry),
        analysis: analysis.clone(),
        trajectories: vec![],
        metrics: vec![],
        previous_script: None,
        dialogue: vec![],
    };
    assert_eq!(dropped, ["target_speed"]);
    let vlm = Scripted::new(&[WANTS, WITHOUT]);
    let agents = Agents::new(&vlm, &prompts);
    let out = agents
        .generate_reward(
            &ctx(&meta),
            &meta,
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0),
        )
        .expect("done without the variable");
    assert_eq!(out.value.reviews.len(), 1, "{:?}", out.value.reviews);
    let draft = &out.value.reviews[0];
    assert_eq!(draft.variable, "target_speed");
    assert!(
        draft.read.is_some(),
        "the request points at the read: {draft:?}"
    );
    assert_eq!(out.value.components, ["progress", "time"]);

    let (continuous, _) = registry_for(SimulatorName::HighwayEnv, &full);
    let vlm = Scripted::new(&[WANTS]);
    let agents = Agents::new(&vlm, &prompts);
    let out = agents
        .generate_reward(
            &ctx(&continuous),
            &continuous,
            &Limits::default(),
            &AcceptAll,
            Call::text(1, 0, 0),
        )
        .expect("accepted");
    assert!(out.value.reviews.is_empty());
    assert_eq!(out.value.components, ["progress", "track"]);
}
