//! Filling one step's [`Signals`] from the world and what the environment knows of the
//! step (its decoded action, the previous input and progress, the outcome).

use super::{Signal, Signals, GAP_NONE, NEARBY_RADIUS, TTC_MAX};
use crate::action::{Action, Target};
use crate::geometry::{heading_vec, to_local, wrap_angle, Vec2};
use crate::observation::{lane_neighbours, lane_slot_index};
use crate::road::LaneKind;
use crate::scenario::LANE_WIDTH;
use crate::vehicle::CAR_LENGTH;
use crate::world::{Outcome, World, EGO_LENGTH};

/// The speed limit signalled when the ego is on no lane (m/s).
const NO_LANE_SPEED_LIMIT: f64 = 10.0;
/// Lateral offset from the lane's centre line beyond which the ego is between lanes,
/// i.e. changing lane (m).
const BETWEEN_LANES_OFFSET: f64 = 1.0;
/// Vehicles farther than this from the ego are in no corridor, window or
/// time-to-collision check (m).
const NEIGHBOUR_RANGE: f64 = 100.0;
/// Half-width of the ego's corridor: a vehicle within it ahead or behind sets the
/// front or rear gap (m).
const CORRIDOR_HALF_WIDTH: f64 = 2.0;
/// Half-length of the window beside the ego in which a vehicle makes a side lane busy
/// (m).
const SIDE_WINDOW_HALF_LENGTH: f64 = 15.0;
/// Vehicles within this distance count for the time to collision (m).
const TTC_RANGE: f64 = 50.0;
/// Closing speeds at or below this give no time to collision (m/s).
const MIN_CLOSING_SPEED: f64 = 0.1;

/// What the environment knows of a step beyond the world's state.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StepFacts<'a> {
    /// The decoded target of the action.
    pub target: &'a Target,
    /// The action.
    pub action: Action,
    /// The input applied the step before (acceleration, steering).
    pub prev_input: [f64; 2],
    /// Route progress the step before (m).
    pub prev_progress: f64,
    /// Whether the target lane differs from the lane of the ego's rear axle.
    pub changing_lane: bool,
    /// The target lane, in lanes left of the lane of the ego's body centre (−1, 0, 1).
    pub lane_change_side: i32,
    /// How the episode ended this step, if it did.
    pub outcome: Option<Outcome>,
    /// Whether the MPC failed this step (the fallback command was used).
    pub mpc_failed: bool,
    /// The MPC's QP iterations this step.
    pub mpc_iterations: u32,
}

/// Fills `s` with this step's values.
pub(crate) fn fill(s: &mut Signals, w: &World, f: &StepFacts<'_>) {
    *s = Signals::default();
    ego_motion(s, w, f);
    lane_and_route(s, w, f);
    neighbours(s, w);
    target_lane(s, w, f);
    outcome(s, w, f);
}

/// Speed, inputs and their rates.
fn ego_motion(s: &mut Signals, w: &World, f: &StepFacts<'_>) {
    let dt = w.dt;
    let v = w.ego.v;
    s.set(Signal::EgoSpeed, v);
    s.set(Signal::TargetSpeed, f.target.speed);
    s.set(Signal::EgoAccel, w.ego_input[0]);
    s.set(Signal::EgoJerk, (w.ego_input[0] - f.prev_input[0]) / dt);
    s.set(Signal::Steering, w.ego_input[1]);
    s.set(
        Signal::SteeringRate,
        (w.ego_input[1] - f.prev_input[1]) / dt,
    );
    let yaw = w.ego.yaw_rate(w.ego_input[1], &w.limits);
    s.set(Signal::YawRate, yaw);
    s.set(Signal::LateralAccel, v * yaw);
}

