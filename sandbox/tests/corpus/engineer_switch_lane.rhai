// Lane preference by index: keep right unless overtaking.
fn lane_preference(lane, lanes) {
    switch lane {
        0 => 0.1,
        1 => 0.05,
        2 => 0.0,
        _ => -0.05,
    }
}

fn reward(obs) {
    let overtaking = obs.front_rel_speed < -2.0 && obs.front_gap < 40.0;
    let lane_term = if overtaking { 0.0 } else { lane_preference(obs.lane_index, obs.lane_count) };
    #{
        lane: lane_term,
        speed: min(obs.ego_speed / max(obs.speed_limit, 1.0), 1.0),
        gap: -0.5 * max(0.0, 1.0 - obs.front_gap / 20.0),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
