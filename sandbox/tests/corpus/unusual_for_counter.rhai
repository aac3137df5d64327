// A for loop with an index over an array literal of thresholds.
fn reward(obs) {
    let thresholds = [5.0, 10.0, 20.0, 40.0];
    let score = 0.0;
    for (t, i) in thresholds {
        if obs.front_gap > t {
            score += 0.1 * (i + 1);
        }
    }
    #{ gap: score, crash: if obs.collision { -20.0 } else { 0.0 } }
}
