// Shaping functions selected once, applied to normalised errors.
fn gaussian(x) { exp(-x * x / 2.0) }
fn linear(x) { max(0.0, 1.0 - abs(x)) }

fn reward(obs) {
    let speed_shape = Fn("gaussian");
    let lane_shape = Fn("linear");

    let speed_err = (obs.ego_speed - obs.target_speed) / 5.0;
    let lane_err = obs.lane_offset / 1.5;
    let heading_err = obs.heading_error / 0.5;

    #{
        speed: speed_shape.call(speed_err),
        lane: lane_shape.call(lane_err),
        heading: 0.5 * speed_shape.call(heading_err),
        crash: if obs.collision { -10.0 } else { 0.0 }
    }
}
