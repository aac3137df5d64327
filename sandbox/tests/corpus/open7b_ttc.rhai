fn reward(obs) {
    let ttc = obs.min_ttc;
    let ttc_reward = 0;
    if ttc < 2 {
        ttc_reward = -2;
    } else if ttc < 5 {
        ttc_reward = -1;
    } else {
        ttc_reward = 0;
    }
    let speed_reward = obs.ego_speed * 0.05;
    let collision_reward = 0;
    if obs.collision {
        collision_reward = -20;
    }
    #{ ttc_reward: ttc_reward, speed_reward: speed_reward, collision_reward: collision_reward }
}
