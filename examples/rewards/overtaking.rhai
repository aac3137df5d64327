// A hand-written reward for multi-lane overtaking: the shape a generator writes.
// Components are what the reward analyst reads, so each one is named for a behaviour.
// Its outcomes are ordered, as `ogr reward audit` checks (success > timeout > stopped >
// collision): a crash or leaving the road costs more than any dense term can earn, and
// the dense penalties are small beside the progress a moving car makes. It is the
// example of a full script with a helper and a WebAssembly twin (overtaking.wat).

fn headway_term(obs) {
    // Penalise closing in on the vehicle ahead; nothing beyond two seconds of gap.
    let time_gap = obs.front_gap / max(obs.ego_speed, 1.0);
    if time_gap < 2.0 { -(2.0 - time_gap) * 0.5 } else { 0.0 }
}

fn reward(obs) {
    let r = obs.speed_ratio;
    // Track the limit: full credit at the limit, falling off on either side.
    let speed = if r <= 1.0 { r } else { 1.0 - 3.0 * (r - 1.0) };
    let ttc_risk = exp(-clamp(obs.min_ttc, 0.0, 10.0) / 1.5);
    #{
        progress: clamp(obs.progress_step / 2.5, -1.0, 1.0),
        speed: 0.5 * speed,
        safety: if obs.collision { -100.0 } else { -0.5 * ttc_risk },
        headway: headway_term(obs),
        lane_keeping: -0.1 * min(abs(obs.lane_offset), 2.0) - 0.15 * abs(obs.heading_error),
        comfort: -0.005 * min(abs(obs.ego_jerk), 20.0) - 0.05 * abs(obs.steering_rate),
        lane_change: if obs.lane_change && obs.front_gap > 60.0 { -0.1 } else { 0.0 },
        terminal: if obs.success { 10.0 } else if obs.off_road { -100.0 } else if obs.timeout { -5.0 } else { -0.01 },
    }
}
