//! The policy's observation: the paper's matrix O_k, normalised and flattened row-major.
//!
//! The paper gives the matrix's columns — (Δx, Δy, Δv, Δψ) of the target pose (row 0)
//! and of each observed vehicle — but neither how many vehicles nor which, nor any
//! normalisation. Two layouts fill it:
//!
//! * [`Layout::Lanes`] (the default): the rows a driver looks at, in fixed places. Row 0
//!   is the ego: (Δx, Δy) of the target pose in the ego frame / 25 m, ego speed / 20 m/s,
//!   Δψ of the target / π, the ego's offset from its lane centre in lane widths, and its
//!   lateral speed / 2 m/s. Rows 1–6 are the leader and the follower in the ego's lane,
//!   in the lane to its left and in the lane to its right; rows 7–10 the nearest other
//!   vehicles within 60 m (crossing traffic, vehicles two lanes away). Each vehicle row
//!   is (Δx / 50 m, Δy in lane widths, Δv / 20 m/s, Δψ / π, presence, closing), with Δx
//!   and Δy in the frame of the ego's lane (x along the lane, y to its left) so that a
//!   vehicle's lane does not swing with the ego's heading in a lane change. *presence*
//!   is 1 for a vehicle, 0 for an empty slot of a lane that exists — then Δx sits at the
//!   edge of the range (ahead for a leader, behind for a follower) and Δy on that lane, so
//!   "nobody there" reads as "far away", never as a vehicle on the ego — and −1 for a lane
//!   that does not exist. *closing* is the inverse time to collision, closing speed over
//!   bumper gap, clipped to 2 s⁻¹ and halved: 1 means a collision within half a second.
//! * [`Layout::Nearest`]: the first layout, kept to compare against. Row 0 as above but
//!   with four columns; rows 1–6 the six vehicles nearest by straight-line distance
//!   within 60 m, nearest first, (Δx, Δy) in the ego frame / 50 m, Δv / 20 m/s,
//!   Δψ / π; missing rows are zeros — the same numbers as a vehicle sitting on the ego at
//!   its speed, and one lane is 0.07 of Δy's range. In dense traffic a car closing fast
//!   in the next lane can be missing from its six rows (`examples/hazard_coverage.rs`
//!   measures how often).
//!
//! Both write into a caller buffer without allocating; [`slots`] tells which vehicle
//! each row shows.

use crate::action::Target;
use crate::geometry::{heading_vec, to_local, wrap_angle, Vec2};
use crate::road::LaneKind;
use crate::scenario::LANE_WIDTH;
use crate::vehicle::CAR_LENGTH;
use crate::world::{World, EGO_LENGTH};
use std::f64::consts::PI;

/// Which vehicles the observation shows, and how (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// Leader and follower per lane (ego, left, right) plus the nearest others, with a
    /// presence flag and the inverse time to collision.
    #[default]
    Lanes,
    /// The six nearest vehicles, four columns each, zeros when missing.
    Nearest,
}

impl Layout {
    /// Every layout.
    pub const ALL: [Layout; 2] = [Layout::Lanes, Layout::Nearest];

    /// Its name in configuration files ("lanes", "nearest").
    pub fn name(self) -> &'static str {
        match self {
            Layout::Lanes => "lanes",
            Layout::Nearest => "nearest",
        }
    }

    /// Parses a name [`Layout::name`] gives.
    pub fn parse(name: &str) -> Option<Layout> {
        Layout::ALL.into_iter().find(|l| l.name() == name.trim())
    }

    /// Features per row.
    pub const fn row(self) -> usize {
        match self {
            Layout::Lanes => LANES_ROW,
            Layout::Nearest => NEAREST_ROW,
        }
    }

    /// Vehicle rows (N_obs).
    pub const fn vehicles(self) -> usize {
        match self {
            Layout::Lanes => LANE_SLOTS + OTHER_SLOTS,
            Layout::Nearest => N_NEAREST,
        }
    }

    /// Length of the flattened observation: (N_obs + 1) rows.
    pub const fn obs_len(self) -> usize {
        (self.vehicles() + 1) * self.row()
    }

    /// The layout whose observation has `len` values (a checkpoint's input size).
    pub fn for_len(len: usize) -> Option<Layout> {
        Layout::ALL.into_iter().find(|l| l.obs_len() == len)
    }
}

