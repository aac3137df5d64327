//! A* search over the lane graph and the ego's route (a polyline with waypoints).

use super::{LaneId, Polyline, RoadNetwork};
use crate::error::SimError;
use crate::geometry::Vec2;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// How the route enters a lane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Transition {
    /// The first lane of the route.
    Start,
    /// Continues from the previous lane's end (a successor edge).
    Follow,
    /// A lane change to the left neighbour.
    ChangeLeft,
    /// A lane change to the right neighbour.
    ChangeRight,
}

/// One step of a lane-level route.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RouteStep {
    /// The lane.
    pub lane: LaneId,
    /// How it is entered.
    pub transition: Transition,
}

/// Cost (m-equivalent) of a lane change edge in the A* search.
pub const LANE_CHANGE_COST: f64 = 15.0;

#[derive(PartialEq)]
struct Node(f64, LaneId);
impl Eq for Node {}
impl PartialOrd for Node {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Node {
    fn cmp(&self, o: &Self) -> Ordering {
        // Min-heap on f, ties broken by lane id for determinism.
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

/// A* from lane `from` to lane `to` over successor edges (cost: the lane's length) and
/// lane-change edges (cost [`LANE_CHANGE_COST`]); the heuristic is the straight-line
/// distance between lane starts, which never overestimates.
pub fn astar(net: &RoadNetwork, from: LaneId, to: LaneId) -> Result<Vec<RouteStep>, SimError> {
    let n = net.lanes.len();
    if from >= n || to >= n {
        return Err(SimError::NoRoute { from, to });
    }
    let start_of = |l: LaneId| net.lanes[l].centre.points()[0];
    let goal_p = start_of(to);
    let h = |l: LaneId| (start_of(l) - goal_p).norm();
    let mut g = vec![f64::INFINITY; n];
    let mut came: Vec<Option<(LaneId, Transition)>> = vec![None; n];
    let mut open = BinaryHeap::new();
    g[from] = 0.0;
    open.push(Node(h(from), from));
    while let Some(Node(_, cur)) = open.pop() {
        if cur == to {
            let mut steps = vec![RouteStep {
                lane: to,
                transition: Transition::Start,
            }];
            let mut c = to;
            while let Some((prev, tr)) = came[c] {
                steps.last_mut().expect("non-empty").transition = tr;
                steps.push(RouteStep {
                    lane: prev,
                    transition: Transition::Start,
                });
                c = prev;
            }
            steps.reverse();
            return Ok(steps);
        }
        let lane = &net.lanes[cur];
        let mut edges: Vec<(LaneId, f64, Transition)> = lane
            .successors
            .iter()
            .map(|&s| (s, lane.length(), Transition::Follow))
            .collect();
        if let Some(l) = lane.left {
            edges.push((l, LANE_CHANGE_COST, Transition::ChangeLeft));
        }
        if let Some(r) = lane.right {
            edges.push((r, LANE_CHANGE_COST, Transition::ChangeRight));
        }
        for (nb, cost, tr) in edges {
            let ng = g[cur] + cost;
            if ng < g[nb] {
                g[nb] = ng;
                came[nb] = Some((cur, tr));
                open.push(Node(ng + h(nb), nb));
            }
        }
    }
    Err(SimError::NoRoute { from, to })
}

/// The ego's route: a polyline through the lanes chosen by A*, sampled every metre,
/// with waypoints every `waypoint_spacing` metres and the goal at `goal_s`.
#[derive(Debug, Clone)]
pub struct Route {
    /// The lane-level plan.
    pub steps: Vec<RouteStep>,
    /// The path the ego should follow.
    pub path: Polyline,
    /// Arc length (m) of the goal along `path`.
    pub goal_s: f64,
    /// Spacing of the waypoints (m).
    pub waypoint_spacing: f64,
    /// For each step, the arc-length range `[start, end)` of `path` it covers.
    pub ranges: Vec<(f64, f64)>,
}

impl Route {
    /// Builds the route polyline for `steps`, starting at arc length `start_s` on the first
    /// lane and ending with the goal at `goal_s` on the last lane. Lane changes are laid
    /// out as a smooth diagonal of up to 24 m within the lanes' common stretch.
    pub fn build(
        net: &RoadNetwork,
        steps: Vec<RouteStep>,
        start_s: f64,
        goal_s_on_last: f64,
        waypoint_spacing: f64,
    ) -> Route {
        let mut pts: Vec<Vec2> = Vec::new();
        let mut lane_enter = start_s;
        // Exit/entry positions for every step.
        let mut plan: Vec<(LaneId, f64, f64)> = Vec::new();
        for (i, st) in steps.iter().enumerate() {
            let lane = &net.lanes[st.lane];
            let next = steps.get(i + 1);
            let mut exit = lane.length();
            let mut next_enter = 0.0;
            if let Some(nx) = next {
                if matches!(
                    nx.transition,
                    Transition::ChangeLeft | Transition::ChangeRight
                ) {
                    let nl = &net.lanes[nx.lane];
                    let lo = (lane.station0 + lane_enter).max(nl.station0);
                    let hi = (lane.station0 + lane.length()).min(nl.station0 + nl.length());
                    let span = (hi - lo).max(0.0);
                    let c = lo + 0.4 * span;
                    let half = (0.4 * span).min(12.0);
                    exit = (c - half - lane.station0).max(lane_enter);
                    next_enter = (c + half - nl.station0).clamp(0.0, nl.length());
                }
            } else {
                exit = goal_s_on_last.max(lane_enter);
            }
            plan.push((st.lane, lane_enter, exit));
            lane_enter = next_enter;
        }
        let mut ranges = Vec::with_capacity(plan.len());
        let mut goal_s = 0.0;
        let mut acc = 0.0;
        let last = plan.len().saturating_sub(1);
        for (i, &(lane, s0, s1)) in plan.iter().enumerate() {
            let centre = &net.lanes[lane].centre;
            let end = if i == last {
                centre.length().max(s1)
            } else {
                s1
            };
            let seg = centre.sample(s0, end.min(centre.length()), 1.0);
            let start_acc = acc;
            for p in seg {
                if let Some(q) = pts.last() {
                    acc += (p - q).norm();
                }
                if pts.last().is_none_or(|q| (p - q).norm() > 1e-6) {
                    pts.push(p);
                }
            }
            if i == last {
                goal_s = start_acc + (s1 - s0);
                // Extend 40 m past the lane end so waypoints ahead always exist.
                let (pe, _) = centre.point_extrapolated(centre.length() + 40.0);
                pts.push(pe);
            }
            ranges.push((start_acc, acc));
        }
        let path = Polyline::new(&pts);
        Route {
            steps,
            path,
            goal_s,
            waypoint_spacing,
            ranges,
        }
    }

    /// Length to the goal (m).
    pub fn length(&self) -> f64 {
        self.goal_s
    }

    /// Lane-level step index at arc length `s`.
    pub fn step_at(&self, s: f64) -> usize {
        self.ranges
            .iter()
            .position(|&(a, b)| s >= a && s < b)
            .unwrap_or(if s < 0.0 {
                0
            } else {
                self.ranges.len().saturating_sub(1)
            })
    }

    /// The `count` waypoints nearest ahead of arc length `s`: (position, heading, arc length).
    pub fn waypoints_ahead(&self, s: f64, out: &mut [(Vec2, f64, f64)]) {
        let sp = self.waypoint_spacing;
        let k0 = (s.max(0.0) / sp).floor() as usize + 1;
        for (i, o) in out.iter_mut().enumerate() {
            let ws = (k0 + i) as f64 * sp;
            let (p, h) = self.path.point_extrapolated(ws);
            *o = (p, h, ws);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::road::LaneKind;

    fn two_lane_net() -> RoadNetwork {
        let mut net = RoadNetwork::default();
        let a = net.add_lane(
            &[Vec2::new(0.0, 0.0), Vec2::new(100.0, 0.0)],
            3.5,
            20.0,
            LaneKind::Normal,
            0,
            0,
            0.0,
        );
        let b = net.add_lane(
            &[Vec2::new(0.0, -3.5), Vec2::new(100.0, -3.5)],
            3.5,
            20.0,
            LaneKind::Normal,
            0,
            1,
            0.0,
        );
        let c = net.add_lane(
            &[Vec2::new(100.0, -3.5), Vec2::new(200.0, -3.5)],
            3.5,
            20.0,
            LaneKind::Normal,
            1,
            1,
            0.0,
        );
        net.set_neighbours(a, b);
        net.lanes[b].successors.push(c);
        net
    }

    #[test]
    fn astar_finds_lane_change_then_follow() {
        let net = two_lane_net();
        let r = astar(&net, 0, 2).expect("route");
        assert_eq!(r.iter().map(|s| s.lane).collect::<Vec<_>>(), vec![0, 1, 2]);
        assert_eq!(r[1].transition, Transition::ChangeRight);
        assert_eq!(r[2].transition, Transition::Follow);
        assert!(astar(&net, 2, 0).is_err());
    }

    #[test]
    fn route_reaches_goal_and_gives_waypoints() {
        let net = two_lane_net();
        let steps = astar(&net, 0, 2).expect("route");
        let route = Route::build(&net, steps, 10.0, 50.0, 5.0);
        let (end, _) = route.path.pose_at(route.goal_s);
        assert!(
            (end - Vec2::new(150.0, -3.5)).norm() < 1.5,
            "goal at {end:?}"
        );
        let mut wps = [(Vec2::zeros(), 0.0, 0.0); 5];
        route.waypoints_ahead(0.0, &mut wps);
        assert!((wps[0].2 - 5.0).abs() < 1e-9 && (wps[4].2 - 25.0).abs() < 1e-9);
    }
}
