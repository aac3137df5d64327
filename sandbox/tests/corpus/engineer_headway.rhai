// Two-second rule with a smooth penalty, plus relative-speed awareness.
const MIN_HEADWAY = 2.0;

fn headway_penalty(gap, speed) {
    let t = gap / max(speed, 0.5);
    if t >= 2.0 { 0.0 } else { -((2.0 - t) / 2.0) ** 2 }
}

fn closing_penalty(rel_speed, gap) {
    // Closing in (negative relative speed) on a near vehicle.
    if rel_speed < 0.0 && gap < 50.0 { rel_speed / 10.0 * (1.0 - gap / 50.0) } else { 0.0 }
}

fn reward(obs) {
    #{
        headway: headway_penalty(obs.front_gap, obs.ego_speed),
        closing: closing_penalty(obs.front_rel_speed, obs.front_gap),
        speed: 0.5 * clamp(obs.speed_ratio, 0.0, 1.0),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
