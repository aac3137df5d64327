//! The MPC's accuracy-versus-time table (`cargo bench -p ogr-sim --bench mpc`).
//!
//! Closed-loop problems — the state, the applied input and the reference of every step —
//! are recorded from lane-keeping-rule episodes in dense traffic of each scenario
//! ([`ProblemSet::record`], deterministic for its seeds; [`ProblemSet::to_text`] writes
//! them for other solvers, e.g. `scripts/mpc_casadi.py`). [`replay`] solves one episode's
//! problems in order with a controller setting, so its warm start follows its own
//! solutions as in closed loop, and scores each plan by what the MPC minimises: the
//! nonlinear predicted cost of the plan, and how far the plan breaks the input limits.
//! [`closed_loop`] drives the same episodes with a setting and reports their outcomes.

use super::summary;
use crate::action::Action;
use crate::clock::thread_cpu_seconds;
use crate::env::{lane_keeping_driver, Env, EnvConfig};
use crate::error::SimError;
use crate::geometry::wrap_angle;
use crate::mpc::{Mpc, MpcConfig};
use crate::observation::OBS_LEN;
use crate::scenario::{Density, Scenario, Task};
use crate::vehicle::{BicycleLimits, BicycleState};
use crate::world::Outcome;
use std::fmt;

/// One MPC call of a recorded episode.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    /// Ego state (x, y, ψ, v) at the call.
    pub x0: [f64; 4],
    /// The input applied on the previous step (acceleration, steering).
    pub u_prev: [f64; 2],
    /// Reference states (x, y, ψ, v) for stages 1..=N.
    pub reference: Vec<[f64; 4]>,
}

/// The problems of one episode, in order.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedEpisode {
    /// Scenario.
    pub scenario: Scenario,
    /// Task.
    pub task: Task,
    /// Reset seed.
    pub seed: u64,
    /// One problem per step.
    pub problems: Vec<Problem>,
}

/// Recorded closed-loop problems and the controller they were posed for.
#[derive(Debug, Clone, PartialEq)]
pub struct ProblemSet {
    /// The recording controller: its horizon, step, weights and limits define the
    /// problems (its solver settings are not part of them).
    pub mpc: MpcConfig,
    /// The episodes.
    pub episodes: Vec<RecordedEpisode>,
}

/// The dense-traffic tasks of a scenario: high density, every second-level value.
pub fn dense_tasks(sc: Scenario) -> Vec<Task> {
    sc.tasks()
        .into_iter()
        .filter(|t| t.density == Density::High)
        .collect()
}

const HEADER: &str = "# ogr-sim MPC problems v1";

impl ProblemSet {
    /// Drives every dense-traffic task of every scenario for `seeds` seeds (0, 1, …) with
    /// the lane-keeping rule and the default environment, recording each MPC call.
    pub fn record(seeds: u64) -> Result<ProblemSet, SimError> {
        let cfg = EnvConfig::default();
        let mut episodes = Vec::new();
        let mut obs = vec![0.0f32; OBS_LEN];
        for sc in Scenario::ALL {
            let mut env = Env::new(sc, cfg.clone())?;
            for task in dense_tasks(sc) {
                for seed in 0..seeds {
                    let mut problems = Vec::new();
                    drive(&mut env, task, seed, &mut obs, |env, before| {
                        problems.push(Problem {
                            x0: before.0,
                            u_prev: before.1,
                            reference: env.reference().to_vec(),
                        })
                    })?;
                    episodes.push(RecordedEpisode {
                        scenario: sc,
                        task,
                        seed,
                        problems,
                    });
                }
            }
        }
        Ok(ProblemSet {
            mpc: cfg.mpc,
            episodes,
        })
    }

    /// `cfg`'s solver settings posed on this set's horizon, step, weights and limits.
    pub fn posed(&self, cfg: &MpcConfig) -> MpcConfig {
        let m = &self.mpc;
        MpcConfig {
            horizon: m.horizon,
            dt: m.dt,
            q: m.q,
            terminal_factor: m.terminal_factor,
            r: m.r,
            s: m.s,
            limits: m.limits,
            ..cfg.clone()
        }
    }

