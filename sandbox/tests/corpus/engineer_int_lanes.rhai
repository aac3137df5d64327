// Integer lane arithmetic: distance to the rightmost lane, step-based decay.
fn reward(obs) {
    let lanes_from_right = obs.lane_count - 1 - obs.lane_index;
    let keep_right = -0.05 * lanes_from_right;
    let decay = 1.0 / (1.0 + (obs.step / 100).to_float());
    let change_cost = if obs.lane_change { -0.1 * decay } else { 0.0 };
    #{
        keep_right: keep_right,
        change: change_cost,
        speed: 0.5 * min(obs.speed_ratio, 1.0),
        safety: if obs.collision { -20.0 } else { 0.0 },
    }
}
