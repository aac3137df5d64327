fn reward(obs) {
    let speed = obs.ego_speed;
    let limit = obs.speed_limit;
    let r_speed = 0.0;
    if speed < limit {
        r_speed = speed / limit;
    } else {
        r_speed = 1.0 - (speed - limit) / limit;
    }
    let r_collision = 0.0;
    if obs.collision {
        r_collision = -10.0;
    }
    let r_lane = 0.0;
    if obs.lane_offset > 1.0 {
        r_lane = -1.0;
    }
    if obs.lane_offset < -1.0 {
        r_lane = -1.0;
    }
    #{ speed: r_speed, collision: r_collision, lane: r_lane }
}