    /// Number of problems.
    pub fn len(&self) -> usize {
        self.episodes.iter().map(|e| e.problems.len()).sum()
    }

    /// True without problems.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Plain text: the header, `horizon N dt DT`, `cost q_x q_y q_ψ q_v terminal r_a r_δ
    /// s_a s_δ`, `limits wheelbase a_min a_max δ_max jerk_max δ_rate_max`, then one problem
    /// per line (x y ψ v a_prev δ_prev, then N × (x y ψ v)) under `episode SCENARIO TASK
    /// SEED COUNT` lines; numbers in Rust's shortest exact form.
    pub fn to_text(&self) -> String {
        let (m, l) = (&self.mpc, &self.mpc.limits);
        let mut s = format!(
            "{HEADER}\nhorizon {} dt {}\ncost {} {} {} {} {} {} {} {} {}\nlimits {} {} {} {} {} {}\n",
            m.horizon,
            m.dt,
            m.q[0],
            m.q[1],
            m.q[2],
            m.q[3],
            m.terminal_factor,
            m.r[0],
            m.r[1],
            m.s[0],
            m.s[1],
            l.wheelbase,
            l.accel_min,
            l.accel_max,
            l.steer_max,
            l.jerk_max,
            l.steer_rate_max
        );
        for e in &self.episodes {
            s.push_str(&format!(
                "episode {} {} {} {}\n",
                e.scenario.name(),
                e.task,
                e.seed,
                e.problems.len()
            ));
            for p in &e.problems {
                let mut nums: Vec<String> = p.x0.iter().map(f64::to_string).collect();
                nums.extend(p.u_prev.iter().map(f64::to_string));
                for r in &p.reference {
                    nums.extend(r.iter().map(f64::to_string));
                }
                s.push_str(&nums.join(" "));
                s.push('\n');
            }
        }
        s
    }

