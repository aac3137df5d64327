//! The paper's multi-discrete action and its decoding into a target for the MPC.
//!
//! * A1 (`waypoint`, 5 choices): one of the five route waypoints nearest ahead of the ego
//!   (spacing [`crate::scenario::WAYPOINT_SPACING`]); a nearer waypoint also caps the
//!   reference speed at `distance / WAYPOINT_TIME`, so choosing it means "slow down".
//! * A2 (`speed`, 5 choices): reference speed {0, ¼, ½, ¾, 1} × the lane's speed limit.
//! * A3 (`lane_change`, 3 choices): index 0 = left (−1), 1 = keep (0), 2 = right (+1).
//!   The target lane is sticky: −1/+1 move it one lane left/right (never more than one
//!   lane away from the ego's lane, never onto a lane that does not exist) and 0 keeps
//!   it, so one command starts a lane change that completes under "keep", and the
//!   opposite command aborts it. Lanes are counted relative to the route, which itself
//!   changes lanes where A* planned it (merging, turning from the wrong lane).

use crate::error::SimError;
use crate::geometry::{heading_vec, Vec2};
use crate::road::Route;

/// Number of choices of each sub-action (A1, A2, A3).
pub const ACTION_DIMS: [usize; 3] = [5, 5, 3];
/// Names of the sub-actions (A1, A2, A3), as an exported policy names its outputs.
pub const ACTION_NAMES: [&str; 3] = ["waypoint", "speed", "lane_change"];
/// Fractions of the speed limit selected by A2.
pub const SPEED_FRACTIONS: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
/// Time (s) to reach the selected waypoint that caps the reference speed.
pub const WAYPOINT_TIME: f64 = 1.0;
/// Comfortable acceleration of the reference speed profile (m/s^2).
pub const PROFILE_ACCEL: f64 = 2.0;
/// Comfortable deceleration of the reference speed profile (m/s^2).
pub const PROFILE_DECEL: f64 = 3.0;

/// One multi-discrete action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Action {
    /// A1: waypoint index 0..5 (0 = nearest ahead).
    pub waypoint: usize,
    /// A2: speed index 0..5.
    pub speed: usize,
    /// A3: lane-change index 0..3 (0 left, 1 keep, 2 right).
    pub lane_change: usize,
}

impl Action {
    /// Keep the lane, aim at the farthest waypoint, drive at the speed limit.
    pub const CRUISE: Action = Action {
        waypoint: 4,
        speed: 4,
        lane_change: 1,
    };

    /// Builds an action from the three indices, checking their ranges.
    pub fn from_indices(idx: [usize; 3]) -> Result<Action, SimError> {
        for (c, (&v, &m)) in idx.iter().zip(ACTION_DIMS.iter()).enumerate() {
            if v >= m {
                return Err(SimError::InvalidAction {
                    component: c,
                    value: v,
                    max: m,
                });
            }
        }
        Ok(Action {
            waypoint: idx[0],
            speed: idx[1],
            lane_change: idx[2],
        })
    }

    /// The three indices.
    pub fn indices(&self) -> [usize; 3] {
        [self.waypoint, self.speed, self.lane_change]
    }

    /// The paper's A3 value: −1 left, 0 keep, +1 right.
    pub fn lane_change_dir(&self) -> i32 {
        self.lane_change as i32 - 1
    }
}

/// An action decoded against the current state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Target {
    /// Target position (the selected waypoint, shifted to the target lane).
    pub pos: Vec2,
    /// Target heading (rad).
    pub psi: f64,
    /// Reference speed after the waypoint cap (m/s).
    pub speed: f64,
    /// Route arc length of the waypoint (m).
    pub route_s: f64,
    /// Lateral offset of the target lane from the route (m, left positive).
    pub lateral: f64,
}

/// Fills `out` (length N) with reference states (x, y, ψ, v) for stages 1..=N: along the
/// route from arc length `s0` with a speed profile from `v0` toward `target.speed`, and
/// a lateral offset approaching `target.lateral` from `lat0` exponentially in distance,
/// with length scale max(half the distance to the waypoint, 0.9 s of travel, 5 m).
pub fn build_reference(
    route: &Route,
    s0: f64,
    lat0: f64,
    v0: f64,
    target: &Target,
    dt: f64,
    out: &mut [[f64; 4]],
) {
    let mut v = v0;
    let mut d = 0.0;
    // First-order approach in distance: memoryless, so re-planning every step from the
    // current offset continues the same manoeuvre instead of restarting it.
    let lambda = (0.5 * (target.route_s - s0)).max(0.9 * v0).max(5.0);
    let dl = target.lateral - lat0;
    for o in out.iter_mut() {
        let dv = (target.speed - v).clamp(-PROFILE_DECEL * dt, PROFILE_ACCEL * dt);
        v += dv;
        d += v * dt;
        let decay = (-d / lambda).exp();
        let lat = target.lateral - dl * decay;
        let slope = dl * decay / lambda;
        let (p, h) = route.path.point_extrapolated(s0 + d);
        let n = heading_vec(h + std::f64::consts::FRAC_PI_2);
        let q = p + n * lat;
        *o = [q.x, q.y, h + slope.atan(), v];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indices_are_checked() {
        assert!(Action::from_indices([4, 4, 2]).is_ok());
        let e = Action::from_indices([5, 0, 0]).unwrap_err().to_string();
        assert!(e.contains("component 0") && e.contains("0..5"), "{e}");
        assert!(Action::from_indices([0, 0, 3]).is_err());
        assert_eq!(Action::CRUISE.lane_change_dir(), 0);
    }
}
