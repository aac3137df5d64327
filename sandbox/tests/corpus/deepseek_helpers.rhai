// Modular reward: each term is a helper returning a value in [-1, 1].

fn speed_term(obs) {
    if obs.speed_limit <= 0.0 {
        return 0.0;
    }
    let r = obs.ego_speed / obs.speed_limit;
    if r > 1.0 {
        return 1.0 - 2.0 * (r - 1.0);
    }
    r
}

fn lane_term(obs) {
    let off = abs(obs.lane_offset);
    if off > 2.0 { -1.0 } else { 1.0 - off }
}

fn safety_term(obs) {
    let ttc = obs.min_ttc;
    if ttc >= 4.0 {
        return 0;
    }
    -(4.0 - ttc) / 4.0
}

fn reward(obs) {
    const W_SPEED = 0.5;
    const W_LANE = 0.3;
    const W_SAFETY = 1.0;

    #{
        speed: W_SPEED * speed_term(obs),
        lane: W_LANE * lane_term(obs),
        safety: W_SAFETY * safety_term(obs),
        terminal: if obs.collision { -10.0 } else if obs.success { 10.0 } else { 0.0 }
    }
}