    /// Parses [`ProblemSet::to_text`]'s format; errors name the line.
    pub fn from_text(text: &str) -> Result<ProblemSet, SimError> {
        let bad = |line: usize, reason: String| SimError::ProblemFile { line, reason };
        let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
        match lines.next() {
            Some((_, h)) if h.trim() == HEADER => {}
            _ => return Err(bad(1, format!("expected the header `{HEADER}`"))),
        }
        let (ln, l) = lines
            .next()
            .ok_or_else(|| bad(2, "missing `horizon N dt DT`".into()))?;
        let f: Vec<&str> = l.split_whitespace().collect();
        let (horizon, dt) = match f.as_slice() {
            ["horizon", n, "dt", dt] => (
                n.parse::<usize>()
                    .map_err(|e| bad(ln, format!("horizon `{n}`: {e}")))?,
                dt.parse::<f64>()
                    .map_err(|e| bad(ln, format!("dt `{dt}`: {e}")))?,
            ),
            _ => return Err(bad(ln, "expected `horizon N dt DT`".into())),
        };
        if horizon == 0 {
            return Err(bad(ln, "horizon must be at least 1".into()));
        }
        let end = text.lines().count() + 1;
        let mut numbers = |key: &str, count: usize| -> Result<Vec<f64>, SimError> {
            let (ln, l) = lines
                .next()
                .ok_or_else(|| bad(end, format!("missing the `{key}` line")))?;
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.first() != Some(&key) || f.len() != count + 1 {
                return Err(bad(ln, format!("expected `{key}` and {count} numbers")));
            }
            f[1..]
                .iter()
                .map(|t| match t.parse::<f64>() {
                    Ok(x) if x.is_finite() => Ok(x),
                    _ => Err(bad(ln, format!("`{t}` is not a finite number"))),
                })
                .collect()
        };
        let c = numbers("cost", 9)?;
        let lm = numbers("limits", 6)?;
        let limits = BicycleLimits {
            wheelbase: lm[0],
            accel_min: lm[1],
            accel_max: lm[2],
            steer_max: lm[3],
            jerk_max: lm[4],
            steer_rate_max: lm[5],
            ..BicycleLimits::default()
        };
        let width = 6 + 4 * horizon;
        let mut episodes: Vec<RecordedEpisode> = Vec::new();
        let mut expected = 0usize;
        for (ln, l) in lines {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.first() == Some(&"episode") {
                if let Some(e) = episodes.last() {
                    if e.problems.len() != expected {
                        return Err(bad(
                            ln,
                            format!(
                                "previous episode has {} of {expected} problems",
                                e.problems.len()
                            ),
                        ));
                    }
                }
                let [_, sc, task, seed, count] = f.as_slice() else {
                    return Err(bad(
                        ln,
                        "expected `episode SCENARIO TASK SEED COUNT`".into(),
                    ));
                };
                let scenario: Scenario = sc.parse().map_err(|e| bad(ln, format!("{e}")))?;
                let task: Task = task.parse().map_err(|e| bad(ln, format!("{e}")))?;
                scenario
                    .check_task(&task)
                    .map_err(|e| bad(ln, format!("{e}")))?;
                let seed = seed
                    .parse()
                    .map_err(|e| bad(ln, format!("seed `{seed}`: {e}")))?;
                expected = count
                    .parse()
                    .map_err(|e| bad(ln, format!("count `{count}`: {e}")))?;
                episodes.push(RecordedEpisode {
                    scenario,
                    task,
                    seed,
                    problems: Vec::with_capacity(expected),
                });
                continue;
            }
            let Some(ep) = episodes.last_mut() else {
                return Err(bad(ln, "a problem before the first `episode` line".into()));
            };
            if f.len() != width {
                return Err(bad(ln, format!("{} numbers, expected {width}", f.len())));
            }
            let mut v = Vec::with_capacity(width);
            for (k, tok) in f.iter().enumerate() {
                let x: f64 = tok
                    .parse()
                    .map_err(|e| bad(ln, format!("number {} `{tok}`: {e}", k + 1)))?;
                if !x.is_finite() {
                    return Err(bad(ln, format!("number {} `{tok}` is not finite", k + 1)));
                }
                v.push(x);
            }
            ep.problems.push(Problem {
                x0: [v[0], v[1], v[2], v[3]],
                u_prev: [v[4], v[5]],
                reference: v[6..].chunks(4).map(|c| [c[0], c[1], c[2], c[3]]).collect(),
            });
        }
        if let Some(e) = episodes.last() {
            if e.problems.len() != expected {
                return Err(bad(
                    text.lines().count(),
                    format!(
                        "last episode has {} of {expected} problems",
                        e.problems.len()
                    ),
                ));
            }
        }
        Ok(ProblemSet {
            mpc: MpcConfig {
                horizon,
                dt,
                q: [c[0], c[1], c[2], c[3]],
                terminal_factor: c[4],
                r: [c[5], c[6]],
                s: [c[7], c[8]],
                limits,
                ..MpcConfig::default()
            },
            episodes,
        })
    }
}

/// Runs one lane-keeping episode; `each` sees the env after every step and the ego state
/// and input from before it.
fn drive(
    env: &mut Env,
    task: Task,
    seed: u64,
    obs: &mut [f32],
    mut each: impl FnMut(&Env, ([f64; 4], [f64; 2])),
) -> Result<Option<Outcome>, SimError> {
    let mut sig = env.reset(seed, task, obs)?;
    loop {
        let before = env
            .world()
            .map(|w| ([w.ego.x, w.ego.y, w.ego.psi, w.ego.v], w.ego_input))
            .unwrap_or_default();
        let a: Action = lane_keeping_driver(&sig);
        let st = env.step(a, obs)?;
        each(env, before);
        sig = st.signals;
        if st.outcome.is_some() {
            return Ok(st.outcome);
        }
    }
}

/// What a plan costs and how far it breaks the limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanScore {
    /// ½ Σ (eᵀQe + uᵀRu + ΔuᵀSΔu) along the nonlinear rollout of the plan.
    pub cost: f64,
    /// Largest limit violation as a fraction of the per-step rate limit of that input
    /// (boxes and rates, every stage; 0 when the plan is within its limits).
    pub violation: f64,
}

