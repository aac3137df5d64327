// A loop with break that finds the first lane with a larger index that is in range.
fn reward(obs) {
    let lane = obs.lane_index;
    let steps = 0;
    loop {
        if lane >= obs.lane_count - 1 { break; }
        lane += 1;
        steps += 1;
    }
    #{ keep_right: -0.05 * steps, crash: if obs.collision { -20.0 } else { 0.0 } }
}
