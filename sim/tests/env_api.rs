//! The environment contract: errors, observation layout, action semantics, outcomes,
//! signal kinds, rendering.

use ogr_sim::action::Action;
use ogr_sim::env::{lane_keeping_driver, Env, EnvConfig};
use ogr_sim::observation::{self, Layout, LANES_ROW, LANE_SLOTS, NEAREST_ROW, N_NEAREST, OBS_LEN};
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
fn nearest_layout_rows_are_nearest_first_and_zero_padded() {
    let cfg = EnvConfig {
        observation: Layout::Nearest,
        ..EnvConfig::default()
    };
    let mut e = Env::new(Scenario::Overtaking, cfg).expect("env");
    let (row, n) = (NEAREST_ROW, N_NEAREST);
    assert_eq!(e.observation_len(), (n + 1) * row);
    let mut obs = vec![0.0f32; e.observation_len()];
    e.reset(3, task("empty/mode0"), &mut obs).expect("reset");
    assert!(obs[row..].iter().all(|&v| v == 0.0), "no SVs: padding");
    assert!(obs[0] > 0.0, "target ahead of the ego");
    e.reset(3, task("high/mode1"), &mut obs).expect("reset");
    let dist = |r: usize| (obs[r * row] as f64).hypot(obs[r * row + 1] as f64);
    let rows: Vec<usize> = (1..=n)
        .filter(|&r| obs[r * row..(r + 1) * row].iter().any(|&v| v != 0.0))
        .collect();
    assert!(rows.len() >= 3, "dense traffic fills rows");
    for w in rows.windows(2) {
        assert!(dist(w[0]) <= dist(w[1]) + 1e-6, "rows sorted by distance");
    }
    assert!(obs.iter().all(|v| v.is_finite() && v.abs() < 5.0));
}

/// The vehicle rows of a lanes-layout observation.
fn lane_rows(obs: &[f32]) -> Vec<&[f32]> {
    obs.chunks(LANES_ROW).skip(1).collect()
}

#[test]
fn an_empty_slot_is_distinguishable_from_a_vehicle() {
    let mut e = env(Scenario::Overtaking);
    assert_eq!(e.observation_len(), OBS_LEN);
    let mut obs = vec![0.0f32; OBS_LEN];
    // The middle lane of an empty road: every lane slot is empty, and the lanes exist.
    e.reset(3, task("empty/mode0"), &mut obs).expect("reset");
    for (k, r) in lane_rows(&obs).iter().enumerate().take(LANE_SLOTS) {
        assert_eq!(r[4], 0.0, "slot {k}: empty, lane exists");
        assert!(
            r[0].abs() >= 1.5,
            "slot {k}: an empty slot reads as far away: {r:?}"
        );
        assert_eq!(r[5], 0.0, "nothing closes on an empty slot");
    }
    // A vehicle sitting on the ego at its speed has Δx ≈ 0 and presence 1: never the
    // same numbers as an empty slot.
    let mut seen_vehicle = false;
    for seed in 0..20 {
        e.reset(seed, task("high/mode1"), &mut obs).expect("reset");
        for r in lane_rows(&obs) {
            if r[4] == 1.0 {
                seen_vehicle = true;
                assert!(
                    r[0].abs() <= 80.0 / 50.0 + 1e-6 && r[1].abs() < 2.0,
                    "{r:?}"
                );
            } else {
                assert!(r[4] == 0.0 || r[4] == -1.0, "presence is 1, 0 or -1: {r:?}");
                assert!(
                    r[0] != 0.0 || r[4] == -1.0,
                    "empty slots are far away: {r:?}"
                );
            }
        }
    }
    assert!(seen_vehicle, "dense traffic fills slots");
}

