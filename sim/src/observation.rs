//! The policy's observation: the paper's matrix O_k, normalised and flattened row-major.
//!
//! Row 0 (ego): (Δx, Δy) of the target pose in the ego frame (x forward, y left) / 25 m,
//! ego speed / 20 m/s, Δψ = target heading − ego heading (wrapped) / π.
//! Rows 1..=N_OBS: the nearest surrounding vehicles within 60 m, nearest first:
//! (Δx, Δy) of the vehicle in the ego frame / 50 m, Δv = its speed − ego speed / 20 m/s,
//! Δψ = its heading − ego heading (wrapped) / π. Missing rows are zeros.

use crate::action::Target;
use crate::geometry::{to_local, wrap_angle};
use crate::world::World;

/// Maximum number of observed surrounding vehicles (N_obs).
pub const N_OBS: usize = 6;
/// Features per row.
pub const ROW: usize = 4;
/// Length of the flattened observation.
pub const OBS_LEN: usize = (N_OBS + 1) * ROW;
/// Observation range (m).
pub const OBS_RANGE: f64 = 60.0;
/// Scale of the ego row's position deviations (m).
pub const TARGET_POS_SCALE: f64 = 25.0;
/// Scale of surrounding-vehicle positions (m).
pub const SV_POS_SCALE: f64 = 50.0;
/// Scale of speeds (m/s).
pub const SPEED_SCALE: f64 = 20.0;

/// Length of the observation vector (same as [`OBS_LEN`]).
pub const fn observation_len() -> usize {
    OBS_LEN
}

/// Writes the observation into `out` (length [`OBS_LEN`]) without allocating.
pub fn write(world: &World, target: &Target, out: &mut [f32]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let ego = world.ego_pose();
    let rear = crate::geometry::Vec2::new(world.ego.x, world.ego.y);
    let d = to_local(target.pos - rear, ego.psi);
    out[0] = (d.x / TARGET_POS_SCALE) as f32;
    out[1] = (d.y / TARGET_POS_SCALE) as f32;
    out[2] = (world.ego.v / SPEED_SCALE) as f32;
    out[3] = (wrap_angle(target.psi - ego.psi) / std::f64::consts::PI) as f32;
    // Top-N nearest by squared distance (ties by index), insertion into a fixed array.
    let mut best: [(f64, usize); N_OBS] = [(f64::INFINITY, usize::MAX); N_OBS];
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
        if d2 > r2 || d2 >= best[N_OBS - 1].0 {
            continue;
        }
        let mut k = N_OBS - 1;
        while k > 0 && best[k - 1].0 > d2 {
            best[k] = best[k - 1];
            k -= 1;
        }
        best[k] = (d2, i);
    }
    for (row, &(d2, i)) in best.iter().enumerate() {
        if !d2.is_finite() {
            break;
        }
        let v = &world.traffic.vehicles[i];
        let p = &world.traffic.poses[i];
        let l = to_local(p.pos - ego.pos, ego.psi);
        let o = &mut out[(row + 1) * ROW..(row + 2) * ROW];
        o[0] = (l.x / SV_POS_SCALE) as f32;
        o[1] = (l.y / SV_POS_SCALE) as f32;
        o[2] = ((v.v - world.ego.v) / SPEED_SCALE) as f32;
        o[3] = (wrap_angle(p.psi - ego.psi) / std::f64::consts::PI) as f32;
    }
}
