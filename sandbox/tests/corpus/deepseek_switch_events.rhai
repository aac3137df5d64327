// Terminal events and lane-dependent shaping with `switch`.
fn reward(obs) {
    let crash = switch obs.collision {
        true => -30.0,
        false => 0.0
    };
    let off = switch obs.off_road {
        true => -20.0,
        _ => 0.0
    };

    let lane_pref = switch obs.lane_index {
        0 => 0.1,
        1 => 0.2,
        2 | 3 => 0.0,
        _ => -0.1
    };

    let base = #{ crash: crash, off_road: off };
    let shaping = #{
        lane: lane_pref,
        speed: 0.3 * clamp(obs.speed_ratio, 0.0, 1.2),
        heading: -0.2 * abs(obs.heading_error)
    };
    base + shaping
}
