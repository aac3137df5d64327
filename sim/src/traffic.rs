//! Surrounding vehicles: lane-bound agents driven by IDM, changing lanes with MOBIL on
//! multi-lane roads, and crossing the intersection under a first-come reservation of
//! conflict-free connectors (gap acceptance and yielding, including to the ego).

use crate::geometry::{heading_vec, Pose, Vec2};
use crate::road::{LaneId, LaneKind, RoadNetwork};
use crate::vehicle::idm::{self, IdmParams};
use crate::vehicle::mobil::{self, LaneSituation, MobilParams, Neighbour};
use crate::vehicle::{StyleParams, CAR_LENGTH, CAR_WIDTH};

/// Lateral speed of a lane change (m/s).
pub const LANE_CHANGE_LATERAL_SPEED: f64 = 1.1;
/// How far before the stop line (m) a vehicle asks for its connector.
pub const RESERVATION_DISTANCE: f64 = 35.0;
/// Seconds between two MOBIL evaluations of one vehicle.
pub const MOBIL_PERIOD_STEPS: u64 = 10;

/// One surrounding vehicle (SV). `s` is the arc length of its body centre on `lane`.
#[derive(Debug, Clone)]
pub struct Sv {
    /// Stable index.
    pub id: usize,
    /// Current lane.
    pub lane: LaneId,
    /// Arc length of the body centre on `lane` (m).
    pub s: f64,
    /// Speed (m/s).
    pub v: f64,
    /// Last commanded acceleration (m/s^2).
    pub accel: f64,
    /// Lateral offset from the lane centre (m, left positive), non-zero while changing lanes.
    pub lat: f64,
    /// The lane being left during a lane change (still occupied until it completes).
    pub from_lane: Option<LaneId>,
    /// Lanes to follow after the current one.
    pub path: Vec<LaneId>,
    /// Driving style and its parameters.
    pub params: StyleParams,
    /// A stationary obstacle that never moves.
    pub parked: bool,
    /// False once the vehicle has left the map.
    pub active: bool,
    /// Connector reserved for crossing the intersection.
    pub reserved: Option<LaneId>,
    /// A named vehicle of a scenario file: it changes lanes only when an event says so.
    pub scripted: bool,
    /// A scripted brake in progress: (deceleration m/s², speed to brake down to m/s).
    pub brake: Option<(f64, f64)>,
}

impl Sv {
    /// A new vehicle on `lane` at `s` with speed `v`.
    pub fn new(id: usize, lane: LaneId, s: f64, v: f64, params: StyleParams) -> Sv {
        Sv {
            id,
            lane,
            s,
            v,
            accel: 0.0,
            lat: 0.0,
            from_lane: None,
            path: Vec::new(),
            params,
            parked: false,
            active: true,
            reserved: None,
            scripted: false,
            brake: None,
        }
    }

    /// Whether the vehicle occupies `lane` (its own lane, or the one it is leaving).
    #[inline]
    pub fn occupies(&self, lane: LaneId) -> bool {
        self.active && (self.lane == lane || self.from_lane == Some(lane))
    }

    /// World pose of the body centre.
    pub fn pose(&self, net: &RoadNetwork) -> Pose {
        let l = &net.lanes[self.lane];
        let (p, h) = l.centre.pose_at(self.s);
        let n = Vec2::new(-h.sin(), h.cos());
        let tilt = if self.lat.abs() > 1e-9 {
            (-self.lat.signum() * LANE_CHANGE_LATERAL_SPEED).atan2(self.v.max(2.0))
        } else {
            0.0
        };
        Pose {
            pos: p + n * self.lat,
            psi: h + tilt,
        }
    }
}

/// What the traffic knows about the ego each step.
#[derive(Debug, Clone, Copy)]
pub struct EgoView {
    /// Whether the ego takes part (false when it is parked off the map in tests).
    pub present: bool,
    /// Body centre.
    pub centre: Vec2,
    /// Heading (rad).
    pub psi: f64,
    /// Speed (m/s).
    pub v: f64,
    /// The connector the ego's route uses through the intersection, if any.
    pub connector: Option<LaneId>,
    /// Distance (m) along its route to that connector's start (0 inside it; infinite after).
    pub dist_to_connector: f64,
}

