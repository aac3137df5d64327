// Piecewise gap reward.
fn reward(obs) {
    let gaps = [5.0, 10.0, 20.0, 40.0];
    let gap_r = -1.0;
    for g in gaps {
        if obs.front_gap < g { break; }
        gap_r += 0.5;
    }
    #{
        gap: gap_r,
        speed: 0.03 * obs.ego_speed,
        crash: if obs.collision { -20.0 } else { 0.0 }
    }
}
