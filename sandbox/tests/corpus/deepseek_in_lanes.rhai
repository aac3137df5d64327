// Lane discipline on a multi-lane road.
fn reward(obs) {
    let edge = obs.lane_count - 1;
    let outer = [0, edge];
    let on_edge = obs.lane_index in outer;

    let lane = 0.0;
    if obs.lane_count > 2 && on_edge && !obs.lane_change {
        lane = -0.05;       // prefer inner lanes on wide roads
    }
    if obs.lane_index > edge {
        lane = -1.0;        // should not happen
    }

    let centre = -0.4 * min(abs(obs.lane_offset), 2.0);
    #{ lane: lane, centre: centre, speed: 0.25 * min(obs.speed_ratio, 1.0) }
}
