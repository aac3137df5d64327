// Reward function for overtaking slower vehicles safely.
fn reward(obs) {
    let reward = #{ overtake: 0.0, safety: 0.0, speed: 0.0, collision: 0.0 };

    // Reward for being faster than the car in front when changing lanes
    if obs.lane_change && obs.front_rel_speed > 0.0 {
        if obs.target_lane_rear_gap > 10.0 && obs.target_lane_front_gap > 15.0 {
            reward.overtake = 1.0;
        } else {
            reward.overtake = -1.0;
        }
    }

    // Safety: penalize small time to collision
    if obs.leader_ttc < 3.0 {
        reward.safety = -(3.0 - obs.leader_ttc);
    }

    // Speed reward
    reward.speed = 0.02 * obs.ego_speed;

    if obs.collision {
        reward.collision = -50;
    }

    return reward;
}
