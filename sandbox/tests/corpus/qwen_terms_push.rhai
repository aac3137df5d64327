// Reward for highway driving.
// 1. track the target speed  2. stay in the lane  3. keep a safe gap  4. terminal events
fn reward(obs) {
    let terms = [];

    // 1. speed tracking, normalised by the target
    let target = max(obs.target_speed, 1.0);
    let speed_err = abs(obs.ego_speed - target) / target;
    terms.push(1.0 - speed_err);

    // 2. lane keeping
    terms.push(-0.3 * abs(obs.lane_offset));

    // 3. safe following distance (2 s rule)
    let safe_gap = 2.0 * obs.ego_speed;
    if obs.front_gap < safe_gap {
        terms.push(-0.5 * (safe_gap - obs.front_gap) / max(safe_gap, 1.0));
    }

    let shaped = 0.0;
    for t in terms {
        shaped += t;
    }

    // 4. terminal events
    let terminal = 0.0;
    if obs.collision { terminal = -20.0; }
    if obs.success { terminal = 10.0; }

    #{ shaped: shaped, terminal: terminal }
}
