fn reward(obs) {
    let safe_distance = 20.0;
    let distance = obs.front_gap;
    let distance_reward = 0.0;
    if distance < safe_distance {
        distance_reward = -1.0 * (safe_distance - distance) / safe_distance;
    } else {
        distance_reward = 0.1;
    }
    let speed_reward = obs.ego_speed / 30.0;
    if speed_reward > 1.0 {
        speed_reward = 1.0;
    }
    let total = distance_reward + speed_reward;
    if obs.collision {
        total = total - 10.0;
    }
    return #{ distance_reward: distance_reward, speed_reward: speed_reward, collision: if obs.collision { -10.0 } else { 0.0 } };
}