/// The ego's lane, the sub-actions, progress along the route, the junction.
fn lane_and_route(s: &mut Signals, w: &World, f: &StepFacts<'_>) {
    let ego = w.ego_pose();
    let lane = w.ego_lane();
    let limit = lane
        .map(|(l, _)| w.net.lanes[l].speed_limit)
        .unwrap_or(NO_LANE_SPEED_LIMIT);
    s.set(Signal::SpeedLimit, limit);
    s.set(Signal::SpeedOverLimit, (w.ego.v - limit).max(0.0));
    let mut between = false;
    if let Some((l, pr)) = lane {
        let ln = &w.net.lanes[l];
        s.set(Signal::HeadingError, wrap_angle(ego.psi - pr.heading));
        s.set(Signal::LaneOffset, pr.lateral);
        s.set(Signal::LaneIndex, ln.index_on_road as f64);
        s.set(Signal::LaneCount, w.net.roads[ln.road].lane_count as f64);
        s.set_bool(Signal::OnRamp, ln.kind == LaneKind::Ramp);
        between = pr.lateral.abs() > BETWEEN_LANES_OFFSET;
    }
    let dir = f.action.lane_change_dir();
    s.set_bool(Signal::LaneChange, dir != 0 || f.changing_lane || between);
    s.set(Signal::LaneChangeCmd, dir as f64);
    s.set(Signal::WaypointIndex, f.action.waypoint as f64);
    s.set(Signal::SpeedIndex, f.action.speed as f64);
    s.set(Signal::Progress, w.progress.max(0.0));
    s.set(Signal::ProgressStep, w.progress - f.prev_progress);
    s.set(
        Signal::DistanceToGoal,
        (w.route.goal_s - w.progress).max(0.0),
    );
    s.set(Signal::RouteLength, w.route.goal_s);
    s.set(
        Signal::WaypointDistance,
        (f.target.pos - Vec2::new(w.ego.x, w.ego.y)).norm(),
    );
    let dj = w.ego_view().dist_to_connector;
    s.set(
        Signal::DistanceToJunction,
        if dj.is_finite() {
            dj.min(GAP_NONE)
        } else {
            GAP_NONE
        },
    );
    s.set_bool(Signal::InIntersection, w.in_junction());
    let occupied = w.net.junction.is_some_and(|j| {
        w.traffic
            .vehicles
            .iter()
            .zip(w.traffic.poses.iter())
            .any(|(sv, p)| sv.active && j.contains(p.pos))
    });
    s.set_bool(Signal::JunctionOccupied, occupied);
}

