//! Unsignalized four-way intersection, two lanes per direction, right-hand traffic.
//! The ego approaches from the south; its movement is the task (left, straight, right).

use super::spec::{Flow, IntersectionEgo, IntersectionRoad, ScenarioSpec};
use super::{ego_at, make_sv, Layout, SuccessRule, Task, TaskMode, LANE_WIDTH, WAYPOINT_SPACING};
use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{astar, Junction, LaneId, LaneKind, RoadNetwork, Route};
use crate::scenario::Turn;
use crate::vehicle::CAR_LENGTH;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Rotates `p` by `k` quarter turns counter-clockwise.
fn rot(p: Vec2, k: usize) -> Vec2 {
    match k % 4 {
        0 => p,
        1 => Vec2::new(-p.y, p.x),
        2 => Vec2::new(-p.x, -p.y),
        _ => Vec2::new(p.y, -p.x),
    }
}

/// Lanes of one arm: inbound [inner, outer], outbound [inner, outer].
struct Arm {
    inbound: [LaneId; 2],
    outbound: [LaneId; 2],
}

fn bezier(p0: Vec2, h0: Vec2, p3: Vec2, h3: Vec2, k: f64) -> Vec<Vec2> {
    let p1 = p0 + h0 * k;
    let p2 = p3 - h3 * k;
    (0..=16)
        .map(|i| {
            let t = i as f64 / 16.0;
            let u = 1.0 - t;
            p0 * (u * u * u) + p1 * (3.0 * u * u * t) + p2 * (3.0 * u * t * t) + p3 * (t * t * t)
        })
        .collect()
}

/// The network and, for each arm k (0 = south, 1 = east, 2 = north, 3 = west), its lanes;
/// `connectors[k][turn]` lists (entry lane, connector, exit lane) for that movement.
pub(crate) struct Junction4 {
    pub net: RoadNetwork,
    arms: Vec<Arm>,
    pub connectors: Vec<[Vec<(LaneId, LaneId, LaneId)>; 3]>,
}

