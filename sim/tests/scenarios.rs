//! Scenario-level behaviour tests (seeded).

use ogr_sim::collision::boxes_overlap;
use ogr_sim::env::{Controller, Env, EnvConfig};
use ogr_sim::scenario::{self, Density, Scenario, ScenarioOptions, Task};
use ogr_sim::vehicle::{CAR_LENGTH, CAR_WIDTH};
use ogr_sim::world::{World, EGO_LENGTH, EGO_WIDTH, OFF_ROAD_MARGIN};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Every scenario's reset is collision-free (ego vs SVs and SV vs SV, ego on the road)
/// and traffic-rule compliant (everyone on a lane, no one above the speed limit) for
/// 1,000 seeds, cycling through all tasks at every density.
#[test]
fn reset_is_collision_free_for_1000_seeds() {
    for sc in Scenario::ALL {
        let tasks = sc.tasks();
        for seed in 0..1000u64 {
            let task = tasks[seed as usize % tasks.len()];
            let opts = ScenarioOptions {
                random_ego_lane: seed % 2 == 0,
            };
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let layout = scenario::build(sc, &task, &opts, &mut rng).expect("build");
            let w = World::new(layout, true, 0.1);
            assert!(
                !w.ego_collision,
                "{sc} {task} seed {seed}: ego overlaps an SV at reset"
            );
            assert_eq!(
                w.sv_collisions, 0,
                "{sc} {task} seed {seed}: SVs overlap at reset"
            );
            assert!(
                !w.off_road(),
                "{sc} {task} seed {seed}: ego off road at reset"
            );
            let ego = w.ego_pose();
            for p in &w.traffic.poses {
                assert!(
                    !boxes_overlap(&ego, EGO_LENGTH + 2.0, EGO_WIDTH, p, CAR_LENGTH, CAR_WIDTH)
                        || sc == Scenario::Intersection,
                    "{sc} {task} seed {seed}: SV within 1 m of the ego's bumpers"
                );
                assert!(
                    w.net.on_road(p.pos, OFF_ROAD_MARGIN),
                    "{sc} seed {seed}: SV off road"
                );
            }
            for v in &w.traffic.vehicles {
                assert!(
                    v.v <= w.net.lanes[v.lane].speed_limit + 1e-9,
                    "{sc} seed {seed}: SV starts above the limit"
                );
            }
            let (ego_lane, _) = w.ego_lane().expect("ego on a lane");
            assert!(
                w.ego.v <= w.net.lanes[ego_lane].speed_limit,
                "{sc} seed {seed}: ego starts above the limit"
            );
            assert!(
                w.traffic.vehicles.len() >= task.density.vehicle_count(sc) * 9 / 10,
                "{sc} {task} seed {seed}: too few SVs placed"
            );
        }
    }
}

/// Surrounding vehicles alone (ego parked off the map) collide with each other in under
/// 1% of 1,000 seeded high-density episodes per scenario. Episodes run the scenario's
/// full step limit (400 steps = 40 s for overtaking and merging, 300 = 30 s for the
/// intersection), cycling through the three high-density tasks.
#[test]
fn traffic_alone_rarely_collides_at_high_density() {
    for sc in Scenario::ALL {
        let tasks: Vec<Task> = sc
            .tasks()
            .into_iter()
            .filter(|t| t.density == Density::High)
            .collect();
        let mut bad = 0;
        let mut changes = 0usize;
        for seed in 0..1000u64 {
            let task = tasks[seed as usize % tasks.len()];
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let layout =
                scenario::build(sc, &task, &ScenarioOptions::default(), &mut rng).expect("build");
            let mut w = World::new(layout, false, 0.1);
            let lanes0: Vec<usize> = w.traffic.vehicles.iter().map(|v| v.lane).collect();
            for _ in 0..w.max_steps {
                w.step(0.0, 0.0);
                if w.sv_collisions > 0 {
                    break;
                }
            }
            changes += w
                .traffic
                .vehicles
                .iter()
                .zip(lanes0)
                .filter(|(v, l0)| v.lane != *l0)
                .count();
            if w.sv_collision_total > 0 {
                bad += 1;
            }
        }
        assert!(
            bad < 10,
            "{sc}: {bad} of 1000 high-density episodes had SV-SV collisions"
        );
        assert!(changes > 0, "{sc}: traffic should move between lanes");
    }
}

