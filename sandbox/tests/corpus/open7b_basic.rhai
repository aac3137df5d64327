fn reward(obs) {
    let reward = 0;
    if obs.collision == true {
        reward = -100;
        return #{ score: reward };
    }
    reward += obs.ego_speed * 0.1;
    if obs.ego_speed > obs.speed_limit {
        reward -= 1;
    }
    reward -= obs.lane_offset.abs() * 0.5;
    return #{ score: reward };
}