pub(crate) fn network(road: &IntersectionRoad) -> Junction4 {
    let mut net = RoadNetwork::default();
    let w = LANE_WIDTH;
    let h = road.junction_half_m;
    let arm_end = road.arm_end_m;
    let limit = road.speed_limit_mps;
    let clearance = road.conflict_clearance_m;
    let mut arms = Vec::new();
    for k in 0..4 {
        let mut inbound = [0; 2];
        let mut outbound = [0; 2];
        for (i, x) in [0.5 * w, 1.5 * w].into_iter().enumerate() {
            let a = rot(Vec2::new(x, -arm_end), k);
            let b = rot(Vec2::new(x, -h), k);
            inbound[i] = net.add_lane(&[a, b], w, limit, LaneKind::Normal, 2 * k, i, 0.0);
            let c = rot(Vec2::new(-x, -h), k);
            let d = rot(Vec2::new(-x, -arm_end), k);
            outbound[i] = net.add_lane(&[c, d], w, limit, LaneKind::Normal, 2 * k + 1, i, 0.0);
        }
        net.set_neighbours(inbound[0], inbound[1]);
        net.set_neighbours(outbound[0], outbound[1]);
        arms.push(Arm { inbound, outbound });
    }
    let mut connectors = Vec::new();
    let mut road = 8;
    for k in 0..4 {
        let mut per: [Vec<(LaneId, LaneId, LaneId)>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        let h_in = rot(Vec2::new(0.0, 1.0), k);
        // (turn, entry index, exit arm, exit index)
        let moves = [
            (Turn::Left, 0usize, (k + 3) % 4, 0usize),
            (Turn::Straight, 0, (k + 2) % 4, 0),
            (Turn::Straight, 1, (k + 2) % 4, 1),
            (Turn::Right, 1, (k + 1) % 4, 1),
        ];
        for (turn, ei, xa, xi) in moves {
            let entry = arms[k].inbound[ei];
            let exit = arms[xa].outbound[xi];
            let p0 = net.lanes[entry].centre.pose_at(f64::INFINITY).0;
            let (p3, he) = net.lanes[exit].centre.pose_at(0.0);
            let h_out = crate::geometry::heading_vec(he);
            let pts = match turn {
                Turn::Straight => vec![p0, p3],
                _ => {
                    let r = (p3 - p0).norm() / std::f64::consts::SQRT_2;
                    bezier(p0, h_in, p3, h_out, 0.552 * r)
                }
            };
            let c = net.add_lane(&pts, w, limit, LaneKind::Connector, road, 0, 0.0);
            road += 1;
            net.lanes[entry].successors.push(c);
            net.lanes[c].successors.push(exit);
            per[turn as usize].push((entry, c, exit));
        }
        connectors.push(per);
    }
    net.junction = Some(Junction {
        centre: Vec2::zeros(),
        half: h,
    });
    net.compute_conflicts(clearance);
    Junction4 {
        net,
        arms,
        connectors,
    }
}

pub(super) fn build(
    spec: &ScenarioSpec,
    road: &IntersectionRoad,
    ego_spec: &IntersectionEgo,
    task: &Task,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    let turn = match task.mode {
        TaskMode::Turn(t) => t,
        TaskMode::Speed(_) => Turn::Straight,
    };
    let limit = road.speed_limit_mps;
    let j = network(road);
    let net = j.net;
    // Ego: south arm, a random lane, at a random station of its approach.
    let ego_lane_idx = rng.random_range(0..2);
    let ego_lane = j.arms[0].inbound[ego_lane_idx];
    let app_len = net.lanes[ego_lane].length();
    let ego_s = rng.random_range(ego_spec.start_m.0..ego_spec.start_m.1);
    let (p, h) = net.lanes[ego_lane].centre.pose_at(ego_s);
    let (lo, hi) = ego_spec.speed;
    let ego = ego_at(p, h, limit * rng.random_range(lo..hi));
    let moves = &j.connectors[0][turn as usize];
    // Prefer the movement that starts in the ego's own lane, otherwise change lanes first.
    let &(_, conn, exit) = moves.iter().find(|m| m.0 == ego_lane).unwrap_or(&moves[0]);
    let steps = astar(&net, ego_lane, exit)?;
    let connector = steps
        .iter()
        .map(|s| s.lane)
        .find(|&l| net.lanes[l].kind == LaneKind::Connector)
        .unwrap_or(conn);
    let route = Route::build(
        &net,
        steps,
        ego_s,
        ego_spec.goal_on_exit_m,
        WAYPOINT_SPACING,
    );

    let t = &spec.traffic;
    let Flow::Junction {
        stop_short_m,
        clear_behind_ego_m,
        desired_speed,
        approach_speed,
    } = &t.flow
    else {
        return Err(SimError::Build(
            "an intersection's traffic needs junction placement".into(),
        ));
    };
    let count = spec.vehicle_count(task.density);
    let mut traffic: Vec<crate::traffic::Sv> = Vec::with_capacity(count);
    let mut tries = 0;
    while traffic.len() < count && tries < t.placement_tries * count.max(1) {
        tries += 1;
        let arm = rng.random_range(0..4);
        let li = rng.random_range(0..2);
        let lane = j.arms[arm].inbound[li];
        let s = rng.random_range(0.0..app_len - stop_short_m);
        if arm == 0 && s > ego_s - clear_behind_ego_m {
            continue;
        }
        if !super::spacing_ok(&traffic, lane, s, t.min_spacing_m) {
            continue;
        }
        let choices: Vec<&(LaneId, LaneId, LaneId)> = j.connectors[arm]
            .iter()
            .flatten()
            .filter(|m| m.0 == lane)
            .collect();
        let Some(&&(_, c, x)) = choices.get(rng.random_range(0..choices.len().max(1))) else {
            continue;
        };
        let id = traffic.len();
        let v_base = limit * rng.random_range(desired_speed.0..desired_speed.1);
        let mut sv = make_sv(id, lane, s, v_base, limit, t, rng);
        // Slow enough to stop at the line at 2 m/s² with 3 m to spare.
        let d = app_len - s - CAR_LENGTH * 0.5 - 1.0;
        sv.v =
            sv.v.min((2.0 * 2.0 * (d - 3.0).max(0.0)).sqrt())
                .min(sv.params.idm.v0 * rng.random_range(approach_speed.0..approach_speed.1));
        sv.path = vec![c, x];
        traffic.push(sv);
    }
    super::settle_speeds(&mut traffic, 0);
    Ok(Layout {
        net,
        route,
        ego,
        traffic,
        max_steps: spec.max_steps,
        success: SuccessRule::ReachGoal,
        ego_connector: Some(connector),
        events: Vec::new(),
    })
}
