// The expert reward of the vanilla-PPO and curriculum-PPO baselines: what a practitioner
// writes by hand for a driving task and does not retune — progress along the route,
// tracking the speed limit, a collision penalty, terminal bonuses. It reads only
// variables every scenario fills, so one script serves overtaking, merging and the
// intersection. Unit cases: expert.cases.toml.

fn reward(obs) {
    let r = obs.speed_ratio;
    let speed = if r <= 1.05 { 0.3 * min(r, 1.0) } else { 0.3 - 2.0 * (r - 1.05) };
    #{
        progress: clamp(obs.progress_step / 2.0, -1.0, 1.0),
        speed: speed,
        collision: if obs.collision || obs.off_road { -10.0 } else { 0.0 },
        terminal: if obs.success { 10.0 } else if obs.timeout { -5.0 } else { 0.0 },
    }
}