impl EgoView {
    /// An ego that is not there.
    pub fn absent() -> EgoView {
        EgoView {
            present: false,
            centre: Vec2::new(1e6, 1e6),
            psi: 0.0,
            v: 0.0,
            connector: None,
            dist_to_connector: f64::INFINITY,
        }
    }
}

/// Half the lateral band (m) within which the ego counts as in a lane for SVs.
const EGO_IN_LANE: f64 = 2.2;

/// All surrounding vehicles and their shared step logic.
#[derive(Debug, Clone, Default)]
pub struct Traffic {
    /// The vehicles (inactive ones stay in place so ids are stable).
    pub vehicles: Vec<Sv>,
    /// World poses after the last step, parallel to `vehicles`.
    pub poses: Vec<Pose>,
    steps: u64,
    accel_buf: Vec<f64>,
    occ: Vec<Vec<(f64, usize)>>,
}

impl Traffic {
    /// Wraps a set of placed vehicles and computes their poses.
    pub fn new(vehicles: Vec<Sv>, net: &RoadNetwork) -> Traffic {
        let mut t = Traffic {
            vehicles,
            poses: Vec::new(),
            steps: 0,
            accel_buf: Vec::new(),
            occ: Vec::new(),
        };
        t.update_poses(net);
        t
    }

    fn update_poses(&mut self, net: &RoadNetwork) {
        self.poses.clear();
        self.poses.extend(self.vehicles.iter().map(|v| v.pose(net)));
    }

    /// The ego as a leader seen from lane `lane` at arc length `s` (gap, speed).
    fn ego_on_lane(
        net: &RoadNetwork,
        ego: &EgoView,
        lane: LaneId,
        s_from: f64,
        offset: f64,
    ) -> Option<(f64, f64)> {
        let l = &net.lanes[lane];
        let pr = l.centre.project(ego.centre);
        if pr.lateral.abs() > EGO_IN_LANE || pr.s < -2.0 || pr.s > l.length() + 2.0 {
            return None;
        }
        let ds = offset + pr.s - s_from;
        if ds <= 0.0 {
            return None;
        }
        let v_along = ego.v * (ego.psi - pr.heading).cos();
        Some((ds - CAR_LENGTH, v_along.max(0.0)))
    }

    /// The leader of vehicle `i` (gap, speed), including the ego and a stop line when
    /// the vehicle has no reservation for the connector ahead.
    fn leader(&self, i: usize, net: &RoadNetwork, ego: &EgoView) -> Option<(f64, f64)> {
        let me = &self.vehicles[i];
        let lane = &net.lanes[me.lane];
        let rest = lane.length() - me.s;
        let mut best: Option<(f64, f64)> = None;
        let mut consider = |gap: f64, v: f64| {
            if best.is_none_or(|b| gap < b.0) {
                best = Some((gap, v));
            }
        };
        let next = me.path.first().copied();
        let next2 = me.path.get(1).copied();
        // Per-lane occupancy lists, sorted by s: the first vehicle ahead on this lane,
        // then the first on the next lane(s) of the path.
        let first_other = |lane: usize, after: f64| -> Option<(f64, usize)> {
            let list = self.occ.get(lane)?;
            let pos = list.partition_point(|e| e.0 <= after);
            list[pos..].iter().copied().find(|e| e.1 != i)
        };
        if let Some((s, j)) = first_other(me.lane, me.s) {
            consider(s - me.s - CAR_LENGTH, self.vehicles[j].v);
        }
        if let Some(n) = next {
            if let Some((s, j)) = first_other(n, f64::NEG_INFINITY) {
                consider(rest + s - CAR_LENGTH, self.vehicles[j].v);
            } else if let Some(n2) = next2 {
                if let Some((s, j)) = first_other(n2, f64::NEG_INFINITY) {
                    consider(
                        rest + net.lanes[n].length() + s - CAR_LENGTH,
                        self.vehicles[j].v,
                    );
                }
            }
        }
        if ego.present && (ego.centre - self.poses[i].pos).norm() < 80.0 {
            if let Some((g, v)) = Self::ego_on_lane(net, ego, me.lane, me.s, 0.0) {
                consider(g, v);
            }
            if let Some(n) = next {
                if let Some((g, v)) = Self::ego_on_lane(net, ego, n, 0.0, rest) {
                    consider(g, v);
                }
            }
            // Polite drivers make room for an ego merging from a ramp on their right.
            if me.params.yield_distance > 0.0 {
                if let Some(r) = lane.right.filter(|&r| net.lanes[r].kind == LaneKind::Ramp) {
                    let rl = &net.lanes[r];
                    let pr = rl.centre.project(ego.centre);
                    if pr.lateral.abs() < rl.width * 0.5 && ego.v > 3.0 {
                        let ds = rl.station0 + pr.s - (lane.station0 + me.s);
                        if ds > 0.0 && ds < me.params.yield_distance + 10.0 {
                            consider(ds - CAR_LENGTH, ego.v);
                        }
                    }
                }
            }
        }
        if let Some(n) = next {
            if net.lanes[n].kind == LaneKind::Connector && me.reserved != Some(n) {
                consider(rest - 1.0 - CAR_LENGTH * 0.5, 0.0);
            }
        }
        best
    }

