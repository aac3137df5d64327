//! Heterogeneous driving styles of surrounding vehicles, drawn per vehicle from the seed.

use super::idm::IdmParams;
use rand::Rng;

/// A driver's temperament.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DrivingStyle {
    /// Fast, short headways, little politeness, rarely yields.
    Aggressive,
    /// Typical driver.
    Normal,
    /// Slow, long headways, polite, yields early.
    Conservative,
}

/// The parameters a style implies for one vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StyleParams {
    /// The style.
    pub style: DrivingStyle,
    /// IDM parameters (desired speed, headway, minimum gap, acceleration, deceleration).
    pub idm: IdmParams,
    /// MOBIL politeness factor p.
    pub politeness: f64,
    /// MOBIL acceleration threshold (m/s^2).
    pub lane_change_threshold: f64,
    /// Distance (m) to the conflict area within which an approaching ego is yielded to;
    /// 0 means it only yields to an ego already inside the conflict area.
    pub yield_distance: f64,
}

impl DrivingStyle {
    /// Draws a style: 25% aggressive, 50% normal, 25% conservative.
    pub fn sample<R: Rng>(rng: &mut R) -> DrivingStyle {
        let u: f64 = rng.random();
        if u < 0.25 {
            DrivingStyle::Aggressive
        } else if u < 0.75 {
            DrivingStyle::Normal
        } else {
            DrivingStyle::Conservative
        }
    }

    /// Name in lower case.
    pub fn name(self) -> &'static str {
        match self {
            DrivingStyle::Aggressive => "aggressive",
            DrivingStyle::Normal => "normal",
            DrivingStyle::Conservative => "conservative",
        }
    }

    /// Parameters for this style around a base desired speed `v_base` (m/s), with a
    /// little per-vehicle jitter drawn from `rng`.
    pub fn params<R: Rng>(self, v_base: f64, rng: &mut R) -> StyleParams {
        let j = |rng: &mut R, w: f64| 1.0 + w * (rng.random::<f64>() * 2.0 - 1.0);
        let (vf, t, s0, a, b, pol, thr, yd) = match self {
            DrivingStyle::Aggressive => (1.1, 1.0, 1.5, 2.0, 3.5, 0.0, 0.1, 0.0),
            DrivingStyle::Normal => (1.0, 1.5, 2.0, 1.5, 3.0, 0.3, 0.2, 12.0),
            DrivingStyle::Conservative => (0.9, 2.0, 3.0, 1.0, 2.5, 0.6, 0.3, 25.0),
        };
        StyleParams {
            style: self,
            idm: IdmParams {
                v0: (v_base * vf * j(rng, 0.05)).max(1.0),
                time_headway: t * j(rng, 0.1),
                min_gap: s0,
                a_max: a * j(rng, 0.1),
                b_comf: b,
            },
            politeness: pol,
            lane_change_threshold: thr,
            yield_distance: yd,
        }
    }
}
