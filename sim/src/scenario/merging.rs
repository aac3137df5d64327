//! On-ramp merging: a two-lane main road, an on-ramp joining through a 100 m acceleration
//! lane that ends at a parked obstacle; the goal is on the main road past the merge area.

use super::{
    ego_at, make_sv, mode_speed, settle_speeds, spacing_ok, Layout, SuccessRule, Task, TaskMode,
    LANE_WIDTH, WAYPOINT_SPACING,
};
use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{astar, LaneKind, RoadNetwork, Route};
use crate::scenario::{Scenario, SpeedMode};
use crate::traffic::Sv;
use crate::vehicle::{DrivingStyle, CAR_LENGTH};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Main road length (m).
pub const ROAD_LENGTH: f64 = 600.0;
/// Main road speed limit (m/s).
pub const SPEED_LIMIT: f64 = 20.0;
/// Ramp speed limit (m/s).
pub const RAMP_LIMIT: f64 = 15.0;
/// Station where the acceleration lane starts (m).
pub const MERGE_START: f64 = 160.0;
/// Station where the acceleration lane ends (m).
pub const MERGE_END: f64 = 260.0;
/// Goal station on the main road (m).
pub const GOAL_STATION: f64 = 340.0;

pub(super) fn build(task: &Task, rng: &mut ChaCha8Rng) -> Result<Layout, SimError> {
    let mode = match task.mode {
        TaskMode::Speed(m) => m,
        TaskMode::Turn(_) => SpeedMode::Mode1,
    };
    let mut net = RoadNetwork::default();
    let l0 = net.add_lane(
        &[Vec2::new(0.0, 0.0), Vec2::new(ROAD_LENGTH, 0.0)],
        LANE_WIDTH,
        SPEED_LIMIT,
        LaneKind::Normal,
        0,
        0,
        0.0,
    );
    let l1 = net.add_lane(
        &[
            Vec2::new(0.0, -LANE_WIDTH),
            Vec2::new(ROAD_LENGTH, -LANE_WIDTH),
        ],
        LANE_WIDTH,
        SPEED_LIMIT,
        LaneKind::Normal,
        0,
        1,
        0.0,
    );
    let acc_y = -2.0 * LANE_WIDTH;
    let acc = net.add_lane(
        &[Vec2::new(MERGE_START, acc_y), Vec2::new(MERGE_END, acc_y)],
        LANE_WIDTH,
        RAMP_LIMIT,
        LaneKind::Ramp,
        0,
        2,
        MERGE_START,
    );
    // Ramp: a smooth curve from the south-west joining the acceleration lane tangentially.
    let ramp_pts: Vec<Vec2> = (0..=30)
        .map(|k| {
            let t = k as f64 / 30.0;
            Vec2::new(
                30.0 + (MERGE_START - 30.0) * t,
                acc_y - 30.0 * (1.0 - t) * (1.0 - t),
            )
        })
        .collect();
    let ramp = net.add_lane(&ramp_pts, LANE_WIDTH, RAMP_LIMIT, LaneKind::Ramp, 1, 0, 0.0);
    net.set_neighbours(l0, l1);
    net.set_neighbours(l1, acc);
    net.lanes[ramp].successors.push(acc);

    let ramp_len = net.lanes[ramp].length();
    let ego_s = rng.random_range(5.0..(ramp_len - 60.0));
    let (p, h) = net.lanes[ramp].centre.pose_at(ego_s);
    let ego = ego_at(p, h, RAMP_LIMIT * rng.random_range(0.4..0.6));
    let steps = astar(&net, ramp, l1)?;
    let route = Route::build(&net, steps, ego_s, GOAL_STATION, WAYPOINT_SPACING);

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
    let mut traffic = vec![obstacle];

    let count = task.density.vehicle_count(Scenario::Merging);
    let mut tries = 0;
    let ego_station = MERGE_START - (ramp_len - ego_s);
    while traffic.len() < count + 1 && tries < 400 * count.max(1) {
        tries += 1;
        let lane = if rng.random_bool(0.5) { l0 } else { l1 };
        let s = rng.random_range(0.0..450.0);
        if !spacing_ok(&traffic, lane, s, 22.0) {
            continue;
        }
        let v_base = mode_speed(mode, SPEED_LIMIT, s > ego_station, rng);
        let id = traffic.len();
        traffic.push(make_sv(id, lane, s, v_base, SPEED_LIMIT, rng));
    }
    settle_speeds(&mut traffic[1..]);
    Ok(Layout {
        net,
        route,
        ego,
        traffic,
        max_steps: 400,
        success: SuccessRule::ReachGoalOnMainRoad,
        ego_connector: None,
    })
}