#[test]
fn lane_slots_hold_the_leader_and_follower_of_each_lane() {
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut checked = 0;
    for seed in 0..30 {
        e.reset(seed, task("high/mode2"), &mut obs).expect("reset");
        let w = e.world().expect("world");
        let slots = observation::slots(w, Layout::Lanes);
        let rows = lane_rows(&obs);
        for (k, slot) in slots.iter().enumerate().take(LANE_SLOTS) {
            let r = rows[k];
            let Some(i) = slot else { continue };
            checked += 1;
            assert_eq!(r[4], 1.0);
            // Leaders (even slots) ahead, followers (odd) behind.
            if k % 2 == 0 {
                assert!(r[0] > 0.0, "slot {k} leader ahead: {r:?}");
            } else {
                assert!(r[0] <= 0.0, "slot {k} follower behind: {r:?}");
            }
            // Δy in lane widths: the ego lane ~0, the left lane ~+1, the right ~-1.
            let lane_dy: f32 = [0.0, 1.0, -1.0][k / 2];
            assert!((r[1] - lane_dy).abs() < 0.5, "slot {k} lane: {r:?}");
            // No nearer vehicle of that lane and side is left out.
            let me = to_lane_x(w, *i);
            for j in 0..w.traffic.vehicles.len() {
                let x = to_lane_x(w, j);
                let same_lane = (lane_dy_of(w, j) - lane_dy as f64).abs() < 0.5;
                if w.traffic.vehicles[j].active && same_lane && (x > 0.0) == (me > 0.0) {
                    assert!(x.abs() + 1e-9 >= me.abs() || x.abs() > 80.0, "slot {k}");
                }
            }
        }
        // The ego starts in the middle of three lanes: both neighbours exist.
        assert!(rows[..LANE_SLOTS].iter().all(|r| r[4] != -1.0));
    }
    assert!(checked > 60, "{checked}");
    // The left lane of the leftmost lane does not exist: presence -1.
    let cfg = EnvConfig {
        options: ogr_sim::scenario::ScenarioOptions {
            random_ego_lane: true,
        },
        ..EnvConfig::default()
    };
    let mut e = Env::new(Scenario::Overtaking, cfg).expect("env");
    let mut walls = 0;
    for seed in 0..20 {
        e.reset(seed, task("empty/mode0"), &mut obs).expect("reset");
        let idx = e.signals().get(Signal::LaneIndex);
        let rows = lane_rows(&obs);
        let (left, right) = (rows[2][4], rows[4][4]);
        assert_eq!(left == -1.0, idx == 0.0, "seed {seed}: lane {idx}");
        assert_eq!(right == -1.0, idx == 2.0, "seed {seed}: lane {idx}");
        walls += usize::from(left == -1.0 || right == -1.0);
    }
    assert!(walls > 0);
}

/// A vehicle's offset along the ego's lane (straight road: world x) from the ego.
fn to_lane_x(w: &ogr_sim::world::World, i: usize) -> f64 {
    w.traffic.poses[i].pos.x - w.ego_pose().pos.x
}

