// Time-to-collision shaping with discrete danger levels.
fn danger_level(ttc) {
    let thresholds = [1.0, 2.0, 4.0];
    let level = 3;
    for i in 0..3 {
        if ttc < thresholds[i] {
            return i;
        }
    }
    level
}

fn reward(obs) {
    let level = danger_level(obs.min_ttc);
    let safety = switch level {
        0 => -2.0,
        1 => -1.0,
        2 => -0.3,
        _ => 0.0
    };
    let speed = clamp(obs.ego_speed / 30.0, 0.0, 1.0);
    #{ safety: safety, speed: 0.5 * speed, crash: if obs.collision { -20.0 } else { 0.0 } }
}