/// Scores `plan` (one input per stage) from `x0` after `u_prev` against `reference`,
/// with `cfg`'s weights and limits: the objective the MPC's QP approximates.
pub fn score_plan(
    cfg: &MpcConfig,
    x0: [f64; 4],
    u_prev: [f64; 2],
    reference: &[[f64; 4]],
    plan: &[[f64; 2]],
) -> PlanScore {
    let lim = cfg.limits;
    let rate = [lim.jerk_max * cfg.dt, lim.steer_rate_max * cfg.dt];
    let (lo, hi) = (
        [lim.accel_min, -lim.steer_max],
        [lim.accel_max, lim.steer_max],
    );
    let mut x = BicycleState {
        x: x0[0],
        y: x0[1],
        psi: x0[2],
        v: x0[3],
    };
    let (mut cost, mut violation) = (0.0, 0.0f64);
    let mut prev = u_prev;
    let n = plan.len();
    for (k, u) in plan.iter().enumerate() {
        // The MPC's prediction model: explicit Euler without the speed clamp.
        let (s, c) = x.psi.sin_cos();
        x = BicycleState {
            x: x.x + cfg.dt * x.v * c,
            y: x.y + cfg.dt * x.v * s,
            psi: x.psi + cfg.dt * x.v * u[1].tan() / lim.wheelbase,
            v: x.v + cfg.dt * u[0],
        };
        let r = reference[k.min(reference.len() - 1)];
        let f = if k + 1 == n { cfg.terminal_factor } else { 1.0 };
        let e = [x.x - r[0], x.y - r[1], wrap_angle(x.psi - r[2]), x.v - r[3]];
        for (q, e) in cfg.q.iter().zip(e) {
            cost += q * f * e * e;
        }
        for ch in 0..2 {
            let du = u[ch] - prev[ch];
            cost += cfg.r[ch] * u[ch] * u[ch] + cfg.s[ch] * du * du;
            let over = (du.abs() - rate[ch])
                .max(u[ch] - hi[ch])
                .max(lo[ch] - u[ch]);
            violation = violation.max(over / rate[ch]);
        }
        prev = *u;
    }
    PlanScore {
        cost: 0.5 * cost,
        violation: violation.max(0.0),
    }
}

/// One setting's run over a problem set.
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// Thread CPU time per solve (s).
    pub cpu_s: Vec<f64>,
    /// The score of each plan, in problem order.
    pub scores: Vec<PlanScore>,
    /// QP iterations per solve.
    pub iterations: Vec<u32>,
    /// Failed solves (fallback command).
    pub failures: u64,
    /// Active-set solves finished by clarabel.
    pub qp_fallbacks: u64,
    /// Summed wall time of the condensing steps and of the QP (s).
    pub condense_s: f64,
    /// See `condense_s`.
    pub qp_s: f64,
}

/// Solves every problem of `set` in order with `cfg`'s solver settings (posed with the
/// set's horizon, weights and limits), a fresh warm start per episode.
pub fn replay(set: &ProblemSet, cfg: &MpcConfig) -> Result<Replay, SimError> {
    let cfg = set.posed(cfg);
    let mut mpc = Mpc::new(cfg.clone())?;
    let mut out = Replay {
        cpu_s: Vec::with_capacity(set.len()),
        scores: Vec::with_capacity(set.len()),
        iterations: Vec::with_capacity(set.len()),
        failures: 0,
        qp_fallbacks: 0,
        condense_s: 0.0,
        qp_s: 0.0,
    };
    for e in &set.episodes {
        mpc.reset();
        for p in &e.problems {
            let x = BicycleState {
                x: p.x0[0],
                y: p.x0[1],
                psi: p.x0[2],
                v: p.x0[3],
            };
            let c0 = thread_cpu_seconds();
            let cmd = mpc.solve(&x, p.u_prev, &p.reference);
            out.cpu_s.push(thread_cpu_seconds() - c0);
            out.iterations.push(cmd.iterations);
            out.scores.push(score_plan(
                &cfg,
                p.x0,
                p.u_prev,
                &p.reference,
                mpc.planned_inputs(),
            ));
        }
    }
    let st = mpc.stats();
    out.failures = st.failures;
    out.qp_fallbacks = st.qp_fallbacks;
    out.condense_s = st.condense_s;
    out.qp_s = st.qp_s;
    Ok(out)
}

