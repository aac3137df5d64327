// Per-lane speed factors from a table indexed by the current lane.
fn reward(obs) {
    let factors = [0.9, 1.0, 1.05, 1.1];
    let desired = obs.speed_limit * factors[obs.lane_index];
    let err = (obs.ego_speed - desired) / max(desired, 1.0);
    #{
        speed: 0.5 - 0.5 * min(abs(err), 1.0),
        crash: if obs.collision { -20.0 } else { 0.0 },
        lane: -0.1 * abs(obs.lane_offset),
    }
}
