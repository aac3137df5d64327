//! Roads: lanes as centre-line polylines with widths, the lane graph (successors and
//! left/right neighbours), waypoints at a fixed spacing, and A* routing over the graph.

mod polyline;
mod route;

pub use polyline::{Polyline, Projection};
pub use route::{astar, Route, RouteStep, Transition, LANE_CHANGE_COST};

use crate::geometry::Vec2;

/// Index of a lane in its [`RoadNetwork`].
pub type LaneId = usize;

/// What a lane is for; traffic only changes into [`LaneKind::Normal`] lanes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LaneKind {
    /// An ordinary driving lane.
    Normal,
    /// An on-ramp or acceleration lane (traffic never changes into it).
    Ramp,
    /// A path through an intersection joining an approach lane to an exit lane.
    Connector,
}

/// One lane: a centre line, a width, a speed limit and its place in the lane graph.
#[derive(Debug, Clone)]
pub struct Lane {
    /// Its index in the network.
    pub id: LaneId,
    /// Centre line in the direction of travel.
    pub centre: Polyline,
    /// Width (m).
    pub width: f64,
    /// Speed limit (m/s).
    pub speed_limit: f64,
    /// What the lane is for.
    pub kind: LaneKind,
    /// Road (carriageway) the lane belongs to; lanes of one road share a station frame.
    pub road: usize,
    /// Position across the road, 0 = leftmost in the direction of travel.
    pub index_on_road: usize,
    /// Station (m along the road's reference) where this lane starts.
    pub station0: f64,
    /// Lanes that continue this one.
    pub successors: Vec<LaneId>,
    /// Neighbour to the left (same direction), if any.
    pub left: Option<LaneId>,
    /// Neighbour to the right (same direction), if any.
    pub right: Option<LaneId>,
    /// Axis-aligned bounds of the centre line grown by the width (min, max).
    pub bbox: (Vec2, Vec2),
}

impl Lane {
    /// Whether `p` may lie within `margin` metres of the lane's surface (cheap test).
    #[inline]
    pub fn near(&self, p: Vec2, margin: f64) -> bool {
        p.x >= self.bbox.0.x - margin
            && p.y >= self.bbox.0.y - margin
            && p.x <= self.bbox.1.x + margin
            && p.y <= self.bbox.1.y + margin
    }

    /// Length of the centre line (m).
    pub fn length(&self) -> f64 {
        self.centre.length()
    }

    /// Waypoints every `spacing` metres along the lane: (position, heading).
    pub fn waypoints(&self, spacing: f64) -> Vec<(Vec2, f64)> {
        let n = (self.length() / spacing.max(0.1)).floor() as usize;
        (0..=n)
            .map(|k| self.centre.pose_at(k as f64 * spacing))
            .collect()
    }
}

/// An axis-aligned square that counts as drivable (the inside of an intersection).
#[derive(Debug, Clone, Copy)]
pub struct Junction {
    /// Centre of the square.
    pub centre: Vec2,
    /// Half the side length (m).
    pub half: f64,
}

impl Junction {
    /// Whether `p` lies inside the square.
    pub fn contains(&self, p: Vec2) -> bool {
        (p.x - self.centre.x).abs() <= self.half && (p.y - self.centre.y).abs() <= self.half
    }
}

/// Information about one road (carriageway).
#[derive(Debug, Clone, Copy)]
pub struct RoadInfo {
    /// Number of driving lanes across it (ramps included where they run alongside).
    pub lane_count: usize,
}

/// All lanes of a scenario and how they connect.
#[derive(Debug, Clone, Default)]
pub struct RoadNetwork {
    /// The lanes, indexed by [`LaneId`].
    pub lanes: Vec<Lane>,
    /// The roads, indexed by [`Lane::road`].
    pub roads: Vec<RoadInfo>,
    /// Intersection area, if any.
    pub junction: Option<Junction>,
    /// `conflicts[a][b]`: connectors `a` and `b` cross, merge or diverge (empty if none).
    pub conflicts: Vec<Vec<bool>>,
}

