// Reward function with a smoothed speed penalty.
// The penalty is computed by iterating over several speed bands.
fn reward(obs) {
    let band = 0;
    let penalty = 0.0;
    let band_width = 5.0;

    // Loop over the speed bands above the limit
    while band < 4 {
        let lower = obs.speed_limit + band * band_width;
        if obs.ego_speed > lower {
            penalty -= 0.25 * (band + 1);
        }
        band += 1;
    }

    // Lane keeping term
    let lane_term = -0.5 * obs.lane_offset * obs.lane_offset;

    #{
        overspeed: penalty,
        lane: lane_term,
        progress: 0.1 * obs.progress_step,
        collision: if obs.collision { -25.0 } else { 0.0 }
    }
}