/// An ego driving straight at 12 m/s into a stopped vehicle ahead collides.
#[test]
fn driving_straight_into_a_stopped_vehicle_collides() {
    let task: Task = "empty/mode0".parse().expect("task");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut layout = scenario::build(
        Scenario::Overtaking,
        &task,
        &ScenarioOptions::default(),
        &mut rng,
    )
    .expect("build");
    let ego_lane = layout.route.steps[0].lane;
    let centre_s = layout.ego.x + 1.35;
    let params = ogr_sim::vehicle::DrivingStyle::Normal.params(10.0, &mut rng);
    let mut stopped = ogr_sim::traffic::Sv::new(0, ego_lane, centre_s + 40.0, 0.0, params);
    stopped.parked = true;
    layout.traffic = vec![stopped];
    layout.ego.v = 12.0;
    let mut w = World::new(layout, true, 0.1);
    let mut hit = false;
    for _ in 0..100 {
        w.step(0.0, 0.0);
        if w.ego_collision {
            hit = true;
            break;
        }
    }
    assert!(hit, "expected a collision");
    assert_eq!(w.outcome(), Some(ogr_sim::world::Outcome::Collision));
}

fn rollout(sc: Scenario, task: Task, seed: u64, controller: Controller) -> Vec<u64> {
    let cfg = EnvConfig {
        controller,
        ..EnvConfig::default()
    };
    let mut env = Env::new(sc, cfg).expect("env");
    let mut obs = vec![0.0f32; ogr_sim::observation::OBS_LEN];
    let mut trace = Vec::new();
    env.reset(seed, task, &mut obs).expect("reset");
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xabc);
    for _ in 0..120 {
        use rand::Rng;
        let a = ogr_sim::action::Action::from_indices([
            rng.random_range(2..5),
            rng.random_range(1..5),
            rng.random_range(0..3),
        ])
        .expect("a");
        let st = env.step(a, &mut obs).expect("step");
        trace.extend(obs.iter().map(|v| v.to_bits() as u64));
        trace.extend(st.signals.as_slice().iter().map(|v| v.to_bits()));
        let w = env.world().expect("world");
        trace.extend([
            w.ego.x.to_bits(),
            w.ego.y.to_bits(),
            w.ego.psi.to_bits(),
            w.ego.v.to_bits(),
        ]);
        if st.outcome.is_some() {
            break;
        }
    }
    trace
}

/// The same seed and the same actions give bit-identical trajectories.
#[test]
fn determinism_bit_identical() {
    for sc in Scenario::ALL {
        let task = sc.tasks()[10];
        let a = rollout(sc, task, 42, Controller::Mpc);
        let b = rollout(sc, task, 42, Controller::Mpc);
        assert_eq!(a, b, "{sc}: MPC rollouts differ");
        let c = rollout(sc, task, 43, Controller::Mpc);
        assert_ne!(a, c, "{sc}: different seeds should differ");
        let d = rollout(sc, task, 7, Controller::PurePursuit);
        let e = rollout(sc, task, 7, Controller::PurePursuit);
        assert_eq!(d, e);
    }
}

/// In the running traffic, every MOBIL lane change starts into a free gap (no body in
/// the target lane within a car length plus 2 m), and at the intersection no two
/// vehicles ever hold reservations of conflicting connectors.
#[test]
fn lane_changes_start_into_free_gaps_and_reservations_never_conflict() {
    let mut starts = 0;
    for sc in Scenario::ALL {
        let task = sc
            .tasks()
            .into_iter()
            .rfind(|t| t.density == Density::High)
            .expect("task");
        for seed in 0..100u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let layout =
                scenario::build(sc, &task, &ScenarioOptions::default(), &mut rng).expect("build");
            let mut w = World::new(layout, false, 0.1);
            let mut changing: Vec<bool> = w
                .traffic
                .vehicles
                .iter()
                .map(|v| v.from_lane.is_some())
                .collect();
            for _ in 0..200 {
                w.step(0.0, 0.0);
                let vs = &w.traffic.vehicles;
                for (i, v) in vs.iter().enumerate() {
                    let now = v.from_lane.is_some();
                    if now && !changing[i] {
                        starts += 1;
                        for (j, o) in vs.iter().enumerate() {
                            if j != i && o.active && o.occupies(v.lane) {
                                assert!(
                                    (o.s - v.s).abs() >= CAR_LENGTH + 2.0,
                                    "{sc} seed {seed}: vehicle {i} cut into an occupied gap"
                                );
                            }
                        }
                    }
                    changing[i] = now;
                }
                let held: Vec<usize> = vs.iter().filter_map(|v| v.reserved).collect();
                for (a, &ca) in held.iter().enumerate() {
                    for &cb in &held[a + 1..] {
                        assert!(
                            ca == cb || !w.net.conflict(ca, cb),
                            "{sc} seed {seed}: conflicting reservations {ca} and {cb}"
                        );
                    }
                }
            }
        }
    }
    assert!(starts > 100, "lane changes exercised: {starts}");
}

