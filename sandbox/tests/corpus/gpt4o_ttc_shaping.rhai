// Time-to-collision based safety shaping with a speed-tracking term.
fn reward(obs) {
    let ttc = obs.min_ttc;
    let ttc_penalty = 0.0;
    if ttc < 4.0 {
        // Quadratic penalty as the time to collision shrinks
        ttc_penalty = -((4.0 - ttc) ** 2) / 4.0;
    }

    let speed_term = (obs.ego_speed / obs.speed_limit.max(1.0)).min(1.2);
    if speed_term > 1.0 {
        speed_term = 1.0 - 2.0 * (speed_term - 1.0);
    }

    let collision_penalty = if obs.collision { -30.0 } else { 0.0 };

    return #{
        ttc: ttc_penalty,
        speed: 0.6 * speed_term,
        collision: collision_penalty,
        time: -0.01
    };
}
