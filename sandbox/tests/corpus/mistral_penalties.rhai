// Sum of penalties, skipping the ones that do not apply.
fn reward(obs) {
    let checks = [obs.collision, obs.off_road, obs.timeout, obs.lane_change];
    let costs = [-20.0, -15.0, -5.0, -0.2];
    let penalty = 0.0;
    for (hit, k) in checks {
        if !hit { continue; }
        penalty += costs[k];
    }
    #{ penalty: penalty, progress: 0.2 * obs.progress_step, success: if obs.success { 20.0 } else { 0.0 } }
}
