// Helpers called as methods: `this` is the receiver.
fn squash() { this / (1.0 + this.abs()) }
fn penalty(scale) { -scale * this.abs() }

fn reward(obs) {
    #{
        speed: (obs.ego_speed - obs.target_speed).squash(),
        lane: obs.lane_offset.penalty(0.3),
        heading: obs.heading_error.penalty(0.5),
        crash: if obs.collision { -20.0 } else { 0.0 },
    }
}