    /// Grants and releases connector reservations at the intersection.
    fn update_reservations(&mut self, net: &RoadNetwork, ego: &EgoView) {
        if net.junction.is_none() {
            return;
        }
        for i in 0..self.vehicles.len() {
            let v = &self.vehicles[i];
            if !v.active {
                continue;
            }
            if let Some(c) = v.reserved {
                if v.lane != c
                    && net.lanes[v.lane].kind != LaneKind::Connector
                    && v.path.first() != Some(&c)
                    && v.s > CAR_LENGTH
                {
                    self.vehicles[i].reserved = None;
                }
                continue;
            }
            let Some(c) = v
                .path
                .first()
                .copied()
                .filter(|&c| net.lanes[c].kind == LaneKind::Connector)
            else {
                continue;
            };
            let d = net.lanes[v.lane].length() - v.s;
            if d > RESERVATION_DISTANCE {
                continue;
            }
            let is_head = !self
                .vehicles
                .iter()
                .any(|o| o.id != v.id && o.occupies(v.lane) && o.s > v.s);
            if !is_head {
                continue;
            }
            let taken = self.vehicles.iter().any(|o| {
                o.id != v.id && o.reserved.is_some_and(|oc| oc != c && net.conflict(c, oc))
            });
            let ego_blocks = ego.present
                && ego
                    .connector
                    .is_some_and(|ec| ec != c && net.conflict(c, ec))
                && ego.dist_to_connector <= v.params.yield_distance.max(0.5);
            if !taken && !ego_blocks {
                self.vehicles[i].reserved = Some(c);
            }
        }
    }

    fn build_occupancy(&mut self, lanes: usize) {
        self.occ.resize_with(lanes, Vec::new);
        self.occ.iter_mut().for_each(|l| l.clear());
        for (i, v) in self.vehicles.iter().enumerate() {
            if !v.active {
                continue;
            }
            self.occ[v.lane].push((v.s, i));
            if let Some(f) = v.from_lane {
                if f != v.lane {
                    self.occ[f].push((v.s, i));
                }
            }
        }
        for l in self.occ.iter_mut() {
            l.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        }
    }

