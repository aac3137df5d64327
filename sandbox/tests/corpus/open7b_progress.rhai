fn reward(obs) {
    let progress_reward = obs.progress_step * 1.0;
    let collision_penalty = 0;
    let offroad_penalty = 0;
    let success_bonus = 0;
    if obs.collision == true { collision_penalty = -50; }
    if obs.off_road == true { offroad_penalty = -20; }
    if obs.success == true { success_bonus = 100; }
    let time_penalty = -0.1;
    return #{
        progress_reward: progress_reward,
        collision_penalty: collision_penalty,
        offroad_penalty: offroad_penalty,
        success_bonus: success_bonus,
        time_penalty: time_penalty
    };
}
