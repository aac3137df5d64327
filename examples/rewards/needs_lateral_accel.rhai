// A reward that wants a variable the registry does not expose yet.
// @var lateral_accel: float [m/s^2] lateral acceleration of the ego, for a comfort term
fn reward(obs) {
    #{
        progress: obs.progress_step / 2.5,
        comfort: -0.05 * abs(obs.lateral_accel),
    }
}
