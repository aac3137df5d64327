fn reward(obs) {
    // progress reward, only positive
    let progress = max(0, obs.progress_step);
    // speed reward
    let speed = obs.ego_speed / 30;
    if speed > 1 {
        speed = 1;
    }
    // penalty
    let penalty = 0;
    if obs.collision { penalty = -10; }
    if obs.off_road { penalty = -10; }
    #{ progress: progress, speed: speed, penalty: penalty }
}
