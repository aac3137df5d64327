// A balanced multi-objective reward with explicit weights.
fn reward(obs) {
    let w_progress = 1.0;
    let w_safety = 2.0;
    let w_comfort = 0.3;
    let w_lane = 0.5;

    let progress = obs.progress_step.clamp(-1.0, 3.0) / 3.0;
    let safety = if obs.collision { -10.0 } else { -(1.0 / obs.min_ttc.max(0.1)).min(2.0) };
    let comfort = -(obs.ego_jerk / 20.0).abs().min(1.0);
    let lane = -(obs.lane_offset.abs() / 2.0).min(1.0);

    #{
        progress: w_progress * progress,
        safety: w_safety * safety,
        comfort: w_comfort * comfort,
        lane: w_lane * lane
    }
}