    /// Advances all vehicles by `dt` seconds.
    pub fn step(&mut self, net: &RoadNetwork, ego: &EgoView, dt: f64) {
        self.update_reservations(net, ego);
        self.build_occupancy(net.lanes.len());
        let n = self.vehicles.len();
        let mut accels = std::mem::take(&mut self.accel_buf);
        accels.clear();
        for i in 0..n {
            let v = &self.vehicles[i];
            let a = if !v.active || v.parked {
                0.0
            } else if let Some((decel, _)) = v.brake {
                -decel
            } else {
                idm::accel(&v.params.idm, v.v, self.leader(i, net, ego))
            };
            accels.push(a);
        }
        // MOBIL, staggered so each vehicle decides once per period.
        #[allow(clippy::needless_range_loop)]
        for i in 0..n {
            if (self.steps + i as u64).is_multiple_of(MOBIL_PERIOD_STEPS) {
                self.try_lane_change(i, net, ego);
            }
        }
        for (v, &a) in self.vehicles.iter_mut().zip(accels.iter()) {
            if !v.active || v.parked {
                continue;
            }
            let mut v_new = (v.v + a * dt).max(0.0);
            if let Some((_, to)) = v.brake {
                // A scripted brake ends at its speed, which the driver then keeps.
                if v_new <= to {
                    v_new = to;
                    v.brake = None;
                    v.params.idm.v0 = to.max(1.0);
                }
            }
            v.s += 0.5 * (v.v + v_new) * dt;
            v.v = v_new;
            v.accel = a;
            if v.lat != 0.0 {
                let step = LANE_CHANGE_LATERAL_SPEED * dt;
                if v.lat.abs() <= step {
                    v.lat = 0.0;
                    v.from_lane = None;
                } else {
                    v.lat -= step * v.lat.signum();
                    if v.lat.abs() < net.lanes[v.lane].width * 0.5 - 0.2 {
                        // Past the line: the old lane is no longer occupied once clear of it.
                        if v.lat.abs() < 0.9 {
                            v.from_lane = None;
                        }
                    }
                }
            }
            let len = net.lanes[v.lane].length();
            if v.s > len {
                if v.path.is_empty() {
                    v.active = false;
                } else {
                    v.s -= len;
                    v.lane = v.path.remove(0);
                    v.from_lane = None;
                    v.lat = 0.0;
                }
            }
        }
        self.accel_buf = accels;
        self.steps += 1;
        self.update_poses(net);
    }

    fn try_lane_change(&mut self, i: usize, net: &RoadNetwork, ego: &EgoView) {
        let me = &self.vehicles[i];
        if !me.active
            || me.parked
            || me.scripted
            || me.from_lane.is_some()
            || me.lat != 0.0
            || me.v < 2.0
            || !me.path.is_empty()
        {
            return;
        }
        let lane = &net.lanes[me.lane];
        if lane.kind != LaneKind::Normal || lane.length() - me.s < 30.0 {
            return;
        }
        let cur_leader = self
            .leader(i, net, ego)
            .map(|(gap, v)| Neighbour { gap, v });
        let mut choice: Option<(LaneId, f64)> = None;
        for (target, bias) in [(lane.left, -0.05), (lane.right, 0.05)] {
            let Some(t) = target else { continue };
            let tl = &net.lanes[t];
            if tl.kind != LaneKind::Normal || tl.road != lane.road {
                continue;
            }
            let s_t = me.s + lane.station0 - tl.station0;
            if s_t < 10.0 || s_t > tl.length() - 30.0 {
                continue;
            }
            let mut new_leader: Option<Neighbour> = None;
            let mut new_follower: Option<(Neighbour, IdmParams)> = None;
            for (j, o) in self.vehicles.iter().enumerate() {
                if j == i || !o.occupies(t) {
                    continue;
                }
                let ds = o.s - s_t;
                if ds >= 0.0 {
                    let g = ds - CAR_LENGTH;
                    if new_leader.is_none_or(|l| g < l.gap) {
                        new_leader = Some(Neighbour { gap: g, v: o.v });
                    }
                } else {
                    let g = -ds - CAR_LENGTH;
                    if new_follower.is_none_or(|(f, _)| g < f.gap) {
                        new_follower = Some((Neighbour { gap: g, v: o.v }, o.params.idm));
                    }
                }
            }
            if ego.present {
                let pr = tl.centre.project(ego.centre);
                if pr.lateral.abs() < EGO_IN_LANE + CAR_WIDTH {
                    let ds = pr.s - s_t;
                    let g = ds.abs() - CAR_LENGTH;
                    if ds >= 0.0 {
                        if new_leader.is_none_or(|l| g < l.gap) {
                            new_leader = Some(Neighbour { gap: g, v: ego.v });
                        }
                    } else if new_follower.is_none_or(|(f, _)| g < f.gap) {
                        // The ego is not polite by assumption: treat it as a fast follower.
                        new_follower = Some((Neighbour { gap: g, v: ego.v }, me.params.idm));
                    }
                }
            }
            let sit = LaneSituation {
                cur_leader,
                new_leader,
                new_follower,
            };
            let m = MobilParams {
                politeness: me.params.politeness,
                threshold: me.params.lane_change_threshold,
                b_safe: 3.0,
                min_free_gap: 4.0 + 0.5 * me.v * 0.5,
                bias,
            };
            if mobil::should_change(&me.params.idm, me.v, &sit, &m) {
                choice = Some((t, s_t));
                break;
            }
        }
        if let Some((t, s_t)) = choice {
            self.begin_lane_change(i, t, s_t, net);
        }
    }

