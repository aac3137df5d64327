// Intersection handling: slow down when inside the intersection and keep gaps.
fn reward(obs) {
    let components = #{};
    let speed = obs.ego_speed;

    if obs.in_intersection {
        // Prefer a moderate speed through the junction
        let desired = 0.5 * obs.speed_limit;
        components.speed = -((speed - desired).abs() / 10.0);
        components.caution = if obs.nearest_vehicle_distance < 10.0 { -1.0 } else { 0.1 };
    } else {
        components.speed = (speed / obs.speed_limit.max(1.0)).min(1.0);
        components.caution = 0.0;
    }

    components.collision = if obs.collision { -40.0 } else { 0.0 };
    components.progress = obs.progress_step.max(0.0) * 0.2;
    return components;
}
