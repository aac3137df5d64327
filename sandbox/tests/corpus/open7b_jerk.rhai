fn reward(obs) {
    let jerk = obs.ego_jerk;
    if jerk < 0 {
        jerk = -jerk;
    }
    let accel = obs.ego_accel;
    if accel < 0 {
        accel = accel * -1;
    }
    let comfort = 0 - jerk * 0.01 - accel * 0.05;
    let speed = obs.ego_speed / 40;
    let collision = 0;
    if obs.collision { collision = -30; }
    return #{ comfort: comfort, speed: speed, collision: collision };
}
