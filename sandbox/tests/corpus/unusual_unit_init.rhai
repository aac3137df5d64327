// A variable declared without a value and assigned on every branch.
fn reward(obs) {
    let mode;
    if obs.in_intersection {
        mode = 0.5;
    } else if obs.lane_change {
        mode = 0.8;
    } else {
        mode = 1.0;
    }
    let speed = mode * min(obs.speed_ratio, 1.0);
    #{ speed: speed, crash: if obs.collision { -20.0 } else { 0.0 } }
}
