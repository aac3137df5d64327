// Bounded terms written as min/max chains in method form.
fn reward(obs) {
    let speed = (obs.ego_speed / obs.speed_limit.max(1.0)).min(1.0).max(0.0);
    let gap = (obs.front_gap / 50.0).min(1.0);
    let ttc = (obs.min_ttc / 10.0).min(1.0);
    let lane = 1.0 - obs.lane_offset.abs().min(1.0);
    #{
        speed: 0.4 * speed,
        gap: 0.2 * gap,
        ttc: 0.3 * ttc,
        lane: 0.1 * lane,
        crash: if obs.collision { -10.0 } else { 0.0 },
    }
}
