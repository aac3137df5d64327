// Encourage driving in the right-most free lane, penalise unnecessary lane changes.
fn reward(obs) {
    let preferred_lanes = [0, 1];
    let lane_bonus = if obs.lane_index in preferred_lanes { 0.2 } else { -0.1 };

    let change_cost = 0.0;
    if obs.lane_change {
        change_cost = -0.3;
        if obs.right_lane_free == false && obs.left_lane_free == false {
            change_cost = -0.6;   // changing lanes into traffic
        }
    }

    let progress = max(0, obs.progress_step) * 0.1;

    #{
        lane: lane_bonus,
        change: change_cost,
        progress: progress,
        collision: if obs.collision { -10 } else { 0.0 }
    }
}
