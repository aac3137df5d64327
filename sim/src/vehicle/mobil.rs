//! MOBIL lane-change decisions (Kesting, Treiber, Helbing 2007).

use super::idm::{self, IdmParams};

/// A neighbour seen from the deciding vehicle: bumper-to-bumper gap (m, never negative
/// when the vehicles do not overlap) and speed (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// Gap (m); negative means the bodies overlap longitudinally.
    pub gap: f64,
    /// Speed (m/s).
    pub v: f64,
}

/// The situation around a vehicle for one candidate lane.
#[derive(Debug, Clone, Copy)]
pub struct LaneSituation {
    /// Leader in the current lane.
    pub cur_leader: Option<Neighbour>,
    /// Leader the vehicle would have in the target lane.
    pub new_leader: Option<Neighbour>,
    /// Follower it would have in the target lane, with that follower's IDM parameters.
    pub new_follower: Option<(Neighbour, IdmParams)>,
}

/// MOBIL parameters of the deciding vehicle.
#[derive(Debug, Clone, Copy)]
pub struct MobilParams {
    /// Politeness factor p.
    pub politeness: f64,
    /// Acceleration gain threshold (m/s^2).
    pub threshold: f64,
    /// Largest deceleration imposed on the new follower (m/s^2, positive).
    pub b_safe: f64,
    /// Gap (m) that must be free ahead and behind in the target lane.
    pub min_free_gap: f64,
    /// Bonus (m/s^2) added to the incentive (positive for moving right, keep-right rule).
    pub bias: f64,
}

/// Whether the vehicle (speed `v`, IDM `p`) should change into the target lane. The
/// target gap must be free (both gaps at least `min_free_gap`), the new follower must not
/// have to brake harder than `b_safe`, and the incentive must beat the threshold.
pub fn should_change(p: &IdmParams, v: f64, sit: &LaneSituation, m: &MobilParams) -> bool {
    // Safety: the gap itself must be free.
    if sit.new_leader.is_some_and(|l| l.gap < m.min_free_gap) {
        return false;
    }
    if let Some((f, _)) = sit.new_follower {
        if f.gap < m.min_free_gap {
            return false;
        }
    }
    // Safety: the new follower's braking after the change.
    let (nf_before, nf_after) = match sit.new_follower {
        Some((f, fp)) => {
            let before = idm::accel(
                &fp,
                f.v,
                sit.new_leader
                    .map(|l| (l.gap + f.gap + super::CAR_LENGTH, l.v)),
            );
            let after = idm::accel(&fp, f.v, Some((f.gap, v)));
            (before, after)
        }
        None => (0.0, 0.0),
    };
    if nf_after < -m.b_safe {
        return false;
    }
    // Safety: the vehicle itself must not have to brake hard behind its new leader.
    let self_after = idm::accel(p, v, sit.new_leader.map(|l| (l.gap, l.v)));
    if self_after < -m.b_safe {
        return false;
    }
    let self_before = idm::accel(p, v, sit.cur_leader.map(|l| (l.gap, l.v)));
    let incentive = self_after - self_before + m.politeness * (nf_after - nf_before) + m.bias;
    incentive > m.threshold
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn idm_p() -> IdmParams {
        IdmParams {
            v0: 25.0,
            time_headway: 1.5,
            min_gap: 2.0,
            a_max: 1.5,
            b_comf: 3.0,
        }
    }

    fn mob() -> MobilParams {
        MobilParams {
            politeness: 0.2,
            threshold: 0.1,
            b_safe: 4.0,
            min_free_gap: 4.0,
            bias: 0.0,
        }
    }

    #[test]
    fn changes_to_pass_a_slow_leader_when_target_lane_is_empty() {
        let sit = LaneSituation {
            cur_leader: Some(Neighbour { gap: 15.0, v: 8.0 }),
            new_leader: None,
            new_follower: None,
        };
        assert!(should_change(&idm_p(), 20.0, &sit, &mob()));
    }

    #[test]
    fn never_changes_into_an_occupied_gap() {
        // Random situations; whenever MOBIL says "change", the target lane must have a
        // free gap ahead and behind (no body within min_free_gap).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut changes = 0;
        for _ in 0..20_000 {
            let v = rng.random_range(0.0..30.0);
            let nb = |rng: &mut rand_chacha::ChaCha8Rng| {
                if rng.random_bool(0.2) {
                    None
                } else {
                    Some(Neighbour {
                        gap: rng.random_range(-6.0..60.0),
                        v: rng.random_range(0.0..30.0),
                    })
                }
            };
            let sit = LaneSituation {
                cur_leader: nb(&mut rng),
                new_leader: nb(&mut rng),
                new_follower: nb(&mut rng).map(|n| (n, idm_p())),
            };
            if should_change(&idm_p(), v, &sit, &mob()) {
                changes += 1;
                assert!(sit.new_leader.is_none_or(|l| l.gap >= 4.0));
                assert!(sit.new_follower.is_none_or(|(f, _)| f.gap >= 4.0));
            }
        }
        assert!(
            changes > 100,
            "the test should exercise changes, got {changes}"
        );
    }

    #[test]
    fn does_not_cut_in_front_of_a_fast_follower() {
        let sit = LaneSituation {
            cur_leader: Some(Neighbour { gap: 10.0, v: 5.0 }),
            new_leader: None,
            new_follower: Some((Neighbour { gap: 6.0, v: 28.0 }, idm_p())),
        };
        assert!(!should_change(&idm_p(), 10.0, &sit, &mob()));
    }
}
