// Reward for highway cruising: keep close to the speed limit, stay centred in the lane,
// avoid collisions, and drive smoothly.
fn reward(obs) {
    // Terminal conditions first
    if obs.collision {
        return #{ collision: -100.0, speed: 0.0, lane: 0.0, comfort: 0.0 };
    }
    if obs.off_road {
        return #{ collision: -50.0, speed: 0.0, lane: 0.0, comfort: 0.0 };
    }

    let target = obs.speed_limit;
    let speed_error = (obs.ego_speed - target).abs() / target.max(1.0);
    let speed_reward = 1.0 - speed_error.min(1.0);

    let lane_reward = -0.5 * obs.lane_offset.abs();
    let comfort = -0.05 * obs.ego_jerk.abs() - 0.1 * obs.steering_rate.abs();

    #{
        collision: 0.0,
        speed: speed_reward,
        lane: lane_reward,
        comfort: comfort
    }
}
