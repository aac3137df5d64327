// Passenger comfort: penalise jerk, lateral effort and harsh acceleration.
fn reward(obs) {
    let jerk = obs.ego_jerk.abs();
    let accel = obs.ego_accel.abs();
    let yaw = obs.yaw_rate.abs();

    let jerk_pen = -0.01 * jerk.min(50.0);
    let accel_pen = if accel > 3.0 { -0.2 * (accel - 3.0) } else { 0.0 };
    let yaw_pen = -0.5 * yaw * yaw;

    let speed_bonus = 0.5 * (obs.ego_speed / 30.0).min(1.0);

    #{ jerk: jerk_pen, accel: accel_pen, yaw: yaw_pen, speed: speed_bonus }
}
