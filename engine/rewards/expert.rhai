// The expert reward of the vanilla-PPO and curriculum-PPO baselines: what a practitioner
// writes by hand for a driving task and does not retune — progress along the route,
// tracking the speed limit, a collision penalty, terminal bonuses. It reads only
// variables every scenario fills, so one script serves overtaking, merging and the
// intersection. Unit cases: expert.cases.toml; `ogr reward audit` checks the order.
//
// Its scales order the outcomes whatever the route's length or the step limit: progress
// pays 10 over the whole route and the speed credit at most 0.01 a step (4 over a 40 s
// timeout), so a success returns about +21 to +23, a timeout at most about +9 (less the
// further it stopped from the goal), stopping about -5, and a collision at most -26:
// crashing never pays, and waiting pays less than arriving.

fn reward(obs) {
    let r = obs.speed_ratio;
    let speed = if r <= 1.05 { 0.01 * min(r, 1.0) } else { 0.01 - 0.2 * (r - 1.05) };
    #{
        progress: 10.0 * clamp(obs.progress_step / max(obs.route_length, 1.0), -0.05, 0.05),
        speed: speed,
        collision: if obs.collision || obs.off_road { -40.0 } else { 0.0 },
        terminal: if obs.success { 10.0 } else if obs.timeout { -5.0 } else { 0.0 },
    }
}
