fn reward(obs) {
    let lane_change_penalty = 0;
    if obs.lane_change == true {
        lane_change_penalty = -1;
        if obs.left_lane_free == true {
            lane_change_penalty = 0;
        }
        if obs.right_lane_free == true {
            lane_change_penalty = 0;
        }
    }
    let speed = obs.ego_speed / obs.speed_limit;
    let lane_center = 1 - abs(obs.lane_offset);
    return #{ lane_change_penalty: lane_change_penalty, speed: speed, lane_center: lane_center };
}
