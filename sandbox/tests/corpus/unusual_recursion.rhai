// A bounded recursive helper: a polynomial by Horner's rule over a fixed degree.
fn horner(x, n) {
    if n <= 0 { 1.0 } else { 1.0 + x * horner(x, n - 1) }
}

fn reward(obs) {
    let x = clamp(obs.progress_step / 5.0, -1.0, 1.0);
    #{
        progress: 0.2 * horner(x, 4),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
