// Reward function for the intersection task.
fn reward(obs) {
    let reward_map = #{
        progress: 0.0,
        caution: 0.0,
        collision: 0.0,
        success: 0.0
    };

    // Encourage progress
    reward_map.progress = obs.progress_step * 0.2;

    // Be careful in the intersection: slow down if there are vehicles nearby
    if obs.in_intersection {
        if obs.vehicles_nearby > 2 && obs.ego_speed > 8.0 {
            reward_map.caution = -0.5;
        } else {
            reward_map.caution = 0.1;
        }
    }

    // Big penalty for collisions and bonus for success
    if obs.collision {
        reward_map.collision = -100;
    }
    if obs.success {
        reward_map.success = 100;
    }

    reward_map
}
