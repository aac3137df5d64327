// Here is a reward function for the autonomous driving task.
// It rewards the agent for driving at the target speed, staying in the lane,
// and avoiding collisions.
fn reward(obs) {
    // Initialize the reward
    let reward = 0.0;

    // Reward for driving close to the target speed
    let speed_diff = obs.ego_speed - obs.target_speed;
    if speed_diff.abs() < 2.0 {
        reward += 1.0;
    } else if speed_diff.abs() < 5.0 {
        reward += 0.5;
    } else {
        reward -= 0.5;
    }

    // Reward for staying in the lane
    let lane_reward = 0;
    if obs.lane_offset.abs() < 0.5 {
        lane_reward = 1;
    }

    // Penalty for collisions
    let collision_penalty = 0;
    if obs.collision == true {
        collision_penalty = -100;
    }

    debug(reward);

    // Return the reward components
    #{
        speed: reward,
        lane: lane_reward,
        collision: collision_penalty
    }
}
