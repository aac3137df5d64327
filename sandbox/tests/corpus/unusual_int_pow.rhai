// Integer powers and mixed-type arithmetic.
fn reward(obs) {
    let lanes = obs.lane_count;
    let spread = 2 ** lanes;
    let level = obs.lane_index ** 2;
    let share = level.to_float() / spread.to_float();
    let sign = (obs.lane_offset).sign();
    #{
        lane_share: -0.1 * share,
        side: 0.01 * sign,
        speed: 0.5 * min(obs.speed_ratio, 1.0),
    }
}