/// Features per row of [`Layout::Lanes`].
pub const LANES_ROW: usize = 6;
/// Lane slots of [`Layout::Lanes`]: leader and follower in the ego, left and right lane.
pub const LANE_SLOTS: usize = 6;
/// Slots of [`Layout::Lanes`] for the nearest vehicles not in a lane slot.
pub const OTHER_SLOTS: usize = 4;
/// Features per row of [`Layout::Nearest`].
pub const NEAREST_ROW: usize = 4;
/// Vehicle rows of [`Layout::Nearest`].
pub const N_NEAREST: usize = 6;
/// Length of the default layout's observation.
pub const OBS_LEN: usize = Layout::Lanes.obs_len();
/// Range of the lane slots along the lane (m).
pub const LANE_RANGE: f64 = 80.0;
/// Straight-line range of the nearest-vehicle rows (m).
pub const OBS_RANGE: f64 = 60.0;
/// Scale of the ego row's position deviations (m).
pub const TARGET_POS_SCALE: f64 = 25.0;
/// Scale of surrounding-vehicle positions along the lane (m).
pub const SV_POS_SCALE: f64 = 50.0;
/// Scale of speeds (m/s).
pub const SPEED_SCALE: f64 = 20.0;
/// Scale of the ego's lateral speed (m/s).
pub const LATERAL_SPEED_SCALE: f64 = 2.0;
/// Largest inverse time to collision shown (1/s), mapped to 1.
pub const CLOSING_MAX: f64 = 2.0;
/// A vehicle counts for a lane slot when its heading is within this of the lane's (rad).
pub const ALIGNED: f64 = 0.6;

/// Length of the default layout's observation (same as [`OBS_LEN`]).
pub const fn observation_len() -> usize {
    OBS_LEN
}

/// Which vehicle (index into `world.traffic.vehicles`) each vehicle row shows, in row
/// order; `None` for an empty row. Rows beyond the layout's count are `None`.
pub type Slots = [Option<usize>; LANE_SLOTS + OTHER_SLOTS];

/// The lane slot of a lane (0 ego, 1 left, 2 right) and side (0 leader, 1 follower).
const fn lane_slot(lane: usize, side: usize) -> usize {
    2 * lane + side
}

/// The frame the lane slots are measured in: origin at the ego's body centre, x along
/// its lane's centre line at the ego, y to the left.
#[derive(Debug, Clone, Copy)]
struct LaneFrame {
    origin: Vec2,
    heading: f64,
    /// The ego's offset from its lane's centre line (m, left positive).
    offset: f64,
    /// Whether a lane exists to the left and to the right.
    left: bool,
    right: bool,
}

fn lane_frame(world: &World) -> LaneFrame {
    let ego = world.ego_pose();
    let ok = |id: Option<usize>| id.is_some_and(|i| world.net.lanes[i].kind != LaneKind::Connector);
    match world.ego_lane() {
        Some((l, pr)) => LaneFrame {
            origin: ego.pos,
            heading: pr.heading,
            offset: pr.lateral,
            left: ok(world.net.lanes[l].left),
            right: ok(world.net.lanes[l].right),
        },
        None => LaneFrame {
            origin: ego.pos,
            heading: ego.psi,
            offset: 0.0,
            left: false,
            right: false,
        },
    }
}

/// The vehicles of each row of `layout` (see [`Slots`]).
pub fn slots(world: &World, layout: Layout) -> Slots {
    match layout {
        Layout::Lanes => lane_slots(world, &lane_frame(world)),
        Layout::Nearest => nearest_slots(world),
    }
}

fn nearest_slots(world: &World) -> Slots {
    let ego = world.ego_pose();
    // Top-N nearest by squared distance (ties by index), insertion into a fixed array.
    let mut best: [(f64, usize); N_NEAREST] = [(f64::INFINITY, usize::MAX); N_NEAREST];
    let r2 = OBS_RANGE * OBS_RANGE;
    for (i, (v, p)) in world
        .traffic
        .vehicles
        .iter()
        .zip(world.traffic.poses.iter())
        .enumerate()
    {
        if !v.active {
            continue;
        }
        let d2 = (p.pos - ego.pos).norm_squared();
        if d2 > r2 || d2 >= best[N_NEAREST - 1].0 {
            continue;
        }
        insert(&mut best, d2, i);
    }
    let mut out: Slots = [None; LANE_SLOTS + OTHER_SLOTS];
    for (o, &(d2, i)) in out.iter_mut().zip(best.iter()) {
        if d2.is_finite() {
            *o = Some(i);
        }
    }
    out
}

