//! `DrivingEnv` on the real simulator, registry and sandbox: a decision held for k
//! simulation steps is exactly k single steps under the same action.

use ogr_agents::glue::load_registry;
use ogr_agents::tasks::{Curriculum, TaskWeight};
use ogr_engine::driving_env::DrivingEnv;
use ogr_policy::Env;
use ogr_sandbox::{Limits, RewardProgram, ScriptSource};
use ogr_sim::{Env as SimEnv, EnvConfig, Scenario, OBS_LEN};
use std::path::Path;

const REWARD: &str = "fn reward(obs) { #{ progress: obs.progress_step, speed: 0.1 * obs.speed_ratio, alive: -0.01 } }";

fn env(interval: usize) -> DrivingEnv {
    env_with(REWARD, interval)
}

fn env_with(reward: &str, interval: usize) -> DrivingEnv {
    let registry =
        load_registry(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../observation_registry.toml"))
            .expect("the shipped registry loads");
    let program = RewardProgram::compile(
        &ScriptSource::rhai("held.rhai", reward),
        &registry,
        &Limits::default(),
    )
    .expect("the reward compiles");
    let sim =
        SimEnv::new(Scenario::Overtaking, EnvConfig::default()).expect("the simulator builds");
    let curriculum = Curriculum {
        tasks: vec![TaskWeight {
            task: "low/mode0".parse().unwrap(),
            weight: 1.0,
        }],
    };
    DrivingEnv::new(sim, &registry, program, curriculum)
        .expect("the frame builder builds")
        .with_decision_interval(interval)
}

#[test]
fn a_held_decision_is_the_sum_of_its_simulation_steps() {
    let (mut held, mut single) = (env(3), env(1));
    assert_eq!(held.decision_interval(), 3);
    let (mut obs_h, mut obs_s) = (vec![0.0f32; OBS_LEN], vec![0.0f32; OBS_LEN]);
    held.reset(11, &mut obs_h).unwrap();
    single.reset(11, &mut obs_s).unwrap();
    let mut decisions = 0;
    'episode: loop {
        // Accelerate along the lane, then keep going: the episode must end eventually.
        let action = [2usize, 4, 1];
        let h = held.step(&action, &mut obs_h).unwrap();
        decisions += 1;
        let mut sum = 0.0;
        for _ in 0..3 {
            let s = single.step(&action, &mut obs_s).unwrap();
            sum += s.reward;
            if s.terminated || s.truncated {
                assert_eq!((h.terminated, h.truncated), (s.terminated, s.truncated));
                assert!((h.reward - sum).abs() <= 1e-9 * sum.abs().max(1.0));
                assert_eq!(obs_h, obs_s, "the final observations agree");
                break 'episode;
            }
        }
        assert!(
            !h.terminated && !h.truncated,
            "the held decision ended early"
        );
        assert!(
            (h.reward - sum).abs() <= 1e-9 * sum.abs().max(1.0),
            "{} vs {sum}",
            h.reward
        );
        assert_eq!(
            obs_h, obs_s,
            "the observation after the decision is the third step's"
        );
        assert!(decisions < 10_000, "the episode never ended");
    }
    let (h, s) = (held.drain_finished(), single.drain_finished());
    assert_eq!(h.len(), 1);
    assert_eq!(
        h, s,
        "the same episode: length in simulation steps, return, component sums"
    );
    assert_eq!(held.take_times().steps, u64::from(h[0].length));
    assert!(h[0].length > 3, "the episode lasted several decisions");
}

/// A reward evaluated by call names a component when it first returns it; the episode's
/// component sums hold every component named so far, and they add up to the return.
#[test]
fn a_component_named_late_is_in_the_episode_sums() {
    // `late` appears only from the sixth step on, under a map mutated in a loop (which
    // keeps the script in its interpreted call form).
    let late = r#"
        fn reward(obs) {
            let m = #{ progress: obs.progress_step };
            for i in 0..1 { if obs.step > 5 { m["late"] = 0.5; } }
            m
        }
    "#;
    let mut e = env_with(late, 1);
    let mut obs = vec![0.0f32; OBS_LEN];
    e.reset(3, &mut obs).unwrap();
    assert!(
        !e.components().iter().any(|c| c == "late"),
        "`late` is not known before it is returned"
    );
    let mut ret = 0.0;
    let mut steps = 0;
    loop {
        let s = e.step(&[2usize, 4, 1], &mut obs).unwrap();
        ret += s.reward;
        steps += 1;
        if s.terminated || s.truncated {
            break;
        }
    }
    assert!(steps > 10, "the episode lasted past the sixth step");
    let ep = &e.drain_finished()[0];
    let names: Vec<&str> = ep.components.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["progress", "late"]);
    let late_sum = ep.components[1].1;
    assert!(
        (late_sum - 0.5 * f64::from(ep.length - 5)).abs() < 1e-9,
        "{late_sum}"
    );
    let sum: f64 = ep.components.iter().map(|(_, v)| v).sum();
    assert!((sum - ret).abs() < 1e-9 && (sum - ep.ret).abs() < 1e-9);
}
