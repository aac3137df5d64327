// Dense and sparse parts built separately, merged at the end.
fn dense(obs) {
    #{
        speed: 0.5 * obs.speed_ratio.min(1.0),
        lane: -0.3 * obs.lane_offset.abs(),
        heading: -0.3 * obs.heading_error.abs()
    }
}

fn sparse(obs) {
    let s = #{ terminal: 0.0 };
    if obs.collision { s.terminal = -30.0; }
    else if obs.success { s.terminal = 30.0; }
    s
}

fn reward(obs) {
    dense(obs) + sparse(obs)
}