/// A named controller setting.
#[derive(Debug, Clone, PartialEq)]
pub struct Setting {
    /// Short name for the table.
    pub name: String,
    /// The controller.
    pub mpc: MpcConfig,
}

/// One row of the accuracy-versus-time table.
#[derive(Debug, Clone, PartialEq)]
pub struct TableRow {
    /// Setting name.
    pub name: String,
    /// Control moves.
    pub moves: usize,
    /// Solves.
    pub solves: usize,
    /// Failed solves (fallback command).
    pub failures: u64,
    /// Active-set solves finished by clarabel.
    pub qp_fallbacks: u64,
    /// Average and largest QP iterations.
    pub iterations: (f64, u32),
    /// CPU time per solve (µs): average, p50, p99, max.
    pub cpu_us: (f64, f64, f64, f64),
    /// Average wall time of condensing and of the QP per solve (µs).
    pub split_us: (f64, f64),
    /// Mean plan cost.
    pub mean_cost: f64,
    /// Plan cost above the reference setting's on the same problem, relative: mean, p99
    /// and max of (J − J_ref) / J_ref (negative: cheaper than the reference).
    pub excess: (f64, f64, f64),
    /// Largest plan violation (fraction of a per-step rate limit) and the share of plans
    /// with one above 1e-6.
    pub violation: (f64, f64),
}

/// Replays `set` with every setting and scores it against `reference` (same moves).
pub fn table(
    set: &ProblemSet,
    settings: &[Setting],
    reference: &Replay,
) -> Result<Vec<TableRow>, SimError> {
    let mut rows = Vec::new();
    for s in settings {
        let r = replay(set, &s.mpc)?;
        rows.push(table_row(s, &r, reference));
    }
    Ok(rows)
}

/// Scores one replay against the reference replay of the same problems.
pub fn table_row(s: &Setting, r: &Replay, reference: &Replay) -> TableRow {
    let n = r.scores.len().max(1) as f64;
    let excess: Vec<f64> = r
        .scores
        .iter()
        .zip(&reference.scores)
        .map(|(a, b)| (a.cost - b.cost) / b.cost.max(1e-9))
        .collect();
    let (ex_avg, _, ex_p99, ex_max) = summary(&excess);
    let viol_max = r.scores.iter().fold(0.0f64, |m, s| m.max(s.violation));
    let viol_share = r.scores.iter().filter(|s| s.violation > 1e-6).count() as f64 / n;
    let (a, p50, p99, mx) = summary(&r.cpu_s);
    let it_avg = r.iterations.iter().map(|&i| i as f64).sum::<f64>() / n;
    let it_max = r.iterations.iter().copied().max().unwrap_or(0);
    TableRow {
        name: s.name.clone(),
        moves: s.mpc.control_moves,
        solves: r.scores.len(),
        failures: r.failures,
        qp_fallbacks: r.qp_fallbacks,
        iterations: (it_avg, it_max),
        cpu_us: (a * 1e6, p50 * 1e6, p99 * 1e6, mx * 1e6),
        split_us: (r.condense_s / n * 1e6, r.qp_s / n * 1e6),
        mean_cost: r.scores.iter().map(|s| s.cost).sum::<f64>() / n,
        excess: (ex_avg, ex_p99, ex_max),
        violation: (viol_max, viol_share),
    }
}

/// The table as markdown.
pub struct Table<'a>(pub &'a [TableRow]);

