//! The on-ramp (the merging family): a two-lane main road, a ramp joining an
//! acceleration lane (the merge zone) on its right that may end at a parked obstacle;
//! the goal is on the main road past the merge zone.

use super::spec::{Flow, OnRampEgo, OnRampRoad, ScenarioSpec};
use super::{
    ego_at, make_sv, mode_speed, place_named, settle_speeds, spacing_ok, Layout, SuccessRule, Task,
    LANE_WIDTH, WAYPOINT_SPACING,
};
use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{astar, LaneKind, RoadNetwork, Route};
use crate::traffic::Sv;
use crate::vehicle::{DrivingStyle, CAR_LENGTH};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

pub(super) fn build(
    spec: &ScenarioSpec,
    road: &OnRampRoad,
    ego_spec: &OnRampEgo,
    task: &Task,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    let mode = ScenarioSpec::speed_mode(task);
    let w = LANE_WIDTH;
    let limit = road.speed_limit_mps;
    let ramp_limit = road.ramp_speed_limit_mps;
    let (merge_start, merge_end) = (road.merge_start_m, road.merge_end_m);
    let mut net = RoadNetwork::default();
    let l0 = net.add_lane(
        &[Vec2::new(0.0, 0.0), Vec2::new(road.length_m, 0.0)],
        w,
        limit,
        LaneKind::Normal,
        0,
        0,
        0.0,
    );
    let l1 = net.add_lane(
        &[Vec2::new(0.0, -w), Vec2::new(road.length_m, -w)],
        w,
        limit,
        LaneKind::Normal,
        0,
        1,
        0.0,
    );
    let acc_y = -2.0 * w;
    let acc = net.add_lane(
        &[Vec2::new(merge_start, acc_y), Vec2::new(merge_end, acc_y)],
        w,
        ramp_limit,
        LaneKind::Ramp,
        0,
        2,
        merge_start,
    );
    // Ramp: a smooth curve from the south-west joining the acceleration lane tangentially.
    let (x0, drop) = (road.ramp_start_m, road.ramp_offset_m);
    let ramp_pts: Vec<Vec2> = (0..=30)
        .map(|k| {
            let t = k as f64 / 30.0;
            Vec2::new(
                x0 + (merge_start - x0) * t,
                acc_y - drop * (1.0 - t) * (1.0 - t),
            )
        })
        .collect();
    let ramp = net.add_lane(&ramp_pts, w, ramp_limit, LaneKind::Ramp, 1, 0, 0.0);
    net.set_neighbours(l0, l1);
    net.set_neighbours(l1, acc);
    net.lanes[ramp].successors.push(acc);

    let ramp_len = net.lanes[ramp].length();
    let ego_s = rng.random_range(ego_spec.start_after_m..(ramp_len - ego_spec.start_before_end_m));
    let (p, h) = net.lanes[ramp].centre.pose_at(ego_s);
    let (lo, hi) = ego_spec.speed;
    let ego = ego_at(p, h, ramp_limit * rng.random_range(lo..hi));
    let steps = astar(&net, ramp, l1)?;
    let route = Route::build(
        &net,
        steps,
        ego_s,
        ego_spec.goal_station_m,
        WAYPOINT_SPACING,
    );

    let mut traffic = Vec::new();
    if road.obstacle_at_end {
        // The parked obstacle at the end of the acceleration lane.
        let acc_len = net.lanes[acc].length();
        let obstacle_params = DrivingStyle::Normal.params(1.0, rng);
        let mut obstacle = Sv::new(
            0,
            acc,
            acc_len - CAR_LENGTH * 0.5 - 0.5,
            0.0,
            obstacle_params,
        );
        obstacle.parked = true;
        traffic.push(obstacle);
    }
    let fixed = traffic.len();
    let named = place_named(spec, &[l0, l1], rng);
    let first_named = traffic.len();
    for mut sv in named {
        sv.id = traffic.len();
        traffic.push(sv);
    }
    let events = super::events_of(spec, first_named);
    let placed = traffic.len();

    let t = &spec.traffic;
    let Flow::Lanes {
        spawn_m,
        speed_modes,
        ..
    } = &t.flow
    else {
        return Err(SimError::Build(
            "an on-ramp's traffic needs lane placement".into(),
        ));
    };
    let count = spec.vehicle_count(task.density);
    let mut tries = 0;
    let ego_station = merge_start - (ramp_len - ego_s);
    while traffic.len() < count + placed && tries < t.placement_tries * count.max(1) {
        tries += 1;
        let lane = if rng.random_bool(0.5) { l0 } else { l1 };
        let s = rng.random_range(spawn_m.0..spawn_m.1);
        if !spacing_ok(&traffic, lane, s, t.min_spacing_m) {
            continue;
        }
        let v_base = mode_speed(speed_modes, mode, limit, s > ego_station, rng);
        let id = traffic.len();
        traffic.push(make_sv(id, lane, s, v_base, limit, t, rng));
    }
    settle_speeds(&mut traffic[fixed..], placed - fixed);
    Ok(Layout {
        net,
        route,
        ego,
        traffic,
        max_steps: spec.max_steps,
        success: SuccessRule::ReachGoalOnMainRoad,
        ego_connector: None,
        events,
    })
}
