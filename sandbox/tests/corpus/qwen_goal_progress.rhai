// Goal-reaching reward: dense progress term plus sparse success / failure.
fn reward(obs) {
    let result = #{};

    // dense: progress along the route, clipped so reversing is punished mildly
    result.progress = clamp(obs.progress_step, -1.0, 2.0) * 0.5;

    // distance-based potential
    let remaining = obs.distance_to_goal / 5000.0;
    result.potential = -0.1 * remaining;

    // sparse events
    let events = #{ success: 0.0, failure: 0.0 };
    if obs.success {
        events.success = 50.0;
    } else if obs.collision || obs.off_road {
        events.failure = -50.0;
    } else if obs.timeout {
        events.failure = -10.0;
    }

    result + events
}
