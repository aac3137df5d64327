//! Multi-lane overtaking: a straight three-lane road, goal 300 m ahead.

use super::{
    ego_at, make_sv, mode_speed, settle_speeds, spacing_ok, Layout, ScenarioOptions, SuccessRule,
    Task, TaskMode, LANE_WIDTH, WAYPOINT_SPACING,
};
use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{LaneKind, RoadNetwork, Route, RouteStep, Transition};
use crate::scenario::{Scenario, SpeedMode};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Road length (m).
pub const ROAD_LENGTH: f64 = 700.0;
/// Speed limit (m/s).
pub const SPEED_LIMIT: f64 = 20.0;
/// Ego start station (m).
pub const EGO_START: f64 = 100.0;
/// Goal distance along the route (m).
pub const GOAL_DISTANCE: f64 = 300.0;

pub(super) fn build(
    task: &Task,
    opts: &ScenarioOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    let mode = match task.mode {
        TaskMode::Speed(m) => m,
        TaskMode::Turn(_) => SpeedMode::Mode1,
    };
    let mut net = RoadNetwork::default();
    let lanes: Vec<usize> = (0..3)
        .map(|i| {
            let y = -(i as f64) * LANE_WIDTH;
            net.add_lane(
                &[Vec2::new(0.0, y), Vec2::new(ROAD_LENGTH, y)],
                LANE_WIDTH,
                SPEED_LIMIT,
                LaneKind::Normal,
                0,
                i,
                0.0,
            )
        })
        .collect();
    net.set_neighbours(lanes[0], lanes[1]);
    net.set_neighbours(lanes[1], lanes[2]);

    let ego_lane = if opts.random_ego_lane {
        lanes[rng.random_range(0..3)]
    } else {
        lanes[1]
    };
    let ego_s = EGO_START;
    let y = net.lanes[ego_lane].centre.pose_at(0.0).0.y;
    let ego = ego_at(
        Vec2::new(ego_s, y),
        0.0,
        SPEED_LIMIT * rng.random_range(0.5..0.7),
    );
    let route = Route::build(
        &net,
        vec![RouteStep {
            lane: ego_lane,
            transition: Transition::Start,
        }],
        ego_s,
        ego_s + GOAL_DISTANCE,
        WAYPOINT_SPACING,
    );

    let count = task.density.vehicle_count(Scenario::Overtaking);
    let mut traffic = Vec::with_capacity(count);
    let mut tries = 0;
    while traffic.len() < count && tries < 400 * count.max(1) {
        tries += 1;
        let lane = lanes[rng.random_range(0..3)];
        let s = rng.random_range(ego_s - 80.0..ego_s + 340.0);
        let clear_ego = if lane == ego_lane {
            (s - ego_s).abs() > 25.0
        } else {
            (s - ego_s).abs() > 9.0
        };
        if !clear_ego || !spacing_ok(&traffic, lane, s, 22.0) {
            continue;
        }
        let v_base = mode_speed(mode, SPEED_LIMIT, s > ego_s, rng);
        let id = traffic.len();
        traffic.push(make_sv(id, lane, s, v_base, SPEED_LIMIT, rng));
    }
    settle_speeds(&mut traffic);
    Ok(Layout {
        net,
        route,
        ego,
        traffic,
        max_steps: 400,
        success: SuccessRule::ReachGoal,
        ego_connector: None,
    })
}
