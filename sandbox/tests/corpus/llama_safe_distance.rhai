// Reward function that encourages keeping a safe distance from the vehicle ahead.
fn reward(obs) {
    // Calculate the safe distance based on the current speed
    let safe_distance = obs.ego_speed * 1.5 + 5.0;

    // Calculate the distance reward
    let distance_reward = 0.0;
    if obs.front_gap >= safe_distance {
        distance_reward = 1.0;
    } else {
        distance_reward = obs.front_gap / safe_distance - 1.0;
    }

    // Calculate the speed reward
    let speed_reward = obs.ego_speed / 40.0;

    // Check for collisions
    if obs.collision {
        return #{ distance: 0.0, speed: 0.0, collision: -50.0 };
    }

    print("Distance reward: " + distance_reward);
    print("Speed reward: " + speed_reward);

    return #{ distance: distance_reward, speed: speed_reward, collision: 0.0 };
}
