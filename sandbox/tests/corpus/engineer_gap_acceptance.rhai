// Gap acceptance for lane changes, with both neighbouring gaps considered.
fn gap_ok(front, rear, speed) {
    front > max(10.0, 1.0 * speed) && rear > max(8.0, 0.8 * speed)
}

fn reward(obs) {
    let ok = gap_ok(obs.front_gap, obs.rear_gap, obs.ego_speed);
    let change = 0.0;
    if obs.lane_change {
        change = if ok { 0.3 } else { -1.0 };
    }
    #{
        change: change,
        progress: 0.5 * obs.progress_step,
        crash: if obs.collision { -30.0 } else { 0.0 },
    }
}
