// Property getters and the maths constants.
fn reward(obs) {
    let heading_deg = obs.heading_error.to_degrees();
    let heading_pen = -(heading_deg.abs() / 180.0);
    let phase = (obs.progress / 100.0).fraction;
    let lane_whole = obs.lane_offset.round;
    #{
        heading: heading_pen,
        phase: 0.01 * (2.0 * PI() * phase).sin(),
        lane: -0.1 * lane_whole.abs(),
        growth: 0.001 * (E() ** obs.progress_ratio),
    }
}
