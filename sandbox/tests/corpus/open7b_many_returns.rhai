fn reward(obs) {
    if obs.collision {
        return #{ reward: -100.0 };
    }
    if obs.off_road {
        return #{ reward: -50.0 };
    }
    if obs.timeout {
        return #{ reward: -10.0 };
    }
    if obs.success {
        return #{ reward: 100.0 };
    }
    let r = 0.0;
    r = r + obs.progress_step;
    r = r - abs(obs.lane_offset) * 0.1;
    r = r - abs(obs.heading_error) * 0.1;
    return #{ reward: r };
}
