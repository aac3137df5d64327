fn reward(obs) {
    let done = obs.progress_ratio;
    let bonus = 0;
    if done > 0.5 { bonus = 1; }
    if done > 0.9 { bonus = 3; }
    let speed = if obs.ego_speed < 1.0 { -0.5 } else { 0.0 };
    #{ progress: 2.0 * done, milestone: bonus, stall: speed, crash: if obs.collision { -10.0 } else { 0.0 } }
}
