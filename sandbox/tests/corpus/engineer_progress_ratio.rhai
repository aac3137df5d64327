// Progress with diminishing returns near the goal; penalty for stalling.
fn reward(obs) {
    let p = obs.progress_ratio;
    let step = obs.progress_step;
    let stalled = obs.ego_speed < 0.5 && !obs.in_intersection && obs.front_gap > 20.0;
    #{
        progress: 2.0 * step / (1.0 + 4.0 * p),
        completion: if obs.success { 25.0 } else { 0.0 },
        stall: if stalled { -0.2 } else { 0.0 },
        failure: if obs.collision || obs.off_road { -25.0 } else if obs.timeout { -5.0 } else { 0.0 },
    }
}
