// Defensive reward: invalid or terminal states are handled first.
fn reward(obs) {
    if obs.collision || obs.off_road {
        return #{ safety: -50.0, progress: 0.0, comfort: 0.0 };
    }
    if obs.success {
        return #{ safety: 0.0, progress: 25.0, comfort: 0.0 };
    }

    let progress = obs.progress_step;
    if progress < 0.0 {
        progress *= 2.0;        // reversing costs double
    }

    let jerk = abs(obs.ego_jerk);
    let comfort = if jerk > 20.0 { -0.5 } else { -jerk / 40.0 };

    let safety = 0.0;
    if obs.nearest_vehicle_distance < 5.0 {
        safety = -1.0;
    } else if obs.nearest_vehicle_distance < 10.0 {
        safety = -0.25;
    }

    #{ safety: safety, progress: 0.3 * progress, comfort: comfort }
}
