fn reward(obs) {
    let r = 0.0;
    if obs.ego_speed > 5.0 {
        if obs.front_gap > 30.0 {
            r = 1.0;
        } else {
            if obs.front_gap > 10.0 {
                r = 0.5;
            } else {
                r = -0.5;
            }
        }
    } else {
        r = -0.2;
    }
    let crash = 0.0;
    if obs.collision { crash = -10.0; }
    return #{ driving: r, crash: crash };
}
