fn reward(obs) {
    let v = obs.ego_speed;
    let r_speed = if v > obs.speed_limit { -1.0 } else { v / max(obs.speed_limit, 1.0) };
    let r_lane = -abs(obs.lane_offset) * 0.5;
    let r_crash = switch obs.collision { true => -10.0, false => 0.0 };
    #{ speed: r_speed, lane: r_lane, crash: r_crash }
}