impl fmt::Display for Table<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| setting | moves | solves | fail / QP fallback | iters avg / max | CPU µs avg / p50 / p99 / max | condense / QP µs | mean cost | cost excess mean / p99 / max | violation max / share |"
        )?;
        writeln!(f, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for r in self.0 {
            writeln!(
                f,
                "| {} | {} | {} | {} / {} | {:.1} / {} | {:.1} / {:.1} / {:.1} / {:.1} | {:.1} / {:.1} | {:.6} | {:+.1e} / {:+.1e} / {:+.1e} | {:.1e} / {:.2}% |",
                r.name,
                r.moves,
                r.solves,
                r.failures,
                r.qp_fallbacks,
                r.iterations.0,
                r.iterations.1,
                r.cpu_us.0,
                r.cpu_us.1,
                r.cpu_us.2,
                r.cpu_us.3,
                r.split_us.0,
                r.split_us.1,
                r.mean_cost,
                r.excess.0,
                r.excess.1,
                r.excess.2,
                r.violation.0,
                100.0 * r.violation.1
            )?;
        }
        Ok(())
    }
}

/// Outcomes and tracking of lane-keeping episodes driven with one setting.
#[derive(Debug, Clone, PartialEq)]
pub struct ClosedLoopRow {
    /// Setting name.
    pub name: String,
    /// Scenario.
    pub scenario: Scenario,
    /// Episodes.
    pub episodes: usize,
    /// Successes, collisions, off-road, timeouts.
    pub outcomes: [usize; 4],
    /// Steps driven.
    pub steps: usize,
    /// Mean distance (m) from the ego after each step to the reference's first stage.
    pub position_error: f64,
    /// Mean |v − v_ref| (m/s) at the first stage.
    pub speed_error: f64,
    /// Average MPC wall time per step (µs).
    pub mpc_us: f64,
    /// MPC failures.
    pub failures: u64,
    /// FNV-1a hash of every ego state and input bit: equal hashes, identical episodes.
    pub fingerprint: u64,
}

/// Drives every dense-traffic task of `sc` for `seeds` seeds with the lane-keeping rule
/// under `setting`.
pub fn closed_loop(setting: &Setting, sc: Scenario, seeds: u64) -> Result<ClosedLoopRow, SimError> {
    let cfg = EnvConfig {
        mpc: setting.mpc.clone(),
        ..EnvConfig::default()
    };
    let mut env = Env::new(sc, cfg)?;
    let mut obs = vec![0.0f32; OBS_LEN];
    let mut row = ClosedLoopRow {
        name: setting.name.clone(),
        scenario: sc,
        episodes: 0,
        outcomes: [0; 4],
        steps: 0,
        position_error: 0.0,
        speed_error: 0.0,
        mpc_us: 0.0,
        failures: 0,
        fingerprint: 0xcbf2_9ce4_8422_2325,
    };
    let mut mpc_s = 0.0;
    for task in dense_tasks(sc) {
        for seed in 0..seeds {
            let mut hash = row.fingerprint;
            let (mut pos, mut spd) = (0.0, 0.0);
            let outcome = drive(&mut env, task, seed, &mut obs, |env, _| {
                let (Some(w), Some(r)) = (env.world(), env.reference().first()) else {
                    return;
                };
                pos += (w.ego.x - r[0]).hypot(w.ego.y - r[1]);
                spd += (w.ego.v - r[3]).abs();
                for v in [
                    w.ego.x,
                    w.ego.y,
                    w.ego.psi,
                    w.ego.v,
                    w.ego_input[0],
                    w.ego_input[1],
                ] {
                    for b in v.to_bits().to_le_bytes() {
                        hash = (hash ^ b as u64).wrapping_mul(0x0100_0000_01b3);
                    }
                }
            })?;
            row.fingerprint = hash;
            row.position_error += pos;
            row.speed_error += spd;
            let st = env.stats();
            row.steps += st.steps;
            row.failures += st.mpc_failures;
            mpc_s += env.mpc_stats().total_solve_s;
            row.episodes += 1;
            let slot = match outcome {
                Some(Outcome::Success) => 0,
                Some(Outcome::Collision) => 1,
                Some(Outcome::OffRoad) => 2,
                _ => 3,
            };
            row.outcomes[slot] += 1;
        }
    }
    let steps = row.steps.max(1) as f64;
    row.position_error /= steps;
    row.speed_error /= steps;
    row.mpc_us = mpc_s / steps * 1e6;
    Ok(row)
}

