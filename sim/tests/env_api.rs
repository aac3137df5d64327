//! The environment contract: errors, observation layout, action semantics, outcomes,
//! signal kinds, rendering.

use ogr_sim::action::Action;
use ogr_sim::env::{lane_keeping_driver, Env, EnvConfig};
use ogr_sim::observation::{N_OBS, OBS_LEN, ROW};
use ogr_sim::render::{render, render_demo_clip, ClipRecorder, HEIGHT, WIDTH};
use ogr_sim::road::Transition;
use ogr_sim::scenario::{Scenario, Task};
use ogr_sim::signals::{catalogue, Signal, SignalKind};
use ogr_sim::{Outcome, SimError};

fn env(sc: Scenario) -> Env {
    Env::new(sc, EnvConfig::default()).expect("env")
}

fn task(s: &str) -> Task {
    s.parse().expect("task")
}

#[test]
fn errors_instead_of_panics() {
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    assert!(matches!(
        e.step(Action::CRUISE, &mut obs),
        Err(SimError::EpisodeNotRunning(_))
    ));
    let mut short = vec![0.0f32; 3];
    assert!(matches!(
        e.reset(0, task("low/mode0"), &mut short),
        Err(SimError::ObservationBuffer { got: 3, .. })
    ));
    let err = e.reset(0, task("low/left"), &mut obs).unwrap_err();
    assert!(matches!(err, SimError::TaskMismatch { .. }), "{err}");
    e.reset(0, task("low/mode0"), &mut obs).expect("reset");
    let bad = Action {
        waypoint: 9,
        speed: 0,
        lane_change: 1,
    };
    assert!(matches!(
        e.step(bad, &mut obs),
        Err(SimError::InvalidAction {
            component: 0,
            value: 9,
            max: 5
        })
    ));
    // Run to the end, then stepping again is an error naming the outcome.
    let mut out = None;
    for _ in 0..1000 {
        if let Some(o) = e.step(Action::CRUISE, &mut obs).expect("step").outcome {
            out = Some(o);
            break;
        }
    }
    let o = out.expect("episode ends");
    let msg = e.step(Action::CRUISE, &mut obs).unwrap_err().to_string();
    assert!(msg.contains(o.name()), "{msg}");
}

#[test]
fn observation_rows_are_nearest_first_and_zero_padded() {
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    assert_eq!(OBS_LEN, (N_OBS + 1) * ROW);
    e.reset(3, task("empty/mode0"), &mut obs).expect("reset");
    assert!(obs[ROW..].iter().all(|&v| v == 0.0), "no SVs: padding");
    assert!(obs[0] > 0.0, "target ahead of the ego");
    e.reset(3, task("high/mode1"), &mut obs).expect("reset");
    let dist = |r: usize| (obs[r * ROW] as f64).hypot(obs[r * ROW + 1] as f64);
    let rows: Vec<usize> = (1..=N_OBS)
        .filter(|&r| obs[r * ROW..(r + 1) * ROW].iter().any(|&v| v != 0.0))
        .collect();
    assert!(rows.len() >= 3, "dense traffic fills rows");
    for w in rows.windows(2) {
        assert!(dist(w[0]) <= dist(w[1]) + 1e-6, "rows sorted by distance");
    }
    assert!(obs.iter().all(|v| v.is_finite() && v.abs() < 5.0));
}

#[test]
fn cruising_an_empty_road_succeeds_in_every_scenario() {
    let mut obs = vec![0.0f32; OBS_LEN];
    for (sc, t) in [
        (Scenario::Overtaking, "empty/mode0"),
        (Scenario::Merging, "empty/mode1"),
        (Scenario::Intersection, "empty/left"),
        (Scenario::Intersection, "empty/straight"),
        (Scenario::Intersection, "empty/right"),
    ] {
        for seed in 0..4 {
            let mut e = env(sc);
            let s0 = e.reset(seed, task(t), &mut obs).expect("reset");
            assert!(s0.get(Signal::RouteLength) > 50.0);
            let mut last = s0;
            let mut outcome = None;
            for _ in 0..600 {
                let st = e.step(Action::CRUISE, &mut obs).expect("step");
                assert!(
                    st.signals.get(Signal::Progress) + 1e-9 >= last.get(Signal::Progress) - 0.5
                );
                last = st.signals;
                if st.outcome.is_some() {
                    outcome = st.outcome;
                    break;
                }
            }
            assert_eq!(outcome, Some(Outcome::Success), "{sc} {t} seed {seed}");
            assert_eq!(last.get(Signal::Success), 1.0);
            assert_eq!(last.get(Signal::DistanceToGoal), 0.0);
            assert_eq!(e.stats().mpc_failures, 0, "{sc} {t} seed {seed}");
        }
    }
}

