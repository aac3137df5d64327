// Switch with ranges and guards on the number of nearby vehicles.
fn reward(obs) {
    let n = obs.vehicles_nearby;
    let density_term = switch n {
        0 => 0.2,
        1..=3 => 0.1,
        4..10 if obs.min_ttc > 3.0 => 0.0,
        4..10 => -0.2,
        _ => -0.5,
    };
    #{
        density: density_term,
        speed: 0.4 * min(obs.speed_ratio, 1.0),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
