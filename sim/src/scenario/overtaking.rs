//! The straight multi-lane road (the overtaking family): lanes along +x, lane 0 the
//! leftmost, the ego on one of them, the goal a given distance ahead.

use super::spec::{Flow, ScenarioSpec, StraightEgo, StraightRoad};
use super::{
    ego_at, make_sv, mode_speed, place_named, settle_speeds, spacing_ok, Layout, ScenarioOptions,
    SuccessRule, Task, LANE_WIDTH, WAYPOINT_SPACING,
};
use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{LaneKind, RoadNetwork, Route, RouteStep, Transition};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub(super) fn build(
    spec: &ScenarioSpec,
    road: &StraightRoad,
    ego_spec: &StraightEgo,
    task: &Task,
    opts: &ScenarioOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    let mode = ScenarioSpec::speed_mode(task);
    let limit = road.speed_limit_mps;
    let w = LANE_WIDTH;
    let mut net = RoadNetwork::default();
    let lanes: Vec<usize> = (0..road.lanes)
        .map(|i| {
            let y = -(i as f64) * w;
            net.add_lane(
                &[Vec2::new(0.0, y), Vec2::new(road.length_m, y)],
                w,
                limit,
                LaneKind::Normal,
                0,
                i,
                0.0,
            )
        })
        .collect();
    for pair in lanes.windows(2) {
        net.set_neighbours(pair[0], pair[1]);
    }

    let ego_lane = if opts.random_ego_lane {
        lanes[rng.random_range(0..road.lanes)]
    } else {
        lanes[ego_spec.lane]
    };
    let ego_s = ego_spec.start_m;
    let y = net.lanes[ego_lane].centre.pose_at(0.0).0.y;
    let (lo, hi) = ego_spec.speed;
    let ego = ego_at(Vec2::new(ego_s, y), 0.0, limit * rng.random_range(lo..hi));
    let route = Route::build(
        &net,
        vec![RouteStep {
            lane: ego_lane,
            transition: Transition::Start,
        }],
        ego_s,
        ego_s + ego_spec.goal_distance_m,
        WAYPOINT_SPACING,
    );

    let mut traffic = place_named(spec, &lanes, rng);
    let named = traffic.len();
    let t = &spec.traffic;
    let Flow::Lanes {
        spawn_m,
        clear_of_ego_m,
        speed_modes,
    } = &t.flow
    else {
        return Err(SimError::Build(
            "a straight road's traffic needs lane placement".into(),
        ));
    };
    let count = spec.vehicle_count(task.density);
    let mut tries = 0;
    while traffic.len() < named + count && tries < t.placement_tries * count.max(1) {
        tries += 1;
        let lane = lanes[rng.random_range(0..road.lanes)];
        let s = rng.random_range(spawn_m.0..spawn_m.1);
        let clear_ego = match clear_of_ego_m {
            Some((same, _)) if lane == ego_lane => (s - ego_s).abs() > *same,
            Some((_, other)) => (s - ego_s).abs() > *other,
            None => true,
        };
        if !clear_ego || !spacing_ok(&traffic, lane, s, t.min_spacing_m) {
            continue;
        }
        let v_base = mode_speed(speed_modes, mode, limit, s > ego_s, rng);
        let id = traffic.len();
        traffic.push(make_sv(id, lane, s, v_base, limit, t, rng));
    }
    settle_speeds(&mut traffic, named);
    Ok(Layout {
        net,
        route,
        ego,
        traffic,
        max_steps: spec.max_steps,
        success: SuccessRule::ReachGoal,
        ego_connector: None,
        events: super::events_of(spec, 0),
    })
}
