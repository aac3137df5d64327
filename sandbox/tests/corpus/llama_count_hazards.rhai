// Reward that counts the number of hazards around the ego vehicle.
fn reward(obs) {
    let hazards = 0;

    // Check each of the distances against the threshold
    let distances = [obs.front_gap, obs.rear_gap, obs.target_lane_front_gap, obs.target_lane_rear_gap];
    for d in distances {
        if d > 10.0 {
            continue;
        }
        hazards += 1;
    }

    // Calculate the hazard penalty
    let hazard_penalty = -0.25 * hazards;

    // Calculate the speed reward
    let speed_reward = 0.0;
    if obs.ego_speed > 0.0 {
        speed_reward = min(obs.ego_speed / obs.target_speed, 1.0);
    }

    #{
        hazards: hazard_penalty,
        speed: speed_reward,
        collision: if obs.collision { -10.0 } else { 0.0 }
    }
}