/// The vehicles around the ego in its own frame: the corridor ahead and behind, time to
/// collision, the lanes beside it.
fn neighbours(s: &mut Signals, w: &World) {
    let ego = w.ego_pose();
    let v = w.ego.v;
    let (mut fg, mut fv, mut rg, mut rv) = (GAP_NONE, v, GAP_NONE, v);
    let mut ttc = TTC_MAX;
    let mut nearest = GAP_NONE;
    let mut nearby = 0;
    let (mut left_busy, mut right_busy) = (false, false);
    let ev = heading_vec(ego.psi) * v;
    for (sv, p) in w.traffic.vehicles.iter().zip(w.traffic.poses.iter()) {
        if !sv.active || !w.ego_present {
            continue;
        }
        let d = p.pos - ego.pos;
        let dist = d.norm();
        nearest = nearest.min(dist);
        if dist <= NEARBY_RADIUS {
            nearby += 1;
        }
        if dist > NEIGHBOUR_RANGE {
            continue;
        }
        let l = to_local(d, ego.psi);
        let half = 0.5 * (EGO_LENGTH + CAR_LENGTH);
        if l.y.abs() < CORRIDOR_HALF_WIDTH {
            if l.x > 0.0 && l.x - half < fg {
                fg = (l.x - half).max(0.0);
                fv = sv.v;
            } else if l.x <= 0.0 && -l.x - half < rg {
                rg = (-l.x - half).max(0.0);
                rv = sv.v;
            }
        }
        if l.x.abs() < SIDE_WINDOW_HALF_LENGTH {
            if l.y > 0.5 * LANE_WIDTH && l.y < 1.5 * LANE_WIDTH {
                left_busy = true;
            } else if l.y < -0.5 * LANE_WIDTH && l.y > -1.5 * LANE_WIDTH {
                right_busy = true;
            }
        }
        if dist < TTC_RANGE && dist > 1e-6 {
            let vr = heading_vec(p.psi) * sv.v - ev;
            let closing = -d.dot(&vr) / dist;
            if closing > MIN_CLOSING_SPEED {
                ttc = ttc.min(((dist - EGO_LENGTH) / closing).max(0.0));
            }
        }
    }
    s.set(Signal::FrontGap, fg);
    s.set(Signal::FrontSpeed, fv);
    s.set(
        Signal::FrontRelSpeed,
        if fg < GAP_NONE { fv - v } else { 0.0 },
    );
    s.set(Signal::RearGap, rg);
    s.set(Signal::RearSpeed, rv);
    s.set(Signal::MinTtc, ttc);
    s.set(Signal::NearestVehicleDistance, nearest);
    s.set(Signal::VehiclesNearby, nearby as f64);
    let lane_ok =
        |id: Option<usize>| id.is_some_and(|i| w.net.lanes[i].kind != LaneKind::Connector);
    let (has_left, has_right) = w
        .ego_lane()
        .map(|(l, _)| (lane_ok(w.net.lanes[l].left), lane_ok(w.net.lanes[l].right)))
        .unwrap_or((false, false));
    s.set_bool(Signal::LeftLaneFree, has_left && !left_busy);
    s.set_bool(Signal::RightLaneFree, has_right && !right_busy);
}

/// The leader's time to collision and the gaps of the lane the ego is moving into,
/// measured along its lane (the observation's lane slots).
fn target_lane(s: &mut Signals, w: &World, f: &StepFacts<'_>) {
    let (mut ttc, mut front, mut rear, mut closing) = (TTC_MAX, GAP_NONE, GAP_NONE, 0.0);
    if w.ego_present {
        let around = lane_neighbours(w);
        if let Some(lead) = around[lane_slot_index(0, 0)] {
            if lead.closing > MIN_CLOSING_SPEED {
                ttc = (lead.gap / lead.closing).min(TTC_MAX);
            }
        }
        let lane = match f.lane_change_side {
            0 => 0,
            side if side > 0 => 1,
            _ => 2,
        };
        if let Some(a) = around[lane_slot_index(lane, 0)] {
            front = a.gap.min(GAP_NONE);
        }
        if let Some(b) = around[lane_slot_index(lane, 1)] {
            rear = b.gap.min(GAP_NONE);
            closing = b.closing;
        }
    }
    s.set(Signal::LeaderTtc, ttc);
    s.set(Signal::TargetLaneFrontGap, front);
    s.set(Signal::TargetLaneRearGap, rear);
    s.set(Signal::TargetLaneRearClosing, closing);
}

/// How the episode ended, health signals, the clock.
fn outcome(s: &mut Signals, w: &World, f: &StepFacts<'_>) {
    s.set_bool(Signal::Collision, f.outcome == Some(Outcome::Collision));
    s.set_bool(Signal::Success, f.outcome == Some(Outcome::Success));
    s.set_bool(Signal::Timeout, f.outcome == Some(Outcome::Timeout));
    s.set_bool(Signal::OffRoad, w.off_road());
    s.set_bool(Signal::SvCollision, w.sv_collisions > 0);
    s.set_bool(Signal::MpcFailed, f.mpc_failed);
    s.set(Signal::MpcIterations, f.mpc_iterations as f64);
    s.set(Signal::Step, w.steps as f64);
    s.set(Signal::Time, w.steps as f64 * w.dt);
    s.set(Signal::SimReward, w.external_reward);
}