#[test]
fn right_turn_from_the_inner_lane_plans_a_lane_change() {
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut saw_change = false;
    for seed in 0..20 {
        let mut e = env(Scenario::Intersection);
        e.reset(seed, task("empty/right"), &mut obs).expect("reset");
        let w = e.world().expect("world");
        let first = w.route.steps[0].lane;
        if w.net.lanes[first].index_on_road == 0 {
            assert!(
                w.route
                    .steps
                    .iter()
                    .any(|s| s.transition == Transition::ChangeRight),
                "seed {seed}"
            );
            saw_change = true;
        }
    }
    assert!(saw_change, "some seed starts in the inner lane");
}

#[test]
fn lane_change_and_speed_sub_actions_act() {
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut e = env(Scenario::Overtaking);
    let s0 = e.reset(1, task("empty/mode0"), &mut obs).expect("reset");
    assert_eq!(s0.get(Signal::LaneIndex), 1.0);
    assert_eq!(s0.get(Signal::LaneCount), 3.0);
    assert_eq!(s0.get(Signal::LeftLaneFree), 1.0);
    // Left lane change: A3 = -1 once, then keep.
    let st = e
        .step(
            Action {
                waypoint: 4,
                speed: 3,
                lane_change: 0,
            },
            &mut obs,
        )
        .expect("step");
    assert_eq!(st.signals.get(Signal::LaneChange), 1.0);
    assert_eq!(st.signals.get(Signal::LaneChangeCmd), -1.0);
    let mut s = st.signals;
    for _ in 0..60 {
        s = e
            .step(
                Action {
                    waypoint: 4,
                    speed: 3,
                    lane_change: 1,
                },
                &mut obs,
            )
            .expect("step")
            .signals;
    }
    assert_eq!(s.get(Signal::LaneIndex), 0.0, "ended in the left lane");
    assert!(s.get(Signal::LaneOffset).abs() < 0.3);
    assert_eq!(
        s.get(Signal::LeftLaneFree),
        0.0,
        "no lane left of the leftmost"
    );
    // A left change from the leftmost lane is ignored.
    s = e
        .step(
            Action {
                waypoint: 4,
                speed: 3,
                lane_change: 0,
            },
            &mut obs,
        )
        .expect("step")
        .signals;
    assert!(s.get(Signal::LaneOffset).abs() < 0.5);
    // The nearest waypoint caps the reference speed; A2 = 0 stops the car.
    let st = e
        .step(
            Action {
                waypoint: 0,
                speed: 4,
                lane_change: 1,
            },
            &mut obs,
        )
        .expect("step");
    assert!(st.signals.get(Signal::TargetSpeed) <= 5.0 + 1e-9);
    for _ in 0..80 {
        s = e
            .step(
                Action {
                    waypoint: 2,
                    speed: 0,
                    lane_change: 1,
                },
                &mut obs,
            )
            .expect("step")
            .signals;
    }
    assert!(
        s.get(Signal::EgoSpeed) < 0.2,
        "stopped, v = {}",
        s.get(Signal::EgoSpeed)
    );
    assert!(s.get(Signal::EgoAccel) >= -6.0 - 1e-9);
}

