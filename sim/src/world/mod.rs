//! The world: roads, the ego's kinematic bicycle and the traffic, advanced together.
//! It knows nothing of actions, rewards or policies; [`crate::env::Env`] adds those.

use crate::collision::boxes_overlap;
use crate::geometry::{heading_vec, Pose, Vec2};
use crate::road::{LaneId, LaneKind, RoadNetwork, Route};
use crate::scenario::spec::{EventAction, EventSpec, Trigger};
use crate::scenario::{Layout, SuccessRule};
use crate::traffic::{EgoView, Traffic};
use crate::vehicle::{BicycleLimits, BicycleState, CAR_LENGTH, CAR_WIDTH};

pub mod external;

/// Ego body length (m).
pub const EGO_LENGTH: f64 = 4.6;
/// Ego body width (m).
pub const EGO_WIDTH: f64 = 1.9;
/// How far the ego's centre may stray beyond a lane edge before it is off-road (m).
pub const OFF_ROAD_MARGIN: f64 = 0.5;

/// How an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Outcome {
    /// The task was completed.
    Success,
    /// The ego hit a surrounding vehicle.
    Collision,
    /// The ego left the drivable surface.
    OffRoad,
    /// The step limit was reached.
    Timeout,
}

impl Outcome {
    /// Name ("success", "collision", "off_road", "timeout").
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::OffRoad => "off_road",
            Outcome::Timeout => "timeout",
        }
    }

    /// The outcome [`Outcome::name`] names; None for any other text.
    pub fn from_name(name: &str) -> Option<Outcome> {
        Some(match name {
            "success" => Outcome::Success,
            "collision" => Outcome::Collision,
            "off_road" => Outcome::OffRoad,
            "timeout" => Outcome::Timeout,
            _ => return None,
        })
    }

    /// One letter per outcome ('S', 'C', 'O', 'T'), for a test's outcomes written as
    /// one string in play order.
    pub fn letter(self) -> char {
        match self {
            Outcome::Success => 'S',
            Outcome::Collision => 'C',
            Outcome::OffRoad => 'O',
            Outcome::Timeout => 'T',
        }
    }

    /// The outcome [`Outcome::letter`] writes; None for any other character.
    pub fn from_letter(c: char) -> Option<Outcome> {
        Some(match c {
            'S' => Outcome::Success,
            'C' => Outcome::Collision,
            'O' => Outcome::OffRoad,
            'T' => Outcome::Timeout,
            _ => return None,
        })
    }

    /// The paper's three metrics: off-road counts as a collision (CR).
    pub fn metric(self) -> &'static str {
        match self {
            Outcome::Success => "success",
            Outcome::Collision | Outcome::OffRoad => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The simulated world of one episode.
#[derive(Debug, Clone)]
pub struct World {
    /// Roads.
    pub net: RoadNetwork,
    /// The ego's route.
    pub route: Route,
    /// Surrounding vehicles.
    pub traffic: Traffic,
    /// Ego state (rear axle).
    pub ego: BicycleState,
    /// Ego limits.
    pub limits: BicycleLimits,
    /// Input applied in the last step (acceleration, steering).
    pub ego_input: [f64; 2],
    /// Whether the ego takes part (false: parked off the map, traffic-only runs).
    pub ego_present: bool,
    /// Step length (s).
    pub dt: f64,
    /// Steps taken.
    pub steps: usize,
    /// Step limit.
    pub max_steps: usize,
    /// Success rule.
    pub success_rule: SuccessRule,
    /// Connector of the ego's route, if any.
    pub ego_connector: Option<LaneId>,
    /// Route arc length of the ego's body centre (progress).
    pub progress: f64,
    /// Route arc length of the rear axle (for the controller).
    pub route_s_rear: f64,
    /// Lateral offset of the rear axle from the route (m, left positive).
    pub route_lat_rear: f64,
    /// Lateral offset of the body centre from the route (m, left positive).
    pub route_lat_centre: f64,
    hint_centre: usize,
    hint_rear: usize,
    /// Whether the ego overlaps an SV now.
    pub ego_collision: bool,
    /// SV pairs overlapping now.
    pub sv_collisions: usize,
    /// SV–SV overlaps summed over all steps of the episode.
    pub sv_collision_total: usize,
    ego_loc: Option<(LaneId, crate::road::Projection)>,
    ego_on_road: bool,
    /// Scripted events and whether each has fired.
    pub events: Vec<(EventSpec, bool)>,
    /// The external simulator's own reward of the last step (a world given from
    /// outside; 0 in-process).
    pub external_reward: f64,
}

impl World {
    /// Creates the world from a scenario layout. With `ego_present` false the ego is
    /// parked far off the map and ignored by traffic and collision checks.
    pub fn new(layout: Layout, ego_present: bool, dt: f64) -> World {
        let mut ego = layout.ego;
        if !ego_present {
            ego = BicycleState {
                x: 1.0e5,
                y: 1.0e5,
                psi: 0.0,
                v: 0.0,
            };
        }
        let traffic = Traffic::new(layout.traffic, &layout.net);
        let mut w = World {
            net: layout.net,
            route: layout.route,
            traffic,
            ego,
            limits: BicycleLimits::default(),
            ego_input: [0.0, 0.0],
            ego_present,
            dt,
            steps: 0,
            max_steps: layout.max_steps,
            success_rule: layout.success,
            ego_connector: layout.ego_connector,
            progress: 0.0,
            route_s_rear: 0.0,
            route_lat_rear: 0.0,
            route_lat_centre: 0.0,
            hint_centre: 0,
            hint_rear: 0,
            ego_collision: false,
            sv_collisions: 0,
            sv_collision_total: 0,
            ego_loc: None,
            ego_on_road: true,
            events: layout.events.into_iter().map(|e| (e, false)).collect(),
            external_reward: 0.0,
        };
        w.update_projection(true);
        w.update_collisions();
        w
    }

    /// The ego's body-centre pose.
    pub fn ego_pose(&self) -> Pose {
        Pose {
            pos: self.ego.centre(&self.limits),
            psi: self.ego.psi,
        }
    }

    fn update_projection(&mut self, full: bool) {
        let c = self.ego_pose().pos;
        let r = Vec2::new(self.ego.x, self.ego.y);
        let path = &self.route.path;
        let (pc, pr) = if full {
            (path.project(c), path.project(r))
        } else {
            (
                path.project_window(c, self.hint_centre, 6),
                path.project_window(r, self.hint_rear, 6),
            )
        };
        self.hint_centre = pc.segment;
        self.hint_rear = pr.segment;
        self.progress = pc.s;
        self.route_s_rear = pr.s;
        self.route_lat_rear = pr.lateral;
        self.route_lat_centre = pc.lateral;
        // Cache the ego's lane and whether it is on the road (both scan all lanes).
        let step = self.route.step_at(self.progress);
        let lane_at = |i: usize| self.route.steps.get(i).map(|s| s.lane);
        let prefer = [
            lane_at(step).unwrap_or(usize::MAX),
            lane_at(step + 1).unwrap_or(usize::MAX),
        ];
        self.ego_loc = self.net.locate(c, &prefer);
        self.ego_on_road = self.net.on_road(c, OFF_ROAD_MARGIN);
    }

    fn update_collisions(&mut self) {
        self.sv_collisions = self.traffic.sv_collisions();
        self.sv_collision_total += self.sv_collisions;
        self.ego_collision = false;
        if !self.ego_present {
            return;
        }
        let ep = self.ego_pose();
        for (v, p) in self.traffic.vehicles.iter().zip(self.traffic.poses.iter()) {
            if v.active && boxes_overlap(&ep, EGO_LENGTH, EGO_WIDTH, p, CAR_LENGTH, CAR_WIDTH) {
                self.ego_collision = true;
                break;
            }
        }
    }

    /// What the traffic sees of the ego.
    pub fn ego_view(&self) -> EgoView {
        if !self.ego_present {
            return EgoView::absent();
        }
        let p = self.ego_pose();
        let (connector, dist) = match self.ego_connector {
            Some(c) => {
                let idx = self.route.steps.iter().position(|s| s.lane == c);
                match idx.map(|i| self.route.ranges[i]) {
                    Some((a, _)) if self.progress < a => (Some(c), a - self.progress),
                    Some((_, b)) if self.progress <= b + EGO_LENGTH => (Some(c), 0.0),
                    _ => (None, f64::INFINITY),
                }
            }
            None => (None, f64::INFINITY),
        };
        EgoView {
            present: true,
            centre: p.pos,
            psi: p.psi,
            v: self.ego.v,
            connector,
            dist_to_connector: dist,
        }
    }

    /// Applies ego input (acceleration, steering), limited to the ego's boxes and rates,
    /// then advances the traffic and checks collisions. Returns the input applied.
    pub fn step(&mut self, accel: f64, steer: f64) -> [f64; 2] {
        let [a, d] = self.limit_input(accel, steer);
        if !self.events.is_empty() {
            self.fire_events();
        }
        let view = self.ego_view();
        if self.ego_present {
            self.ego = self.ego.step(a, d, self.dt, &self.limits);
            self.ego_input = [a, d];
            self.update_projection(false);
        }
        self.traffic.step(&self.net, &view, self.dt);
        self.steps += 1;
        self.update_collisions();
        [a, d]
    }

    /// The input the ego applies for a commanded (acceleration, steering): a non-finite
    /// command replaced by full braking / the last steering, then limited to the ego's
    /// jerk and steering-rate bounds from the last input and to its boxes.
    pub fn limit_input(&self, accel: f64, steer: f64) -> [f64; 2] {
        let lim = self.limits;
        let dt = self.dt;
        let a_in = if accel.is_finite() {
            accel
        } else {
            lim.accel_min
        };
        let d_in = if steer.is_finite() {
            steer
        } else {
            self.ego_input[1]
        };
        let a = a_in
            .clamp(
                self.ego_input[0] - lim.jerk_max * dt,
                self.ego_input[0] + lim.jerk_max * dt,
            )
            .clamp(lim.accel_min, lim.accel_max);
        let d = d_in
            .clamp(
                self.ego_input[1] - lim.steer_rate_max * dt,
                self.ego_input[1] + lim.steer_rate_max * dt,
            )
            .clamp(-lim.steer_max, lim.steer_max);
        [a, d]
    }

    /// Fires every scripted event whose trigger holds now (each once).
    fn fire_events(&mut self) {
        let time = self.steps as f64 * self.dt;
        let ego = self.ego_pose().pos;
        for k in 0..self.events.len() {
            let (e, fired) = &self.events[k];
            let i = e.vehicle;
            let Some(pose) = self.traffic.poses.get(i) else {
                continue;
            };
            let due = match e.trigger {
                Trigger::Time(t) => time >= t,
                Trigger::EgoWithin(d) => self.ego_present && (pose.pos - ego).norm() <= d,
            };
            if *fired || !due {
                continue;
            }
            match e.action {
                EventAction::Brake {
                    decel_mps2,
                    to_speed_mps,
                } => self.traffic.force_brake(i, decel_mps2, to_speed_mps),
                EventAction::ChangeLane { left } => {
                    self.traffic.force_lane_change(i, left, &self.net);
                }
                EventAction::CutIn => {
                    if let Some(left) = self.towards_ego(i) {
                        self.traffic.force_lane_change(i, left, &self.net);
                    }
                }
            }
            self.events[k].1 = true;
        }
    }

    /// Which way (left: true) vehicle `i` moves to come one lane closer to the ego's
    /// lane on the same road; None when it is in it or the ego is on no lane of its road.
    fn towards_ego(&self, i: usize) -> Option<bool> {
        let (ego_lane, _) = self.ego_loc?;
        let mine = &self.net.lanes[self.traffic.vehicles[i].lane];
        let theirs = &self.net.lanes[ego_lane];
        if theirs.road != mine.road || theirs.id == mine.id {
            return None;
        }
        Some(theirs.index_on_road < mine.index_on_road)
    }

    /// Whether the ego's centre is off the drivable surface.
    pub fn off_road(&self) -> bool {
        self.ego_present && !self.ego_on_road
    }

    /// Whether the ego is inside the intersection area.
    pub fn in_junction(&self) -> bool {
        self.ego_present
            && self
                .net
                .junction
                .is_some_and(|j| j.contains(self.ego_pose().pos))
    }

    /// The lane the ego is in (preferring its route's lanes) and its projection.
    pub fn ego_lane(&self) -> Option<(LaneId, crate::road::Projection)> {
        self.ego_loc
    }

    /// Whether the task is completed now.
    pub fn succeeded(&self) -> bool {
        if !self.ego_present || self.progress < self.route.goal_s {
            return false;
        }
        match self.success_rule {
            SuccessRule::ReachGoal => true,
            SuccessRule::ReachGoalOnMainRoad => self.ego_lane().is_some_and(|(l, pr)| {
                self.net.lanes[l].kind == LaneKind::Normal
                    && pr.lateral.abs() < self.net.lanes[l].width * 0.5
            }),
        }
    }

    /// The outcome if the episode has ended (collision before success before timeout).
    pub fn outcome(&self) -> Option<Outcome> {
        if self.ego_collision {
            Some(Outcome::Collision)
        } else if self.off_road() {
            Some(Outcome::OffRoad)
        } else if self.succeeded() {
            Some(Outcome::Success)
        } else if self.steps >= self.max_steps {
            Some(Outcome::Timeout)
        } else {
            None
        }
    }

    /// A point `d` metres ahead of the ego's centre along its heading.
    pub fn ahead_of_ego(&self, d: f64) -> Vec2 {
        self.ego_pose().pos + heading_vec(self.ego.psi) * d
    }
}