    /// Starts vehicle `i`'s move onto lane `t` at station `s_t` there.
    fn begin_lane_change(&mut self, i: usize, t: LaneId, s_t: f64, net: &RoadNetwork) {
        let old = self.vehicles[i].lane;
        let to_left = net.lanes[old].left == Some(t);
        let w = net.lanes[t].width;
        let v = &mut self.vehicles[i];
        v.from_lane = Some(old);
        v.lane = t;
        v.s = s_t;
        v.lat = if to_left { -w } else { w };
        self.build_occupancy(net.lanes.len());
    }

    /// A scripted lane change of vehicle `i` to its left or right neighbour lane, at
    /// once; false (nothing done) when there is no such lane or it is already moving.
    pub fn force_lane_change(&mut self, i: usize, left: bool, net: &RoadNetwork) -> bool {
        let Some(me) = self.vehicles.get(i) else {
            return false;
        };
        if !me.active || me.parked || me.from_lane.is_some() || me.lat != 0.0 {
            return false;
        }
        let lane = &net.lanes[me.lane];
        let Some(t) = (if left { lane.left } else { lane.right }) else {
            return false;
        };
        let s_t = me.s + lane.station0 - net.lanes[t].station0;
        if s_t < 0.0 || s_t > net.lanes[t].length() {
            return false;
        }
        self.begin_lane_change(i, t, s_t, net);
        true
    }

    /// A scripted brake of vehicle `i` at `decel` m/s² down to `to_speed` m/s.
    pub fn force_brake(&mut self, i: usize, decel: f64, to_speed: f64) {
        if let Some(v) = self.vehicles.get_mut(i) {
            if v.active && !v.parked && v.v > to_speed {
                v.brake = Some((decel, to_speed));
            }
        }
    }

    /// Number of active vehicles.
    pub fn active_count(&self) -> usize {
        self.vehicles.iter().filter(|v| v.active).count()
    }

    /// Number of pairs of active SVs whose bodies overlap now.
    pub fn sv_collisions(&self) -> usize {
        let mut n = 0;
        for i in 0..self.vehicles.len() {
            if !self.vehicles[i].active {
                continue;
            }
            for j in i + 1..self.vehicles.len() {
                if !self.vehicles[j].active {
                    continue;
                }
                if crate::collision::boxes_overlap(
                    &self.poses[i],
                    CAR_LENGTH,
                    CAR_WIDTH,
                    &self.poses[j],
                    CAR_LENGTH,
                    CAR_WIDTH,
                ) {
                    n += 1;
                }
            }
        }
        n
    }
}

/// Unit normal to the left of heading `psi`.
pub fn left_normal(psi: f64) -> Vec2 {
    let h = heading_vec(psi);
    Vec2::new(-h.y, h.x)
}
