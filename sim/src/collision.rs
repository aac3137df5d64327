//! Collisions between oriented boxes (parry2d-f64 SAT test behind a cheap circle check).

use crate::geometry::Pose;
use parry2d_f64::math::{Pose as PPose, Vec2 as PVec2};
use parry2d_f64::shape::Cuboid;

/// Whether two oriented boxes (centre poses, full lengths and widths in metres) overlap.
pub fn boxes_overlap(a: &Pose, la: f64, wa: f64, b: &Pose, lb: f64, wb: f64) -> bool {
    let d = a.pos - b.pos;
    let ra = 0.5 * (la * la + wa * wa).sqrt();
    let rb = 0.5 * (lb * lb + wb * wb).sqrt();
    if d.norm_squared() > (ra + rb) * (ra + rb) {
        return false;
    }
    let ca = Cuboid::new(PVec2::new(la * 0.5, wa * 0.5));
    let cb = Cuboid::new(PVec2::new(lb * 0.5, wb * 0.5));
    let pa = PPose::new(PVec2::new(a.pos.x, a.pos.y), a.psi);
    let pb = PPose::new(PVec2::new(b.pos.x, b.pos.y), b.psi);
    let pab = pa.inverse() * pb;
    parry2d_f64::query::details::intersection_test_cuboid_cuboid(&pab, &ca, &cb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Vec2;

    #[test]
    fn overlap_cases() {
        let a = Pose {
            pos: Vec2::new(0.0, 0.0),
            psi: 0.0,
        };
        let b = Pose {
            pos: Vec2::new(4.0, 0.0),
            psi: 0.0,
        };
        assert!(boxes_overlap(&a, 4.5, 1.8, &b, 4.5, 1.8));
        let c = Pose {
            pos: Vec2::new(5.0, 0.0),
            psi: 0.0,
        };
        assert!(!boxes_overlap(&a, 4.5, 1.8, &c, 4.5, 1.8));
        // Rotated 90 degrees: the corner reaches further.
        let d = Pose {
            pos: Vec2::new(3.0, 0.0),
            psi: std::f64::consts::FRAC_PI_2,
        };
        assert!(boxes_overlap(&a, 4.5, 1.8, &d, 4.5, 1.8));
        let e = Pose {
            pos: Vec2::new(3.3, 0.0),
            psi: std::f64::consts::FRAC_PI_2,
        };
        assert!(!boxes_overlap(&a, 4.5, 1.8, &e, 4.5, 1.8));
        let f = Pose {
            pos: Vec2::new(0.0, 1.9),
            psi: 0.0,
        };
        assert!(!boxes_overlap(&a, 4.5, 1.8, &f, 4.5, 1.8));
    }
}
