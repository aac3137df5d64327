//! The Intelligent Driver Model (Treiber et al. 2000).

/// IDM parameters of one driver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdmParams {
    /// Desired speed v0 (m/s).
    pub v0: f64,
    /// Desired time headway T (s).
    pub time_headway: f64,
    /// Minimum (jam) gap s0 (m).
    pub min_gap: f64,
    /// Maximum acceleration a (m/s^2).
    pub a_max: f64,
    /// Comfortable deceleration b (m/s^2, positive).
    pub b_comf: f64,
}

/// Exponent of the free-road term.
pub const DELTA: f64 = 4.0;
/// The hardest braking IDM may command (m/s^2, positive).
pub const B_MAX: f64 = 9.0;

/// IDM acceleration for speed `v`, bumper-to-bumper `gap` to the leader and the leader's
/// speed `v_lead`; `None` for the leader means free road. Clamped to [-B_MAX, a_max].
pub fn accel(p: &IdmParams, v: f64, leader: Option<(f64, f64)>) -> f64 {
    let r = v / p.v0.max(0.1);
    let r2 = r * r;
    let free = 1.0 - r2 * r2; // (v/v0)^DELTA with DELTA = 4
    let inter = match leader {
        Some((gap, v_lead)) => {
            let dv = v - v_lead;
            let s_star = p.min_gap
                + (v * p.time_headway + v * dv / (2.0 * (p.a_max * p.b_comf).sqrt())).max(0.0);
            let g = gap.max(0.05);
            (s_star / g).powi(2)
        }
        None => 0.0,
    };
    (p.a_max * (free - inter)).clamp(-B_MAX, p.a_max)
}

/// The IDM equilibrium gap for a follower at steady speed `v` behind a leader at the same
/// speed: s_e = (s0 + vT) / sqrt(1 - (v/v0)^δ).
pub fn equilibrium_gap(p: &IdmParams, v: f64) -> f64 {
    (p.min_gap + v * p.time_headway) / (1.0 - (v / p.v0).powf(DELTA)).max(1e-9).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> IdmParams {
        IdmParams {
            v0: 25.0,
            time_headway: 1.5,
            min_gap: 2.0,
            a_max: 1.5,
            b_comf: 3.0,
        }
    }

    #[test]
    fn follower_settles_at_equilibrium_gap() {
        // A leader cruising at 15 m/s; the follower starts 80 m behind at 20 m/s.
        let p = p();
        let dt = 0.05;
        let v_lead = 15.0;
        let (mut x_lead, mut x, mut v) = (100.0, 20.0, 20.0);
        let len = 4.5;
        for _ in 0..(600.0 / dt) as usize {
            let gap = x_lead - x - len;
            let a = accel(&p, v, Some((gap, v_lead)));
            v = (v + a * dt).max(0.0);
            x += v * dt;
            x_lead += v_lead * dt;
        }
        let gap = x_lead - x - len;
        let want = equilibrium_gap(&p, v_lead);
        assert!((v - v_lead).abs() < 1e-3, "speed {v}");
        assert!((gap - want).abs() < 0.05, "gap {gap} vs equilibrium {want}");
    }

    #[test]
    fn free_road_reaches_desired_speed() {
        let p = p();
        let mut v: f64 = 0.0;
        for _ in 0..2000 {
            v += accel(&p, v, None) * 0.1;
        }
        assert!((v - p.v0).abs() < 0.5);
    }

    #[test]
    fn brakes_hard_when_too_close() {
        assert!(accel(&p(), 20.0, Some((3.0, 0.0))) <= -B_MAX + 1e-9);
    }
}
