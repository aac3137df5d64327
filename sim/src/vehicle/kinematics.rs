//! Kinematic bicycle model (reference point at the rear axle).

/// State of a kinematic bicycle.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BicycleState {
    /// Position x (m).
    pub x: f64,
    /// Position y (m).
    pub y: f64,
    /// Heading (rad).
    pub psi: f64,
    /// Speed (m/s), never negative.
    pub v: f64,
}

/// Physical limits of the ego.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BicycleLimits {
    /// Wheelbase (m).
    pub wheelbase: f64,
    /// Most braking (m/s^2, negative).
    pub accel_min: f64,
    /// Most acceleration (m/s^2).
    pub accel_max: f64,
    /// Largest steering angle magnitude (rad).
    pub steer_max: f64,
    /// Largest jerk magnitude (m/s^3).
    pub jerk_max: f64,
    /// Largest steering rate magnitude (rad/s).
    pub steer_rate_max: f64,
    /// Top speed (m/s).
    pub v_max: f64,
}

impl Default for BicycleLimits {
    fn default() -> Self {
        BicycleLimits {
            wheelbase: 2.7,
            accel_min: -6.0,
            accel_max: 3.0,
            steer_max: 0.5,
            jerk_max: 10.0,
            steer_rate_max: 0.8,
            v_max: 30.0,
        }
    }
}

impl BicycleState {
    /// Advances one explicit-Euler step of `dt` seconds with acceleration `a` and steering
    /// angle `delta` (both already limited by the caller). Speed is clamped to [0, v_max].
    pub fn step(&self, a: f64, delta: f64, dt: f64, lim: &BicycleLimits) -> BicycleState {
        let (s, c) = self.psi.sin_cos();
        BicycleState {
            x: self.x + dt * self.v * c,
            y: self.y + dt * self.v * s,
            psi: self.psi + dt * self.v * delta.tan() / lim.wheelbase,
            v: (self.v + dt * a).clamp(0.0, lim.v_max),
        }
    }

    /// Yaw rate (rad/s) for steering angle `delta`.
    pub fn yaw_rate(&self, delta: f64, lim: &BicycleLimits) -> f64 {
        self.v * delta.tan() / lim.wheelbase
    }

    /// The body centre (the reference point is the rear axle).
    pub fn centre(&self, lim: &BicycleLimits) -> crate::geometry::Vec2 {
        let h = crate::geometry::heading_vec(self.psi);
        crate::geometry::Vec2::new(self.x, self.y) + h * (lim.wheelbase * 0.5)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_and_turning() {
        let lim = BicycleLimits::default();
        let mut s = BicycleState {
            v: 10.0,
            ..Default::default()
        };
        for _ in 0..10 {
            s = s.step(0.0, 0.0, 0.1, &lim);
        }
        assert!((s.x - 10.0).abs() < 1e-9 && s.y.abs() < 1e-12);
        let t = s.step(0.0, 0.2, 0.1, &lim);
        assert!(t.psi > 0.0);
        let b = s.step(-100.0, 0.0, 0.1, &lim);
        assert_eq!(b.v, 0.0);
    }
}
