// Lane keeping: penalise offset and heading error with a smooth kernel.
fn reward(obs) {
    let offset = obs.lane_offset;
    let heading = obs.heading_error;

    // Gaussian-like kernels keep the reward bounded in [0, 1]
    let offset_score = (-(offset * offset) / 0.5).exp();
    let heading_score = (-(heading.abs()) / 0.2).exp();

    let steering_penalty = -0.2 * obs.steering.abs() - 0.05 * obs.steering_rate.abs();

    #{
        offset: 0.5 * offset_score,
        heading: 0.3 * heading_score,
        steering: steering_penalty,
        crash: if obs.collision { -10.0 } else { 0.0 }
    }
}