/// A vehicle's lateral offset from the ego's lane centre, in lane widths.
fn lane_dy_of(w: &ogr_sim::world::World, i: usize) -> f64 {
    let lat = w.ego_lane().expect("lane").1.lateral;
    (w.traffic.poses[i].pos.y - w.ego_pose().pos.y + lat) / ogr_sim::scenario::LANE_WIDTH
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

#[test]
fn target_lane_gaps_follow_the_commanded_lane() {
    use ogr_sim::signals::{GAP_NONE, TTC_MAX};
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut e = env(Scenario::Overtaking);
    let keep = Action {
        waypoint: 4,
        speed: 3,
        lane_change: 1,
    };
    let left = Action {
        lane_change: 0,
        ..keep
    };
    let mut compared = 0;
    for seed in 0..40 {
        let s0 = e.reset(seed, task("high/mode1"), &mut obs).expect("reset");
        // Keeping the lane, the lane the ego moves into is its own.
        let rows = lane_rows(&obs);
        let gap_of = |r: &[f32]| {
            if r[4] == 1.0 {
                ((r[0] as f64 * observation::SV_POS_SCALE).abs()
                    - 0.5 * (ogr_sim::world::EGO_LENGTH + ogr_sim::vehicle::CAR_LENGTH))
                    .max(0.0)
            } else {
                GAP_NONE
            }
        };
        assert!((s0.get(Signal::TargetLaneFrontGap) - gap_of(rows[0])).abs() < 0.05);
        assert!((s0.get(Signal::TargetLaneRearGap) - gap_of(rows[1])).abs() < 0.05);
        let ttc = s0.get(Signal::LeaderTtc);
        assert!((0.0..=TTC_MAX).contains(&ttc));
        // Commanding a lane change to the left: the left lane's leader and follower.
        let st = e.step(left, &mut obs).expect("step");
        if st.outcome.is_some() {
            continue;
        }
        let rows = lane_rows(&obs);
        assert_eq!(st.signals.get(Signal::LaneChange), 1.0);
        assert!(
            (st.signals.get(Signal::TargetLaneRearGap) - gap_of(rows[3])).abs() < 0.05,
            "seed {seed}: {} vs {:?}",
            st.signals.get(Signal::TargetLaneRearGap),
            rows[3]
        );
        assert!((st.signals.get(Signal::TargetLaneFrontGap) - gap_of(rows[2])).abs() < 0.05);
        if rows[3][4] == 1.0 {
            compared += 1;
            // Closing speed: the follower's speed minus the ego's (straight road).
            let dv = -(rows[3][2] as f64) * 20.0;
            let closing = st.signals.get(Signal::TargetLaneRearClosing);
            assert!((closing + dv).abs() < 0.5, "seed {seed}: {closing} vs {dv}");
        } else {
            assert_eq!(st.signals.get(Signal::TargetLaneRearClosing), 0.0);
        }
        let _ = e.step(keep, &mut obs);
    }
    assert!(compared > 5, "{compared}");
}

#[test]
fn the_gap_check_refuses_lane_changes_into_short_gaps() {
    use ogr_sim::env::Controller;
    let run = |check: bool| {
        let cfg = EnvConfig {
            controller: Controller::PurePursuit,
            lane_change_gap_check: check,
            ..EnvConfig::default()
        };
        let mut e = Env::new(Scenario::Overtaking, cfg).expect("env");
        let mut obs = vec![0.0f32; OBS_LEN];
        let (mut collisions, mut changes, mut steps) = (0, 0, 0);
        for seed in 0..30 {
            let mut sig = e.reset(seed, task("high/mode1"), &mut obs).expect("reset");
            for k in 0.. {
                // The rule's speed, and a lane change to one side or the other every 2 s.
                let mut a = lane_keeping_driver(&sig);
                if k % 20 == 0 {
                    a.lane_change = if (k / 20 + seed as usize).is_multiple_of(2) {
                        0
                    } else {
                        2
                    };
                }
                let before = sig.get(Signal::LaneIndex);
                let st = e.step(a, &mut obs).expect("step");
                sig = st.signals;
                steps += 1;
                changes += usize::from(sig.get(Signal::LaneIndex) != before);
                if let Some(o) = st.outcome {
                    collisions += usize::from(o == Outcome::Collision);
                    break;
                }
            }
        }
        (collisions, changes, steps)
    };
    let (free, free_changes, _) = run(false);
    let (checked, checked_changes, _) = run(true);
    assert!(
        free >= 5,
        "lane changes on command crash in dense traffic: {free}"
    );
    assert!(
        checked * 3 <= free,
        "the check prevents most: {checked} vs {free}"
    );
    assert!(checked_changes > 0 && checked_changes < free_changes);
    // Without lane-change commands the check changes nothing.
    let keep = |check: bool| {
        let cfg = EnvConfig {
            controller: Controller::PurePursuit,
            lane_change_gap_check: check,
            ..EnvConfig::default()
        };
        let mut e = Env::new(Scenario::Overtaking, cfg).expect("env");
        let mut obs = vec![0.0f32; OBS_LEN];
        let mut sig = e.reset(4, task("high/mode2"), &mut obs).expect("reset");
        let mut trace = Vec::new();
        for _ in 0..200 {
            let st = e.step(lane_keeping_driver(&sig), &mut obs).expect("step");
            sig = st.signals;
            trace.push(sig);
            if st.outcome.is_some() {
                break;
            }
        }
        trace
    };
    assert_eq!(keep(false), keep(true));
}

/// A clip's frames are those of `clip_steps` for every stride and length: the first is
/// the reset, the last the step that ended the episode.
#[test]
fn clip_steps_end_on_the_last_step_for_every_stride_and_length() {
    use ogr_sim::render::{clip_steps, key_frame_picks};
    for steps in 0..200 {
        for stride in 1..24 {
            let s = clip_steps(steps, stride);
            assert_eq!(s.first(), Some(&0), "steps {steps} stride {stride}");
            assert_eq!(s.last(), Some(&steps), "steps {steps} stride {stride}");
            assert!(s.windows(2).all(|w| w[0] < w[1]));
            assert!((0..=steps).step_by(stride).all(|k| s.contains(&k)));
            for n in 1..8 {
                let picks = key_frame_picks(s.len(), n);
                assert_eq!(
                    picks.last(),
                    Some(&(s.len() - 1)),
                    "the last key frame is the end"
                );
                assert!(picks.len() == 1 || picks[0] == 0, "the first is the reset");
                assert_eq!(picks.len(), n.min(s.len()));
            }
        }
    }
}

/// A collision clip recorded at any stride ends on the collision step, whatever the
/// episode's length: driving at the limit into dense mixed-speed traffic without
/// changing lanes ends in a rear-end collision.
#[test]
fn a_collision_clip_ends_on_the_collision() {
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    let reckless = Action {
        waypoint: 4,
        speed: 4,
        lane_change: 1,
    };
    let mut crashes = 0;
    for seed in 0..12 {
        for stride in [1, 3, 4, 7, 10] {
            e.reset(seed, task("high/mode1"), &mut obs).expect("reset");
            let mut rec = ClipRecorder::new(stride);
            rec.record(&e);
            let mut steps = 0;
            let outcome = loop {
                let st = e.step(reckless, &mut obs).expect("step");
                steps += 1;
                rec.record(&e);
                if let Some(o) = st.outcome {
                    break o;
                }
            };
            rec.finish(&e);
            assert_eq!(rec.steps, ogr_sim::render::clip_steps(steps, stride));
            assert_eq!(rec.frames.len(), rec.steps.len());
            assert_eq!(rec.key_frame_steps(4).last(), Some(&steps));
            if outcome == Outcome::Collision {
                crashes += 1;
            }
        }
    }
    assert!(crashes > 0, "some reckless episode crashed");
}

/// Every signal the catalogue bounds stays within its range on real episodes of every
/// scenario, and reports its `none` value when nothing is there to measure (the empty
/// road has no vehicle ahead or behind).
#[test]
fn signals_keep_the_ranges_and_none_values_the_catalogue_states() {
    let specs = catalogue();
    for sc in [
        Scenario::Overtaking,
        Scenario::Merging,
        Scenario::Intersection,
    ] {
        let mut e = env(sc);
        let tasks = sc.tasks();
        let picks = [tasks[0], tasks[tasks.len() / 2], tasks[tasks.len() - 1]];
        for (k, t) in picks.into_iter().enumerate() {
            let mut obs = vec![0.0f32; OBS_LEN];
            let mut sig = e.reset(k as u64, t, &mut obs).expect("reset");
            for _ in 0..400 {
                for (i, spec) in specs.iter().enumerate() {
                    if let Some([lo, hi]) = spec.range {
                        let v = sig.0[i];
                        assert!(
                            (lo..=hi).contains(&v),
                            "{} = {v} outside [{lo}, {hi}] ({sc:?} {t})",
                            spec.name
                        );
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
    let mut e = env(Scenario::Overtaking);
    let mut obs = vec![0.0f32; OBS_LEN];
    let sig = e.reset(0, task("empty/mode0"), &mut obs).expect("reset");
    for s in [
        Signal::FrontGap,
        Signal::RearGap,
        Signal::MinTtc,
        Signal::LeaderTtc,
    ] {
        assert_eq!(
            Some(sig.get(s)),
            s.spec().none,
            "{} on the empty road",
            s.name()
        );
    }
}

/// An outcome's name (and letter) is what the memory and a job's files store, and reads back.
#[test]
fn outcome_names_read_back() {
    for o in [
        Outcome::Success,
        Outcome::Collision,
        Outcome::OffRoad,
        Outcome::Timeout,
    ] {
        assert_eq!(Outcome::from_name(o.name()), Some(o));
        assert_eq!(Outcome::from_letter(o.letter()), Some(o));
    }
    assert_eq!(Outcome::from_name("crash"), None);
    assert_eq!(Outcome::from_letter('X'), None);
}
