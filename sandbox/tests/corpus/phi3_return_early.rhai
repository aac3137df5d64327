fn reward(obs) {
    if obs.collision == true {
        return #{ reward: -10.0 };
    }
    if obs.success == true {
        return #{ reward: 10.0 };
    }
    let reward = 0.0;
    let lanes = [0, 1, 2, 3];
    for l in lanes {
        if l == obs.lane_index {
            reward = reward + 0.1 * l;
        }
    }
    reward = reward + obs.ego_speed * 0.01;
    return #{ reward: reward };
}
