//! A world given from outside (`world::external`) is the in-process world when it is
//! given the in-process world's states: an episode replayed from its recorded vehicle
//! states gives bit-identical observations, signals and outcomes, on every scenario
//! family and both observation layouts; bad states are errors naming the field.

use ogr_sim::env::{lane_keeping_driver, Env, EnvConfig};
use ogr_sim::observation::Layout;
use ogr_sim::world::external::{Anchor, ExternalState, VehicleState};
use ogr_sim::{Action, Outcome, Scenario, SimError, Task};

/// The driver of the recorded episode: lane keeping with a lane change now and then, so
/// that the replay crosses lanes and brakes.
fn driver(step: usize, signals: &ogr_sim::Signals) -> Action {
    let mut a = lane_keeping_driver(signals);
    if step % 37 == 5 {
        a.lane_change = 0;
    } else if step % 53 == 20 {
        a.lane_change = 2;
    }
    a
}

fn bits(obs: &[f32]) -> Vec<u32> {
    obs.iter().map(|v| v.to_bits()).collect()
}

fn signal_bits(s: &ogr_sim::Signals) -> Vec<u64> {
    s.as_slice().iter().map(|v| v.to_bits()).collect()
}

/// Runs one in-process episode, recording the states after reset and after every step,
/// then replays them into a second environment whose world is given from outside.
fn replay_matches(scenario: Scenario, task: &str, seed: u64, layout: Layout) -> usize {
    let task: Task = task.parse().unwrap();
    let cfg = EnvConfig {
        observation: layout,
        ..EnvConfig::default()
    };
    let mut env = Env::new(scenario, cfg.clone()).unwrap();
    let n = env.observation_len();
    let mut obs = vec![0.0f32; n];
    let mut signals = env.reset(seed, task, &mut obs).unwrap();
    let mut record = vec![(
        ExternalState::of_world(env.world().unwrap()),
        bits(&obs),
        signal_bits(&signals),
        None,
    )];
    let mut actions = Vec::new();
    for k in 0..400 {
        let a = driver(k, &signals);
        let step = env.step(a, &mut obs).unwrap();
        signals = step.signals;
        actions.push(a);
        record.push((
            ExternalState::of_world(env.world().unwrap()),
            bits(&obs),
            signal_bits(&signals),
            step.outcome,
        ));
        if step.outcome.is_some() {
            break;
        }
    }

    let mut ext = Env::new(scenario, cfg).unwrap();
    let mut obs2 = vec![0.0f32; n];
    // The seed picks the route (the ego's lane, its start); the states come from outside.
    let s0 = ext
        .reset_with(seed, task, &mut obs2, |w| w.set_external(&record[0].0))
        .unwrap();
    assert_eq!(
        bits(&obs2),
        record[0].1,
        "{scenario} {task}: first observation"
    );
    assert_eq!(
        signal_bits(&s0),
        record[0].2,
        "{scenario} {task}: first signals"
    );
    for (k, a) in actions.iter().enumerate() {
        let (state, obs_bits, sig_bits, outcome) = &record[k + 1];
        let step = ext
            .step_with(*a, &mut obs2, |w, [acc, steer]| {
                let input = w.limit_input(acc, steer);
                w.advance_external(input, state)
            })
            .unwrap();
        assert_eq!(
            &bits(&obs2),
            obs_bits,
            "{scenario} {task}: observation of step {k}"
        );
        assert_eq!(
            &signal_bits(&step.signals),
            sig_bits,
            "{scenario} {task}: signals of step {k}"
        );
        assert_eq!(
            &step.outcome, outcome,
            "{scenario} {task}: outcome of step {k}"
        );
    }
    actions.len()
}

#[test]
fn a_replayed_world_is_bit_identical_to_the_simulators_own() {
    let mut steps = 0;
    for (scenario, task) in [
        (Scenario::Overtaking, "high/mode2"),
        (Scenario::Merging, "high/mode1"),
        (Scenario::Intersection, "high/left"),
    ] {
        for layout in Layout::ALL {
            steps += replay_matches(scenario, task, 11, layout);
        }
    }
    assert!(
        steps > 300,
        "the episodes were too short to test much: {steps} steps"
    );
}

#[test]
fn the_sources_own_verdicts_decide_the_outcome() {
    let mut env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let mut obs = vec![0.0f32; env.observation_len()];
    let task: Task = "low/mode0".parse().unwrap();
    env.reset(3, task, &mut obs).unwrap();
    let mut state = ExternalState::of_world(env.world().unwrap());
    state.collision = Some(true);
    let step = env
        .step_with(Action::CRUISE, &mut obs, |w, [a, d]| {
            let input = w.limit_input(a, d);
            w.advance_external(input, &state)
        })
        .unwrap();
    assert_eq!(step.outcome, Some(Outcome::Collision));

    env.reset(3, task, &mut obs).unwrap();
    let mut state = ExternalState::of_world(env.world().unwrap());
    state.off_road = Some(true);
    let step = env
        .step_with(Action::CRUISE, &mut obs, |w, [a, d]| {
            w.advance_external([a, d], &state)
        })
        .unwrap();
    assert_eq!(step.outcome, Some(Outcome::OffRoad));
}

#[test]
fn a_centre_anchored_ego_lands_on_the_same_rear_axle() {
    let mut env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let mut obs = vec![0.0f32; env.observation_len()];
    env.reset(5, "medium/mode1".parse().unwrap(), &mut obs)
        .unwrap();
    let w = env.world().unwrap().clone();
    let centre = w.ego_pose();
    let mut state = ExternalState::of_world(&w);
    state.ego = VehicleState {
        x: centre.pos.x,
        y: centre.pos.y,
        heading: centre.psi,
        speed: w.ego.v,
        accel: 0.0,
    };
    state.ego_anchor = Anchor::Centre;
    let mut w2 = w.clone();
    w2.set_external(&state).unwrap();
    assert!((w2.ego.x - w.ego.x).abs() < 1e-9 && (w2.ego.y - w.ego.y).abs() < 1e-9);
    assert_eq!(w2.ego_lane().map(|l| l.0), w.ego_lane().map(|l| l.0));
}

#[test]
fn a_non_finite_state_is_an_error_naming_the_vehicle_and_field() {
    let mut env = Env::new(Scenario::Overtaking, EnvConfig::default()).unwrap();
    let mut obs = vec![0.0f32; env.observation_len()];
    env.reset(5, "medium/mode1".parse().unwrap(), &mut obs)
        .unwrap();
    let mut state = ExternalState::of_world(env.world().unwrap());
    state.others[2].speed = f64::NAN;
    let err = env
        .step_with(Action::CRUISE, &mut obs, |w, u| {
            w.advance_external(u, &state)
        })
        .unwrap_err();
    assert!(matches!(err, SimError::External { .. }), "{err}");
    let text = err.to_string();
    assert!(
        text.contains("vehicle 2") && text.contains("`speed`"),
        "{text}"
    );
}
