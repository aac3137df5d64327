// Yaw stability: penalise yaw rate beyond what the steering explains.
fn reward(obs) {
    let expected_yaw = obs.ego_speed * (obs.steering).tan() / 2.7;
    let excess = abs(obs.yaw_rate - expected_yaw);
    #{
        stability: -0.3 * min(excess, 3.0),
        lane: -0.2 * obs.lane_offset ** 2,
        speed: 0.3 * clamp(obs.speed_ratio, 0.0, 1.0),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
