// Merging: reward the merge only if some gap in the target lane is large enough.
fn gap_ok(obs, min_front, min_rear) {
    obs.target_lane_front_gap >= min_front && obs.target_lane_rear_gap >= min_rear
}

fn merge_quality(obs) {
    let fronts = [30.0, 20.0, 12.0];
    let rears = [20.0, 12.0, 8.0];
    let scores = [1.0, 0.6, 0.2];
    for k in 0..3 {
        if gap_ok(obs, fronts[k], rears[k]) {
            return scores[k];
        }
    }
    -1.0
}

fn reward(obs) {
    let merge = if obs.lane_change { merge_quality(obs) } else { 0.0 };
    let closing = if obs.target_lane_rear_closing > 3.0 { -0.3 } else { 0.0 };
    #{
        merge: merge,
        closing: closing,
        speed: 0.02 * obs.ego_speed,
        collision: if obs.collision { -40.0 } else { 0.0 }
    }
}