/// Inserts `(key, i)` into the ascending array `best`, dropping its last entry.
fn insert<const N: usize>(best: &mut [(f64, usize); N], key: f64, i: usize) {
    let mut k = N - 1;
    while k > 0 && best[k - 1].0 > key {
        best[k] = best[k - 1];
        k -= 1;
    }
    best[k] = (key, i);
}

/// Lane (0 ego, 1 left, 2 right) of a vehicle at `l` in the lane frame, if it is in one
/// of them, aligned with it and within range.
fn lane_of(f: &LaneFrame, l: Vec2, dpsi: f64) -> Option<usize> {
    if l.x.abs() > LANE_RANGE || dpsi.abs() > ALIGNED {
        return None;
    }
    let k = ((l.y + f.offset) / LANE_WIDTH).round();
    match k as i64 {
        0 => Some(0),
        1 if f.left => Some(1),
        -1 if f.right => Some(2),
        _ => None,
    }
}

fn lane_slots(world: &World, f: &LaneFrame) -> Slots {
    let mut out: Slots = [None; LANE_SLOTS + OTHER_SLOTS];
    let mut dist = [f64::INFINITY; LANE_SLOTS];
    for (i, (v, p)) in world
        .traffic
        .vehicles
        .iter()
        .zip(world.traffic.poses.iter())
        .enumerate()
    {
        if !v.active {
            continue;
        }
        let l = to_local(p.pos - f.origin, f.heading);
        let Some(lane) = lane_of(f, l, wrap_angle(p.psi - f.heading)) else {
            continue;
        };
        let slot = lane_slot(lane, usize::from(l.x <= 0.0));
        if l.x.abs() < dist[slot] {
            dist[slot] = l.x.abs();
            out[slot] = Some(i);
        }
    }
    // The nearest of the rest within range, by straight-line distance.
    let mut best = [(f64::INFINITY, usize::MAX); OTHER_SLOTS];
    let r2 = OBS_RANGE * OBS_RANGE;
    for (i, (v, p)) in world
        .traffic
        .vehicles
        .iter()
        .zip(world.traffic.poses.iter())
        .enumerate()
    {
        if !v.active || out[..LANE_SLOTS].contains(&Some(i)) {
            continue;
        }
        let d2 = (p.pos - f.origin).norm_squared();
        if d2 > r2 || d2 >= best[OTHER_SLOTS - 1].0 {
            continue;
        }
        insert(&mut best, d2, i);
    }
    for (o, &(d2, i)) in out[LANE_SLOTS..].iter_mut().zip(best.iter()) {
        if d2.is_finite() {
            *o = Some(i);
        }
    }
    out
}

/// Writes the observation of `layout` into `out` (length `layout.obs_len()`) without
/// allocating.
pub fn write(world: &World, target: &Target, layout: Layout, out: &mut [f32]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let ego = world.ego_pose();
    let rear = Vec2::new(world.ego.x, world.ego.y);
    let d = to_local(target.pos - rear, ego.psi);
    out[0] = (d.x / TARGET_POS_SCALE) as f32;
    out[1] = (d.y / TARGET_POS_SCALE) as f32;
    out[2] = (world.ego.v / SPEED_SCALE) as f32;
    out[3] = (wrap_angle(target.psi - ego.psi) / PI) as f32;
    match layout {
        Layout::Nearest => write_nearest(world, out),
        Layout::Lanes => write_lanes(world, out),
    }
}

fn write_nearest(world: &World, out: &mut [f32]) {
    let ego = world.ego_pose();
    for (row, slot) in nearest_slots(world).iter().take(N_NEAREST).enumerate() {
        let Some(i) = *slot else { break };
        let v = &world.traffic.vehicles[i];
        let p = &world.traffic.poses[i];
        let l = to_local(p.pos - ego.pos, ego.psi);
        let o = &mut out[(row + 1) * NEAREST_ROW..(row + 2) * NEAREST_ROW];
        o[0] = (l.x / SV_POS_SCALE) as f32;
        o[1] = (l.y / SV_POS_SCALE) as f32;
        o[2] = ((v.v - world.ego.v) / SPEED_SCALE) as f32;
        o[3] = (wrap_angle(p.psi - ego.psi) / PI) as f32;
    }
}

/// Inverse time to collision (1/s) at `closing` m/s over a bumper gap of `gap` m, scaled
/// to [0, 1] by [`CLOSING_MAX`].
fn closing_feature(closing: f64, gap: f64) -> f32 {
    if closing <= 0.0 {
        return 0.0;
    }
    ((closing / gap.max(0.5)).min(CLOSING_MAX) / CLOSING_MAX) as f32
}

