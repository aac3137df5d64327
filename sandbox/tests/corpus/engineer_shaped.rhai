// Shaped terms, each bounded; weights chosen so no term dominates.
fn saturate(x, scale) {
    // Smooth saturation to [-1, 1].
    (x / scale).tanh()
}

fn gaussian(x, sigma) {
    exp(-(x * x) / (2.0 * sigma * sigma))
}

fn reward(obs) {
    let speed_err = obs.ego_speed - obs.target_speed;
    #{
        speed: 0.6 * gaussian(speed_err, 3.0),
        lane: 0.3 * gaussian(obs.lane_offset, 0.5),
        heading: 0.2 * gaussian(obs.heading_error, 0.1),
        progress: 0.4 * saturate(obs.progress_step, 2.0),
        jerk: -0.1 * saturate(abs(obs.ego_jerk), 30.0),
        safety: if obs.collision { -15.0 } else { -0.5 * exp(-obs.min_ttc / 2.0) },
    }
}
