// Goal-reaching reward: progress towards the goal with a completion bonus.
fn reward(obs) {
    let result = #{ progress: 0.0, goal: 0.0, safety: 0.0, efficiency: 0.0 };

    if obs.success {
        result.goal = 20.0;
        return result;
    }
    if obs.collision || obs.off_road {
        result.safety = -20.0;
        return result;
    }
    if obs.timeout {
        result.goal = -5.0;
    }

    result.progress = obs.progress_ratio * 0.1 + obs.progress_step * 0.05;
    result.efficiency = -0.001 * obs.distance_to_goal / obs.route_length.max(1.0);
    result
}
