// Comfort: penalise each dynamic quantity above its comfortable limit.
fn reward(obs) {
    let values = [abs(obs.ego_accel), abs(obs.ego_jerk), abs(obs.yaw_rate), abs(obs.steering_rate)];
    let limits = [2.0, 10.0, 0.3, 1.0];
    let weights = [0.3, 0.1, 0.5, 0.2];

    let discomfort = 0.0;
    let i = 0;
    while i < 4 {
        let excess = values[i] - limits[i];
        if excess > 0.0 {
            discomfort += weights[i] * excess;
        }
        i += 1;
    }

    #{
        comfort: -discomfort,
        speed: 0.05 * obs.ego_speed,
        crash: if obs.collision { -10.0 } else { 0.0 }
    }
}
