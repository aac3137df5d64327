//! Plain 2D geometry helpers on top of nalgebra.

/// A 2D vector / point in metres (world frame: x east, y north).
pub type Vec2 = nalgebra::Vector2<f64>;

/// Wraps an angle to (-π, π].
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let mut r = a % two_pi;
    if r <= -std::f64::consts::PI {
        r += two_pi;
    } else if r > std::f64::consts::PI {
        r -= two_pi;
    }
    r
}

/// Unit vector for a heading angle (radians, counter-clockwise from +x).
#[inline]
pub fn heading_vec(psi: f64) -> Vec2 {
    Vec2::new(psi.cos(), psi.sin())
}

/// Expresses the world-frame offset `d` in a frame rotated by `psi` (x forward, y left).
#[inline]
pub fn to_local(d: Vec2, psi: f64) -> Vec2 {
    let (s, c) = psi.sin_cos();
    Vec2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
}

/// A planar pose: position and heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Position (m).
    pub pos: Vec2,
    /// Heading (rad).
    pub psi: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_angle_stays_in_range() {
        for k in -20..20 {
            let a = k as f64 * 0.7;
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || (1.0 - ((a - w) / std::f64::consts::TAU).fract().abs()) < 1e-9
            );
        }
    }

    #[test]
    fn to_local_rotates() {
        let d = to_local(Vec2::new(0.0, 1.0), std::f64::consts::FRAC_PI_2);
        assert!((d.x - 1.0).abs() < 1e-12 && d.y.abs() < 1e-12);
    }
}