#[test]
fn signal_values_match_their_kinds() {
    let mut obs = vec![0.0f32; OBS_LEN];
    for sc in Scenario::ALL {
        let mut e = env(sc);
        for seed in 0..3 {
            let mut sig = e
                .reset(seed, sc.tasks()[9 + seed as usize % 3], &mut obs)
                .expect("reset");
            for _ in 0..150 {
                for (spec, &v) in catalogue().iter().zip(sig.as_slice()) {
                    assert!(v.is_finite(), "{} = {v}", spec.name);
                    match spec.kind {
                        SignalKind::Bool => assert!(v == 0.0 || v == 1.0, "{} = {v}", spec.name),
                        SignalKind::Int => assert_eq!(v, v.round(), "{}", spec.name),
                        SignalKind::Float => {}
                    }
                }
                let st = e.step(lane_keeping_driver(&sig), &mut obs).expect("step");
                sig = st.signals;
                if st.outcome.is_some() {
                    break;
                }
            }
        }
    }
}

#[test]
fn a_reused_env_replays_a_fresh_one() {
    let mut obs = vec![0.0f32; OBS_LEN];
    let t = task("medium/mode1");
    let run = |e: &mut Env, obs: &mut Vec<f32>| {
        let mut sig = e.reset(11, t, obs).expect("reset");
        let mut trace = Vec::new();
        for _ in 0..100 {
            let st = e.step(lane_keeping_driver(&sig), obs).expect("step");
            sig = st.signals;
            trace.extend(sig.as_slice().iter().map(|v| v.to_bits()));
            if st.outcome.is_some() {
                break;
            }
        }
        trace
    };
    let mut used = env(Scenario::Merging);
    used.reset(5, t, &mut obs).expect("reset");
    for _ in 0..50 {
        let _ = used.step(Action::CRUISE, &mut obs);
    }
    let a = run(&mut used, &mut obs);
    let b = run(&mut env(Scenario::Merging), &mut obs);
    assert_eq!(a, b);
}

#[test]
fn frames_and_clips_are_written() {
    let dir = tempfile::tempdir().expect("tmp");
    for sc in Scenario::ALL {
        let gif = dir.path().join(format!("{sc}.gif"));
        let s = render_demo_clip(sc, sc.default_task(), 2, 30, &gif).expect("gif");
        assert_eq!(s.frames, s.steps + 1);
        let bytes = std::fs::read(&gif).expect("read");
        assert!(bytes.starts_with(b"GIF89a"));
        assert_eq!(u16::from_le_bytes([bytes[6], bytes[7]]) as usize, WIDTH);
        let png = dir.path().join(format!("{sc}.png"));
        render_demo_clip(sc, sc.default_task(), 2, 5, &png).expect("png");
        let bytes = std::fs::read(&png).expect("read");
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"));
    }
    let err = render_demo_clip(
        Scenario::Overtaking,
        task("low/left"),
        0,
        5,
        &dir.path().join("x.gif"),
    )
    .unwrap_err();
    assert!(matches!(err, SimError::TaskMismatch { .. }));
    let err = render_demo_clip(
        Scenario::Overtaking,
        task("low/mode0"),
        0,
        5,
        &dir.path().join("no/such/dir/x.gif"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("no/such/dir"), "{err}");
    // Frame content: ego red and SVs green are drawn.
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    e.reset(1, task("high/mode1"), &mut obs).expect("reset");
    let f = render(&e).expect("frame");
    assert_eq!((f.width, f.height), (WIDTH, HEIGHT));
    let rgb = f.rgb();
    let has = |c: [u8; 3]| rgb.chunks(3).any(|p| p == c);
    assert!(has([220, 30, 30]) && has([40, 190, 60]) && has([255, 230, 0]));
    let mut rec = ClipRecorder::new(2);
    for _ in 0..6 {
        rec.record(&e);
    }
    assert_eq!(rec.frames.len(), 3);
    assert_eq!(rec.key_frames(2).len(), 2);
    assert!(!f.png_bytes().expect("png").is_empty());
}

/// Environments can be moved to worker threads (vectorised rollouts).
#[test]
fn env_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<Env>();
    let h = std::thread::spawn(|| {
        let mut e = env(Scenario::Merging);
        let mut obs = vec![0.0f32; OBS_LEN];
        e.reset(1, task("low/mode0"), &mut obs).expect("reset");
        e.step(Action::CRUISE, &mut obs)
            .expect("step")
            .signals
            .get(Signal::Step)
    });
    assert_eq!(h.join().expect("thread"), 1.0);
}