/// While the ego stands inside the intersection on its connector, no surrounding
/// vehicle is granted a connector that conflicts with the ego's (every style yields to
/// an ego already in the conflict area); vehicles on non-conflicting movements still go.
#[test]
fn traffic_yields_to_an_ego_inside_the_intersection() {
    let task: Task = "high/left".parse().expect("task");
    let mut granted_conflicting = 0;
    let mut granted_other = 0;
    for seed in 0..40u64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut layout = scenario::build(
            Scenario::Intersection,
            &task,
            &ScenarioOptions::default(),
            &mut rng,
        )
        .expect("build");
        let conn = layout.ego_connector.expect("connector");
        // Park the ego in the middle of its connector.
        let c = &layout.net.lanes[conn];
        let (p, h) = c.centre.pose_at(c.length() * 0.5);
        layout.ego = ogr_sim::vehicle::BicycleState {
            x: p.x - 1.35 * h.cos(),
            y: p.y - 1.35 * h.sin(),
            psi: h,
            v: 0.0,
        };
        let mut w = World::new(layout, true, 0.1);
        let before: Vec<Option<usize>> = w.traffic.vehicles.iter().map(|v| v.reserved).collect();
        let mut had: Vec<bool> = before.iter().map(|r| r.is_some()).collect();
        for _ in 0..150 {
            w.step(-6.0, 0.0);
            assert!(w.in_junction());
            for (i, v) in w.traffic.vehicles.iter().enumerate() {
                if let Some(r) = v.reserved {
                    if !had[i] {
                        if w.net.conflict(r, conn) {
                            granted_conflicting += 1;
                        } else {
                            granted_other += 1;
                        }
                    }
                }
                had[i] = v.reserved.is_some();
            }
        }
    }
    assert_eq!(
        granted_conflicting, 0,
        "vehicles entered conflicting connectors while the ego was inside"
    );
    assert!(granted_other > 0, "non-conflicting movements keep flowing");
}

/// A polite driver on the main road opens a gap for an ego merging from the acceleration
/// lane ahead of it (it slows down more than it would without the ego); an aggressive
/// driver does not yield.
#[test]
fn polite_traffic_yields_to_a_merging_ego() {
    use ogr_sim::vehicle::DrivingStyle;
    let task: Task = "empty/mode0".parse().expect("task");
    let speed_after = |style: DrivingStyle, ego_present: bool| {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut layout = scenario::build(
            Scenario::Merging,
            &task,
            &ScenarioOptions::default(),
            &mut rng,
        )
        .expect("build");
        let (main_right, acc) = (1, 2);
        assert_eq!(layout.net.lanes[main_right].right, Some(acc));
        let acc_lane = &layout.net.lanes[acc];
        let (p, h) = acc_lane.centre.pose_at(15.0);
        layout.ego = ogr_sim::vehicle::BicycleState {
            x: p.x - 1.35,
            y: p.y,
            psi: h,
            v: 12.0,
        };
        let params = style.params(18.0, &mut rng);
        let sv =
            ogr_sim::traffic::Sv::new(1, main_right, acc_lane.station0 + 15.0 - 12.0, 14.0, params);
        layout.traffic.push(sv);
        let mut w = World::new(layout, ego_present, 0.1);
        for _ in 0..15 {
            w.step(0.0, 0.0);
        }
        w.traffic.vehicles[1].v
    };
    let polite_with = speed_after(DrivingStyle::Conservative, true);
    let polite_without = speed_after(DrivingStyle::Conservative, false);
    assert!(
        polite_with < polite_without - 1.0,
        "conservative: {polite_with} with ego vs {polite_without} without"
    );
    let rude_with = speed_after(DrivingStyle::Aggressive, true);
    let rude_without = speed_after(DrivingStyle::Aggressive, false);
    assert!(
        (rude_with - rude_without).abs() < 0.2,
        "aggressive: {rude_with} vs {rude_without}"
    );
}
