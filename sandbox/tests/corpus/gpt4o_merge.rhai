// On-ramp merge: reward matching the speed of the rear vehicle and finding a gap.
fn reward(obs) {
    let out = #{ merge: 0.0, match_speed: 0.0, gap: 0.0, crash: 0.0 };

    if obs.collision {
        out.crash = -30.0;
        return out;
    }

    let rel = (obs.ego_speed - obs.rear_speed).abs();
    out.match_speed = -0.05 * rel;

    if obs.rear_gap > 15.0 && obs.front_gap > 15.0 {
        out.gap = 0.5;
    } else if obs.rear_gap < 5.0 {
        out.gap = -1.0;
    }

    if obs.lane_change {
        out.merge = 1.0;
    }
    out
}
