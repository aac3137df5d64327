// Weighted penalties from a table: one loop, one sum per component group.
fn reward(obs) {
    let weights = [0.05, 0.1, 0.5, 0.3];
    let terms = [abs(obs.ego_jerk) / 10.0, abs(obs.steering_rate), abs(obs.lane_offset), abs(obs.heading_error)];
    let comfort = 0.0;
    for i in 0..4 {
        comfort -= weights[i] * terms[i];
    }
    let progress = clamp(obs.progress_step / 2.5, -1.0, 1.0);
    #{
        comfort: comfort,
        progress: progress,
        terminal: if obs.success { 10.0 } else if obs.collision || obs.off_road { -10.0 } else { 0.0 },
    }
}
