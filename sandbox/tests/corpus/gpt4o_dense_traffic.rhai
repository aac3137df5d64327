// Dense traffic: balance progress against keeping safe distances to many vehicles.
fn reward(obs) {
    let density = obs.vehicles_nearby.to_float() / 20.0;
    let gap_front = obs.front_gap.min(100.0) / 100.0;
    let gap_rear = obs.rear_gap.min(100.0) / 100.0;

    let spacing = 0.5 * gap_front + 0.2 * gap_rear;
    let progress = obs.progress_step / 3.0 * (1.0 - 0.5 * density.min(1.0));

    let risk = 0.0;
    if obs.min_ttc < 3.0 {
        risk = -1.0 / (obs.min_ttc + 0.5);
    }

    #{
        spacing: spacing,
        progress: progress,
        risk: risk,
        collision: if obs.collision { -25.0 } else { 0.0 }
    }
}
