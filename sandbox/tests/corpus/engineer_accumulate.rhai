// Penalties accumulated in one variable, reported as one component.
fn reward(obs) {
    let penalty = 0.0;
    if abs(obs.lane_offset) > 1.5 { penalty += 1.0; }
    if abs(obs.heading_error) > 0.3 { penalty += 0.5; }
    if obs.ego_jerk.abs() > 50.0 { penalty += 0.2; }
    if obs.min_ttc < 2.0 { penalty += 2.0 - obs.min_ttc; }
    let bonus = 0.0;
    if obs.success { bonus = 10.0; }
    #{
        progress: obs.progress_step,
        penalty: -penalty,
        bonus: bonus,
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