fn write_lanes(world: &World, out: &mut [f32]) {
    let f = lane_frame(world);
    let ego = world.ego_pose();
    let v_ego = world.ego.v;
    let ego_heading_err = wrap_angle(ego.psi - f.heading);
    out[4] = (f.offset / LANE_WIDTH) as f32;
    out[5] = (v_ego * ego_heading_err.sin() / LATERAL_SPEED_SCALE) as f32;
    let ego_vx = v_ego * ego_heading_err.cos();
    let half = 0.5 * (EGO_LENGTH + CAR_LENGTH);
    let slots = lane_slots(world, &f);
    for (k, slot) in slots.iter().enumerate() {
        let o = &mut out[(k + 1) * LANES_ROW..(k + 2) * LANES_ROW];
        let Some(i) = *slot else {
            if k < LANE_SLOTS {
                let (lane, side) = (k / 2, k % 2);
                let (exists, dy) = match lane {
                    0 => (true, 0.0),
                    1 => (f.left, 1.0),
                    _ => (f.right, -1.0),
                };
                o[1] = (dy - f.offset / LANE_WIDTH) as f32;
                if exists {
                    let edge = LANE_RANGE / SV_POS_SCALE;
                    o[0] = if side == 0 { edge } else { -edge } as f32;
                } else {
                    o[4] = -1.0;
                }
            } else {
                o[0] = (OBS_RANGE / SV_POS_SCALE) as f32;
            }
            continue;
        };
        let v = &world.traffic.vehicles[i];
        let p = &world.traffic.poses[i];
        let l = to_local(p.pos - f.origin, f.heading);
        let dpsi = wrap_angle(p.psi - f.heading);
        o[0] = (l.x / SV_POS_SCALE) as f32;
        o[1] = (l.y / LANE_WIDTH) as f32;
        o[2] = ((v.v - v_ego) / SPEED_SCALE) as f32;
        o[3] = (wrap_angle(p.psi - ego.psi) / PI) as f32;
        o[4] = 1.0;
        o[5] = if k < LANE_SLOTS {
            // Along the lane: a leader closes when slower, a follower when faster.
            let sv_vx = v.v * dpsi.cos();
            let closing = if l.x > 0.0 {
                ego_vx - sv_vx
            } else {
                sv_vx - ego_vx
            };
            closing_feature(closing, l.x.abs() - half)
        } else {
            // Any direction: the rate the straight-line distance shrinks.
            let d = p.pos - ego.pos;
            let dist = d.norm().max(1e-6);
            let vr = heading_vec(p.psi) * v.v - heading_vec(ego.psi) * v_ego;
            closing_feature(-d.dot(&vr) / dist, dist - EGO_LENGTH)
        };
    }
}

/// A lane-slot vehicle measured along the ego's lane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct AlongLane {
    /// Bumper-to-bumper gap (m, 0 when overlapping along the lane).
    pub gap: f64,
    /// How fast the gap shrinks (m/s; negative when it grows).
    pub closing: f64,
}

/// The lane slots' vehicles (leader and follower of the ego, left and right lane, in
/// [`Layout::Lanes`] row order) measured along the ego's lane.
pub(crate) fn lane_neighbours(world: &World) -> [Option<AlongLane>; LANE_SLOTS] {
    let f = lane_frame(world);
    let slots = lane_slots(world, &f);
    let ego = world.ego_pose();
    let ego_vx = world.ego.v * wrap_angle(ego.psi - f.heading).cos();
    let half = 0.5 * (EGO_LENGTH + CAR_LENGTH);
    let mut out = [None; LANE_SLOTS];
    for (o, slot) in out.iter_mut().zip(slots.iter()) {
        let Some(i) = *slot else { continue };
        let v = &world.traffic.vehicles[i];
        let p = &world.traffic.poses[i];
        let x = to_local(p.pos - f.origin, f.heading).x;
        let sv_vx = v.v * wrap_angle(p.psi - f.heading).cos();
        *o = Some(AlongLane {
            gap: (x.abs() - half).max(0.0),
            closing: if x > 0.0 {
                ego_vx - sv_vx
            } else {
                sv_vx - ego_vx
            },
        });
    }
    out
}

/// The lane slot index of `lane` (0 ego, 1 left, 2 right) and `side` (0 leader, 1
/// follower).
pub(crate) const fn lane_slot_index(lane: usize, side: usize) -> usize {
    lane_slot(lane, side)
}
