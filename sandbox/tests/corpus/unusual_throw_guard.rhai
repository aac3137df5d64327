// A guard that throws on an impossible observation.
fn reward(obs) {
    if obs.route_length < 0.0 {
        throw "negative route length";
    }
    let frac = obs.progress / max(obs.route_length, 1.0);
    #{ progress: frac, crash: if obs.collision { -20.0 } else { 0.0 } }
}