impl RoadNetwork {
    /// Adds a lane and returns its id; graph fields are filled by the caller.
    #[allow(clippy::too_many_arguments)]
    pub fn add_lane(
        &mut self,
        points: &[Vec2],
        width: f64,
        speed_limit: f64,
        kind: LaneKind,
        road: usize,
        index_on_road: usize,
        station0: f64,
    ) -> LaneId {
        let id = self.lanes.len();
        let centre = Polyline::new(points);
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for p in centre.points() {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let grow = Vec2::new(width, width);
        self.lanes.push(Lane {
            id,
            centre,
            bbox: (lo - grow, hi + grow),
            width,
            speed_limit,
            kind,
            road,
            index_on_road,
            station0,
            successors: Vec::new(),
            left: None,
            right: None,
        });
        if self.roads.len() <= road {
            self.roads.resize(road + 1, RoadInfo { lane_count: 0 });
        }
        self.roads[road].lane_count = self.roads[road].lane_count.max(index_on_road + 1);
        id
    }

    /// Declares `b` the right neighbour of `a` (and `a` the left neighbour of `b`).
    pub fn set_neighbours(&mut self, a: LaneId, b: LaneId) {
        self.lanes[a].right = Some(b);
        self.lanes[b].left = Some(a);
    }

    /// The lane with id `id`.
    pub fn lane(&self, id: LaneId) -> &Lane {
        &self.lanes[id]
    }

    /// Whether connectors `a` and `b` conflict.
    pub fn conflict(&self, a: LaneId, b: LaneId) -> bool {
        self.conflicts
            .get(a)
            .and_then(|r| r.get(b))
            .copied()
            .unwrap_or(false)
    }

    /// Fills [`RoadNetwork::conflicts`] for all connector pairs whose centre lines come
    /// closer than `clearance` metres.
    pub fn compute_conflicts(&mut self, clearance: f64) {
        let n = self.lanes.len();
        let mut c = vec![vec![false; n]; n];
        let samples: Vec<Vec<Vec2>> = self
            .lanes
            .iter()
            .map(|l| {
                if l.kind == LaneKind::Connector {
                    l.centre.sample(0.0, l.length(), 1.0)
                } else {
                    Vec::new()
                }
            })
            .collect();
        for a in 0..n {
            for b in a + 1..n {
                if samples[a].is_empty() || samples[b].is_empty() {
                    continue;
                }
                let close = samples[a]
                    .iter()
                    .any(|p| samples[b].iter().any(|q| (p - q).norm() < clearance));
                c[a][b] = close;
                c[b][a] = close;
            }
        }
        self.conflicts = c;
    }

    /// Whether `p` is on a drivable surface: inside some lane's width (plus `margin`)
    /// or inside the junction.
    pub fn on_road(&self, p: Vec2, margin: f64) -> bool {
        if self.junction.is_some_and(|j| j.contains(p)) {
            return true;
        }
        self.lanes.iter().any(|l| {
            if !l.near(p, margin + 1.0) {
                return false;
            }
            let pr = l.centre.project(p);
            pr.s >= -0.5 && pr.s <= l.length() + 0.5 && pr.lateral.abs() <= l.width * 0.5 + margin
        })
    }

    /// The lane whose centre line is nearest to `p` (laterally, within its extent),
    /// preferring lanes in `prefer`; returns the lane and the projection.
    pub fn locate(&self, p: Vec2, prefer: &[LaneId]) -> Option<(LaneId, Projection)> {
        let mut best: Option<(LaneId, Projection, f64)> = None;
        for l in &self.lanes {
            if !l.near(p, 2.0) {
                continue;
            }
            let pr = l.centre.project(p);
            if pr.s < -1.0 || pr.s > l.length() + 1.0 {
                continue;
            }
            let mut score = pr.lateral.abs();
            if prefer.contains(&l.id) && score <= l.width * 0.5 {
                score -= 100.0;
            }
            if best.as_ref().is_none_or(|b| score < b.2) {
                best = Some((l.id, pr, score));
            }
        }
        best.map(|(id, pr, _)| (id, pr))
    }

    /// Axis-aligned bounds of all lanes: (min, max).
    pub fn bounds(&self) -> (Vec2, Vec2) {
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        for l in &self.lanes {
            for p in l.centre.points() {
                lo = lo.inf(p);
                hi = hi.sup(p);
            }
        }
        (lo, hi)
    }
}
