fn reward(obs) {
    let ttc = min(obs.min_ttc, obs.leader_ttc);
    let safety = -exp(-ttc);
    let speed = 1.0 - ((obs.ego_speed - obs.target_speed) / 10.0) ** 2;
    let steer = -0.1 * obs.steering * obs.steering;
    if obs.collision {
        return #{ safety: -25.0, speed: 0.0, steer: 0.0 };
    }
    #{ safety: safety, speed: speed, steer: steer }
}