/// Closed-loop rows as markdown.
pub struct ClosedLoopTable<'a>(pub &'a [ClosedLoopRow]);

impl fmt::Display for ClosedLoopTable<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "| setting | scenario | episodes | success / collision / off-road / timeout | steps | position error m | speed error m/s | MPC µs/step | failures | fingerprint |"
        )?;
        writeln!(f, "|---|---|---:|---:|---:|---:|---:|---:|---:|---|")?;
        for r in self.0 {
            let [s, c, o, t] = r.outcomes;
            writeln!(
                f,
                "| {} | {} | {} | {s} / {c} / {o} / {t} | {} | {:.4} | {:.4} | {:.1} | {} | {:016x} |",
                r.name,
                r.scenario.name(),
                r.episodes,
                r.steps,
                r.position_error,
                r.speed_error,
                r.mpc_us,
                r.failures,
                r.fingerprint
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn problem_files_round_trip_exactly_and_reject_bad_lines() {
        let set = ProblemSet {
            mpc: MpcConfig {
                horizon: 2,
                s: [0.2, 1.0 / 3.0],
                ..MpcConfig::default()
            },
            episodes: vec![RecordedEpisode {
                scenario: Scenario::Merging,
                task: "high/mode2".parse().expect("task"),
                seed: 3,
                problems: vec![Problem {
                    x0: [1.0 / 3.0, -2.5e-17, 0.1, 7.0],
                    u_prev: [0.3, -0.01],
                    reference: vec![[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0 + 1e-12]],
                }],
            }],
        };
        let text = set.to_text();
        assert_eq!(ProblemSet::from_text(&text).expect("parse"), set);
        let short = text.replace(" 8.000000000001", "");
        let err = ProblemSet::from_text(&short).unwrap_err();
        assert!(
            matches!(&err, SimError::ProblemFile { line: 6, reason } if reason.contains("13 numbers")),
            "{err}"
        );
        let nan = text.replace("0.3 ", "NaN ");
        assert!(matches!(
            ProblemSet::from_text(&nan),
            Err(SimError::ProblemFile { line: 6, .. })
        ));
        let no_limits: String = text
            .lines()
            .filter(|l| !l.starts_with("limits"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert!(matches!(
            ProblemSet::from_text(&no_limits),
            Err(SimError::ProblemFile { line: 4, .. })
        ));
        let wrong_task = text.replace("high/mode2", "high/left");
        assert!(matches!(
            ProblemSet::from_text(&wrong_task),
            Err(SimError::ProblemFile { line: 5, .. })
        ));
        assert!(matches!(
            ProblemSet::from_text("hello"),
            Err(SimError::ProblemFile { line: 1, .. })
        ));
    }

    #[test]
    fn scores_count_cost_and_violations() {
        let cfg = MpcConfig::default();
        let x0 = [0.0, 0.0, 0.0, 10.0];
        let reference: Vec<[f64; 4]> = (1..=3).map(|k| [k as f64, 0.0, 0.0, 10.0]).collect();
        let plan = [[0.0, 0.0]; 3];
        let s = score_plan(&cfg, x0, [0.0, 0.0], &reference, &plan);
        assert_eq!(s.violation, 0.0);
        assert!(
            s.cost == 0.0,
            "on the reference with zero input: {}",
            s.cost
        );
        // A steering jump of twice the per-step rate limit.
        let rate = cfg.limits.steer_rate_max * cfg.dt;
        let plan = [[0.0, 2.0 * rate], [0.0, 2.0 * rate], [0.0, 2.0 * rate]];
        let s = score_plan(&cfg, x0, [0.0, 0.0], &reference, &plan);
        assert!((s.violation - 1.0).abs() < 1e-12, "{}", s.violation);
        assert!(s.cost > 0.0);
    }
}
