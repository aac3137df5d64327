// A closure bound to a variable and called through it.
fn reward(obs) {
    let sq = |x| x * x;
    #{
        lane: -sq.call(obs.lane_offset),
        heading: -sq.call(obs.heading_error),
    }
}
