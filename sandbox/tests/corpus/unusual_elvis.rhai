// Optional chaining and null coalescing over a map of settings.
fn reward(obs) {
    let cfg = #{ speed_weight: 0.5, lane_weight: 0.2 };
    let w_speed = cfg?.speed_weight ?? 1.0;
    let w_lane = cfg.lane_weight ?? 0.1;
    let w_comfort = cfg.comfort_weight ?? 0.05;
    #{
        speed: w_speed * min(obs.speed_ratio, 1.0),
        lane: -w_lane * abs(obs.lane_offset),
        comfort: -w_comfort * abs(obs.ego_jerk) / 10.0,
    }
}
