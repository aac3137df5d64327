// Track the chosen target speed while respecting the limit.
fn reward(obs) {
    let limit = obs.speed_limit;
    let chosen = obs.target_speed;
    let actual = obs.ego_speed;

    let overspeed = (chosen - limit).max(0.0);
    let tracking = -(actual - chosen).abs() / 10.0;

    let limit_pen = -0.5 * overspeed;
    let low_speed_pen = if actual < 2.0 && !obs.in_intersection { -0.3 } else { 0.0 };

    return #{
        tracking: tracking,
        limit: limit_pen,
        low_speed: low_speed_pen,
        collision: if obs.collision { -20.0 } else { 0.0 }
    };
}
