// Reward for speed and distance
fn reward(obs) {
    let count = 0;
    let speed_score = 0.0;
    while count < 5 {
        if obs.ego_speed > count * 8.0 {
            speed_score = speed_score + 0.2;
        }
        count = count + 1;
    }
    let distance_score = 0.0;
    if obs.front_gap > 20.0 {
        distance_score = 1.0;
    }
    debug(speed_score);
    #{ speed: speed_score, distance: distance_score, crash: if obs.collision { -10.0 } else { 0.0 } }
}
