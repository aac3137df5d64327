//! Scenario builders: seeded, traffic-rule-compliant placement of the ego and the
//! surrounding vehicles on three road families (straight multi-lane, on-ramp,
//! four-way intersection), each read from a [`ScenarioSpec`] — the validated form of a
//! scenario file ([`mod@file`]). The paper's three scenarios are shipped files
//! ([`builtin`]).

pub mod builtin;
pub mod file;
mod intersection;
mod merging;
mod overtaking;
pub mod spec;
mod task;

pub use spec::ScenarioSpec;
pub use task::{Density, Scenario, SpeedMode, Task, TaskMode, Turn};

use crate::error::SimError;
use crate::geometry::Vec2;
use crate::road::{LaneId, RoadNetwork, Route};
use crate::traffic::Sv;
use crate::vehicle::{BicycleState, CAR_LENGTH};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use spec::{EventSpec, ModeSpeeds, RoadSpec, TrafficSpec};

/// Lane width used by every scenario (m).
pub const LANE_WIDTH: f64 = 3.5;
/// Spacing of route waypoints (m).
pub const WAYPOINT_SPACING: f64 = 5.0;

/// Options of the scenario builders.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ScenarioOptions {
    /// Overtaking: place the ego in a random lane instead of the middle one.
    pub random_ego_lane: bool,
}

/// When an episode counts as a success.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SuccessRule {
    /// Progress along the route reaches the goal.
    ReachGoal,
    /// Progress reaches the goal while the ego is on a main-road (non-ramp) lane.
    ReachGoalOnMainRoad,
}

/// Everything `reset` needs: the road, the ego's route and start, the traffic.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The roads.
    pub net: RoadNetwork,
    /// The ego's route (A* over the lane graph).
    pub route: Route,
    /// The ego's initial state (rear-axle reference point).
    pub ego: BicycleState,
    /// Surrounding vehicles.
    pub traffic: Vec<Sv>,
    /// Episode length limit in steps.
    pub max_steps: usize,
    /// Success condition.
    pub success: SuccessRule,
    /// The connector the ego crosses the intersection on, if any.
    pub ego_connector: Option<LaneId>,
    /// Scripted events, their `vehicle` an index into `traffic`.
    pub events: Vec<EventSpec>,
}

/// Builds the layout of built-in `scenario` for `task`, drawing every random choice
/// from `rng`.
pub fn build(
    scenario: Scenario,
    task: &Task,
    opts: &ScenarioOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    build_spec(builtin::spec(scenario)?, task, opts, rng)
}

/// Builds the layout of `spec` for `task`, drawing every random choice from `rng`.
pub fn build_spec(
    spec: &ScenarioSpec,
    task: &Task,
    opts: &ScenarioOptions,
    rng: &mut ChaCha8Rng,
) -> Result<Layout, SimError> {
    spec.check_task(task)?;
    match &spec.road {
        RoadSpec::Straight(road, ego) => overtaking::build(spec, road, ego, task, opts, rng),
        RoadSpec::OnRamp(road, ego) => merging::build(spec, road, ego, task, rng),
        RoadSpec::Intersection(road, ego) => intersection::build(spec, road, ego, task, rng),
    }
}

/// Desired-speed base (m/s) for a vehicle under a speed mode; `ahead` says whether it
/// starts ahead of the ego.
pub(crate) fn mode_speed(
    modes: &[ModeSpeeds; 3],
    mode: SpeedMode,
    limit: f64,
    ahead: bool,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let m = &modes[mode as usize];
    let (lo, hi) = if ahead { m.ahead } else { m.behind };
    limit * rng.random_range(lo..hi)
}

/// Makes an SV with a style drawn from `rng` by the traffic's mix; its initial speed
/// never exceeds `limit` (aggressive drivers may speed up beyond it later).
pub(crate) fn make_sv(
    id: usize,
    lane: LaneId,
    s: f64,
    v_base: f64,
    limit: f64,
    traffic: &TrafficSpec,
    rng: &mut ChaCha8Rng,
) -> Sv {
    let style = traffic.styles.pick(rng.random());
    let params = style.params(v_base, rng);
    let (lo, hi) = traffic.initial_speed;
    let v = (params.idm.v0 * rng.random_range(lo..hi)).min(limit);
    Sv::new(id, lane, s, v, params)
}

/// The spec's named vehicles on `lanes` (main-road lanes, 0 = leftmost), scripted: they
/// keep their lane unless an event moves them, and want their given speed.
pub(crate) fn place_named(spec: &ScenarioSpec, lanes: &[LaneId], rng: &mut ChaCha8Rng) -> Vec<Sv> {
    spec.vehicles
        .iter()
        .enumerate()
        .map(|(id, n)| {
            let mut params = n.style.params(n.speed_mps, rng);
            params.idm.v0 = n.speed_mps.max(1.0);
            let mut sv = Sv::new(id, lanes[n.lane], n.s_m, n.speed_mps, params);
            sv.scripted = true;
            sv
        })
        .collect()
}

/// The spec's events with their vehicles as indices into the traffic, where the named
/// vehicles start at `first`.
pub(crate) fn events_of(spec: &ScenarioSpec, first: usize) -> Vec<EventSpec> {
    spec.events
        .iter()
        .map(|e| EventSpec {
            vehicle: first + e.vehicle,
            ..e.clone()
        })
        .collect()
}

/// Caps initial speeds lane by lane so nobody starts closing in on a leader faster than
/// it can comfortably absorb: v_follower ≤ v_leader + (gap − 8 m) / 2 s. The first
/// `named` vehicles keep their scripted speeds (those behind them are still capped).
pub(crate) fn settle_speeds(traffic: &mut [Sv], named: usize) {
    let scripted: Vec<f64> = traffic[..named].iter().map(|v| v.v).collect();
    settle(traffic);
    for (v, s) in traffic.iter_mut().zip(scripted) {
        v.v = s;
    }
}

fn settle(traffic: &mut [Sv]) {
    let n = traffic.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| traffic[b].s.total_cmp(&traffic[a].s).then(a.cmp(&b)));
    for (k, &i) in order.iter().enumerate() {
        let lane = traffic[i].lane;
        let leader = order[..k]
            .iter()
            .rev()
            .copied()
            .find(|&j| traffic[j].lane == lane);
        if let Some(j) = leader {
            let gap = traffic[j].s - traffic[i].s - CAR_LENGTH;
            let cap = traffic[j].v + ((gap - 8.0) / 2.0).max(0.0);
            if traffic[i].v > cap {
                traffic[i].v = cap.max(0.0);
            }
        }
    }
}

/// Whether position `s` on `lane` keeps `spacing` metres (centre to centre) from every
/// vehicle already on that lane.
pub(crate) fn spacing_ok(traffic: &[Sv], lane: LaneId, s: f64, spacing: f64) -> bool {
    traffic
        .iter()
        .all(|o| o.lane != lane || (o.s - s).abs() >= spacing)
}

/// Ego initial state with its body centre at `centre` and heading `psi`.
pub(crate) fn ego_at(centre: Vec2, psi: f64, v: f64) -> BicycleState {
    let lim = crate::vehicle::BicycleLimits::default();
    let rear = centre - crate::geometry::heading_vec(psi) * (lim.wheelbase * 0.5);
    BicycleState {
        x: rear.x,
        y: rear.y,
        psi,
        v,
    }
}
