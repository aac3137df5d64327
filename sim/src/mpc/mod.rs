//! Model predictive control of the ego: a condensed linear time-varying MPC.
//!
//! The kinematic bicycle is linearised along the nominal trajectory obtained by rolling
//! out the previous solution shifted by one step (the warm start), the predicted states
//! are eliminated (X = X̄ + Γ δU), and the QP over the 2m move corrections δU is
//!
//! ```text
//! minimise  ½ δUᵀ H δU + qᵀ δU
//! subject to u_min ≤ ū + δU ≤ u_max,   |Δu| ≤ rate_max · dt   (Δu_0 from the applied input)
//! ```
//!
//! with H = ΓᵀQΓ + R + DᵀSD. A solve runs in numbered steps: (1) nominal inputs,
//! (2) linearisation, (3) prediction matrix, (4) cost, (5) bounds — these four in the
//! module `condense` —, (6) the QP ([`QpMethod`]: a dense dual active-set method, or
//! clarabel's interior point with the clarabel solver built once and then only updated),
//! (7) the plan and the command; with [`MpcConfig::sqp_iterations`] > 1, steps 2–7
//! repeat around the new plan.
//! Every buffer is allocated when the controller is built. A failed solve yields a safe
//! command (brake, hold steering) and is counted; it never panics.

mod active_set;
mod clarabel_qp;
mod condense;
mod qp;

use crate::clock::Stopwatch;
use crate::error::SimError;
use crate::vehicle::{BicycleLimits, BicycleState};
use active_set::DualActiveSet;
use clarabel_qp::ClarabelQp;
use condense::Condenser;
use qp::{ConstraintRows, DenseQp};
use std::time::Instant;

/// Largest QP correction at which further SQP rounds stop.
const SQP_STEP_TOL: f64 = 1e-9;

/// Which method solves the condensed QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpMethod {
    /// A dense dual active-set method (Goldfarb–Idnani): exact to rounding error; a step
    /// it cannot finish (iteration cap, degeneracy) is solved by clarabel instead.
    ActiveSet,
    /// clarabel's interior-point method at tolerance [`MpcConfig::tol`].
    Clarabel,
}

impl QpMethod {
    /// The name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            QpMethod::ActiveSet => "active-set",
            QpMethod::Clarabel => "clarabel",
        }
    }
}

/// MPC settings.
#[derive(Debug, Clone, PartialEq)]
pub struct MpcConfig {
    /// Horizon length N (steps).
    pub horizon: usize,
    /// Number of control moves over the horizon (move blocking: each move holds the
    /// inputs for `horizon / control_moves` steps); `horizon` means no blocking.
    pub control_moves: usize,
    /// Step length (s).
    pub dt: f64,
    /// State weights for (x, y, ψ, v).
    pub q: [f64; 4],
    /// Multiplier of `q` at the last stage.
    pub terminal_factor: f64,
    /// Input weights for (acceleration, steering).
    pub r: [f64; 2],
    /// Input-rate weights for (Δacceleration, Δsteering) per step.
    pub s: [f64; 2],
    /// Vehicle limits (input boxes and rates).
    pub limits: BicycleLimits,
    /// Braking (m/s^2, negative) of the fallback command.
    pub fallback_brake: f64,
    /// The QP method.
    pub qp: QpMethod,
    /// Linearise-and-solve rounds per step: 1 is the real-time iteration (one QP per
    /// step, warm-started by the shifted plan); more iterate a Gauss–Newton SQP toward the
    /// nonlinear optimum, stopping early once no correction exceeds 1e-9.
    pub sqp_iterations: u32,
    /// The active-set method's cap on constraint additions plus drops per solve.
    pub active_set_max_iter: u32,
    /// clarabel's interior-point iteration limit.
    pub max_iter: u32,
    /// clarabel's relative/absolute gap and feasibility tolerance.
    pub tol: f64,
    /// clarabel's iterative refinement of KKT solves.
    pub iterative_refinement: bool,
    /// clarabel's Ruiz equilibration (computed once, on the first problem).
    pub equilibrate: bool,
}

impl Default for MpcConfig {
    fn default() -> Self {
        MpcConfig {
            horizon: 20,
            control_moves: 10,
            dt: 0.1,
            q: [1.0, 1.0, 4.0, 0.6],
            terminal_factor: 3.0,
            r: [0.02, 0.5],
            s: [0.2, 20.0],
            limits: BicycleLimits::default(),
            fallback_brake: -4.0,
            qp: QpMethod::ActiveSet,
            sqp_iterations: 1,
            active_set_max_iter: 200,
            max_iter: 40,
            tol: 1e-4,
            iterative_refinement: false,
            equilibrate: false,
        }
    }
}

/// The result of one MPC call.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpcCommand {
    /// Acceleration to apply (m/s^2).
    pub accel: f64,
    /// Steering angle to apply (rad).
    pub steer: f64,
    /// False when the solver failed and the fallback was used.
    pub ok: bool,
    /// QP iterations (interior-point iterations, or active-set additions plus drops),
    /// summed over the SQP rounds.
    pub iterations: u32,
}

/// Counters over the MPC's lifetime (or since [`Mpc::reset_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MpcStats {
    /// Solves attempted.
    pub solves: u64,
    /// Solves that failed (fallback command used).
    pub failures: u64,
    /// Active-set solves that clarabel finished instead (counted in `solves` once).
    pub qp_fallbacks: u64,
    /// QP iterations summed over all solves.
    pub iterations: u64,
    /// Most QP iterations of one solve.
    pub max_iterations: u32,
    /// Wall time of the last solve (s); timing only, never fed back into the dynamics.
    pub last_solve_s: f64,
    /// Summed wall time of all solves (s).
    pub total_solve_s: f64,
    /// Longest solve (s).
    pub max_solve_s: f64,
    /// Thread CPU time of the last solve (s; 0 where the platform has no thread clock).
    pub last_solve_cpu_s: f64,
    /// Summed wall time of steps 1–5 (nominal inputs, linearisation, condensing) (s).
    pub condense_s: f64,
    /// Summed wall time of step 6, the QP (s).
    pub qp_s: f64,
}

/// The MPC controller; keep one per environment and call [`Mpc::solve`] every step.
pub struct Mpc {
    cfg: MpcConfig,
    condenser: Condenser,
    qp: DenseQp,
    rows: ConstraintRows,
    active_set: DualActiveSet,
    /// Built on first use (at once for [`QpMethod::Clarabel`]).
    clarabel: Option<ClarabelQp>,
    /// The QP's solution δU.
    delta: Vec<f64>,
    u_nom: Vec<[f64; 2]>,
    have_warm: bool,
    stats: MpcStats,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("cfg", &self.cfg)
            .field("stats", &self.stats)
            .finish()
    }
}

/// Why a QP backend gave no solution (the MPC then tries clarabel, then the fallback).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum QpFailure {
    /// The solver could not be set up for the problem.
    Setup,
    /// The solver stopped without a solution (clarabel's status).
    NotSolved,
    /// The solution had non-finite entries.
    NonFinite,
    /// The Hessian was not positive definite.
    NotConvex,
    /// The active-set method reached its iteration cap.
    IterationLimit,
    /// The active-set method found a numerically dependent constraint.
    Degenerate,
    /// The constraints admit no solution.
    Infeasible,
}

impl Mpc {
    /// Creates the controller, checking the configuration, and warms it on a typical
    /// problem so that the first control step does not pay for the solver's setup.
    pub fn new(cfg: MpcConfig) -> Result<Mpc, SimError> {
        if cfg.horizon == 0 || cfg.horizon > 200 {
            return Err(SimError::Config {
                field: "horizon",
                value: cfg.horizon.to_string(),
                reason: "must be in 1..=200".into(),
            });
        }
        if !(cfg.dt > 0.0 && cfg.dt <= 1.0) {
            return Err(SimError::Config {
                field: "dt",
                value: cfg.dt.to_string(),
                reason: "must be in (0, 1] s".into(),
            });
        }
        let n = cfg.horizon;
        if cfg.control_moves == 0 || cfg.control_moves > n {
            return Err(SimError::Config {
                field: "control_moves",
                value: cfg.control_moves.to_string(),
                reason: format!("must be in 1..={n} (the horizon)"),
            });
        }
        if cfg.sqp_iterations == 0 || cfg.sqp_iterations > 100 {
            return Err(SimError::Config {
                field: "sqp_iterations",
                value: cfg.sqp_iterations.to_string(),
                reason: "must be in 1..=100".into(),
            });
        }
        if cfg.active_set_max_iter == 0 {
            return Err(SimError::Config {
                field: "active_set_max_iter",
                value: "0".into(),
                reason: "must be at least 1".into(),
            });
        }
        let m = cfg.control_moves;
        let nv = 2 * m;
        let rows = ConstraintRows::move_blocking(nv);
        let clarabel = match cfg.qp {
            QpMethod::Clarabel => Some(ClarabelQp::new(&cfg, &rows)),
            QpMethod::ActiveSet => None,
        };
        let mut mpc = Mpc {
            condenser: Condenser::new(n, m),
            qp: DenseQp::new(nv),
            active_set: DualActiveSet::new(&rows, cfg.active_set_max_iter),
            rows,
            clarabel,
            delta: vec![0.0; nv],
            u_nom: vec![[0.0; 2]; n],
            have_warm: false,
            stats: MpcStats::default(),
            cfg,
        };
        let x = BicycleState {
            x: 0.0,
            y: 0.0,
            psi: 0.0,
            v: 5.0,
        };
        let r = straight_reference(0.0, 0.5, 0.0, 8.0, mpc.cfg.horizon, mpc.cfg.dt);
        mpc.solve(&x, [0.0, 0.0], &r);
        mpc.reset();
        mpc.reset_stats();
        Ok(mpc)
    }

    /// The configuration.
    pub fn config(&self) -> &MpcConfig {
        &self.cfg
    }

    /// Forgets the warm start (call at episode reset).
    pub fn reset(&mut self) {
        self.have_warm = false;
    }

    /// Counters.
    pub fn stats(&self) -> MpcStats {
        self.stats
    }

    /// Zeroes the counters.
    pub fn reset_stats(&mut self) {
        self.stats = MpcStats::default();
    }

    /// The planned inputs of the last solve (acceleration, steering) per stage.
    pub fn planned_inputs(&self) -> &[[f64; 2]] {
        &self.u_nom
    }

    /// Computes the command for state `x0`, previously applied input `u_prev`
    /// (acceleration, steering) and reference states `reference[k]` = (x, y, ψ, v) at
    /// stages k = 1..=N (shorter references repeat their last entry). Never panics.
    pub fn solve(
        &mut self,
        x0: &BicycleState,
        u_prev: [f64; 2],
        reference: &[[f64; 4]],
    ) -> MpcCommand {
        let clock = Stopwatch::start();
        self.stats.solves += 1;
        let cmd = self.solve_steps(x0, u_prev, reference);
        let (wall, cpu) = clock.elapsed();
        self.stats.last_solve_cpu_s = cpu;
        self.stats.last_solve_s = wall;
        self.stats.total_solve_s += wall;
        self.stats.max_solve_s = self.stats.max_solve_s.max(wall);
        self.stats.iterations += cmd.iterations as u64;
        self.stats.max_iterations = self.stats.max_iterations.max(cmd.iterations);
        cmd
    }

    fn solve_steps(
        &mut self,
        x0: &BicycleState,
        u_prev: [f64; 2],
        reference: &[[f64; 4]],
    ) -> MpcCommand {
        let finite = [x0.x, x0.y, x0.psi, x0.v, u_prev[0], u_prev[1]]
            .iter()
            .all(|v| v.is_finite());
        if reference.is_empty()
            || !finite
            || reference.iter().any(|r| r.iter().any(|v| !v.is_finite()))
        {
            return self.fallback(u_prev);
        }
        let lim = self.cfg.limits;
        let dt = self.cfg.dt;
        let (u_lo, u_hi) = (
            [lim.accel_min, -lim.steer_max],
            [lim.accel_max, lim.steer_max],
        );
        let rate = [lim.jerk_max * dt, lim.steer_rate_max * dt];
        // 1. Nominal inputs: the previous plan shifted by one step (warm start).
        self.nominal_inputs(u_prev, u_lo, u_hi);
        let mut cmd = self.u_nom[0];
        let mut iterations = 0;
        // Steps 2–7 once (real-time iteration), or again around the new plan with
        // `sqp_iterations` > 1 until the correction vanishes.
        for _ in 0..self.cfg.sqp_iterations {
            let t0 = Instant::now();
            let c = &mut self.condenser;
            // 2. Nominal rollout and linearisation along it.
            c.linearise([x0.x, x0.y, x0.psi, x0.v], &self.u_nom, dt, lim.wheelbase);
            // 3. Condensed prediction matrix Γ, summed over each control move.
            c.predict();
            // 4. Cost: H = ΓᵀQΓ + R + DᵀSD and the gradient.
            c.cost(&self.cfg, reference, &self.u_nom, u_prev, &mut self.qp);
            // 5. Constraint right-hand sides.
            c.bounds(&self.u_nom, u_lo, u_hi, rate, &mut self.qp);
            let t1 = Instant::now();
            // 6. The QP.
            let solved = self.solve_qp();
            self.stats.condense_s += (t1 - t0).as_secs_f64();
            self.stats.qp_s += t1.elapsed().as_secs_f64();
            let Some(it) = solved else {
                return self.fallback(u_prev);
            };
            iterations += it;
            // 7. The new plan; its first input is the command.
            cmd = self.apply_delta(u_prev, u_lo, u_hi, rate);
            if self.delta.iter().all(|d| d.abs() <= SQP_STEP_TOL) {
                break;
            }
        }
        self.have_warm = true;
        MpcCommand {
            accel: cmd[0],
            steer: cmd[1],
            ok: true,
            iterations,
        }
    }

    /// Step 1: the nominal inputs, clamped to their boxes: the previous plan shifted by
    /// one step (its last input repeated), or `u_prev` throughout without a warm start.
    fn nominal_inputs(&mut self, u_prev: [f64; 2], u_lo: [f64; 2], u_hi: [f64; 2]) {
        let n = self.cfg.horizon;
        if self.have_warm {
            self.u_nom.rotate_left(1);
            self.u_nom[n - 1] = self.u_nom[n.saturating_sub(2)];
        } else {
            self.u_nom.fill(u_prev);
        }
        for u in self.u_nom.iter_mut() {
            for c in 0..2 {
                u[c] = u[c].clamp(u_lo[c], u_hi[c]);
            }
        }
    }

    /// Step 6: solves the QP into `delta` with the configured method; an active-set solve
    /// that fails is handed to clarabel (counted). The iteration count, or None.
    fn solve_qp(&mut self) -> Option<u32> {
        if self.cfg.qp == QpMethod::ActiveSet {
            let qp = &self.qp;
            match self
                .active_set
                .solve(&qp.h, &qp.q, &self.rows, &qp.b, &mut self.delta)
            {
                Ok(report) => return Some(report.iterations),
                Err(_) => self.stats.qp_fallbacks += 1,
            }
        }
        let clarabel = self
            .clarabel
            .get_or_insert_with(|| ClarabelQp::new(&self.cfg, &self.rows));
        clarabel.solve(&self.qp, &mut self.delta).ok()
    }

    /// Step 7: adds δU to the nominal inputs (clamped to the boxes) and enforces the
    /// first step's rate limit exactly (the solver's numerical slack); returns the command.
    fn apply_delta(
        &mut self,
        u_prev: [f64; 2],
        u_lo: [f64; 2],
        u_hi: [f64; 2],
        rate: [f64; 2],
    ) -> [f64; 2] {
        for k in 0..self.cfg.horizon {
            let b = self.condenser.block_of(k);
            for c in 0..2 {
                self.u_nom[k][c] =
                    (self.u_nom[k][c] + self.delta[2 * b + c]).clamp(u_lo[c], u_hi[c]);
            }
        }
        let mut cmd = self.u_nom[0];
        for c in 0..2 {
            cmd[c] = cmd[c]
                .clamp(u_prev[c] - rate[c], u_prev[c] + rate[c])
                .clamp(u_lo[c], u_hi[c]);
        }
        self.u_nom[0] = cmd;
        cmd
    }

    /// The safe command: brake (within the jerk limit), hold the steering; counted.
    fn fallback(&mut self, u_prev: [f64; 2]) -> MpcCommand {
        self.stats.failures += 1;
        self.have_warm = false;
        let lim = &self.cfg.limits;
        let a = self
            .cfg
            .fallback_brake
            .max(u_prev[0] - lim.jerk_max * self.cfg.dt)
            .max(lim.accel_min);
        MpcCommand {
            accel: a,
            steer: u_prev[1].clamp(-lim.steer_max, lim.steer_max),
            ok: false,
            iterations: 0,
        }
    }
}

/// A straight-line reference along heading `psi` from `(x, y)` at constant speed `v`:
/// stage k (1..=N) sits at distance v·k·dt. Useful for tests and simple drivers.
pub fn straight_reference(
    x: f64,
    y: f64,
    psi: f64,
    v: f64,
    horizon: usize,
    dt: f64,
) -> Vec<[f64; 4]> {
    (1..=horizon)
        .map(|k| {
            let d = v * k as f64 * dt;
            [x + d * psi.cos(), y + d * psi.sin(), psi, v]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const METHODS: [QpMethod; 2] = [QpMethod::ActiveSet, QpMethod::Clarabel];

    /// Closed loop on the same model: drive toward a lateral offset of 3.5 m at 15 m/s
    /// from 8 m/s and check the target is reached and every constraint holds.
    #[test]
    fn reaches_target_pose_and_speed_within_constraints() {
        for qp in METHODS {
            lane_change_within_constraints(MpcConfig {
                qp,
                ..MpcConfig::default()
            });
        }
    }

    fn lane_change_within_constraints(cfg: MpcConfig) {
        let lim = cfg.limits;
        let dt = cfg.dt;
        let mut mpc = Mpc::new(cfg.clone()).expect("mpc");
        let mut x = BicycleState {
            x: 0.0,
            y: 0.0,
            psi: 0.0,
            v: 8.0,
        };
        let mut u_prev = [0.0, 0.0];
        let target_y = 3.5;
        let target_v = 15.0;
        for _ in 0..120 {
            // Reference: the target lane's centre line at the target speed profile.
            let mut r = Vec::with_capacity(cfg.horizon);
            let mut s = 0.0;
            let mut v = x.v;
            for _ in 0..cfg.horizon {
                v += (target_v - v).clamp(-2.0 * dt, 2.0 * dt);
                s += v * dt;
                r.push([x.x + s, target_y, 0.0, v]);
            }
            let cmd = mpc.solve(&x, u_prev, &r);
            assert!(cmd.ok, "solver failed");
            assert!(cmd.accel >= lim.accel_min - 1e-9 && cmd.accel <= lim.accel_max + 1e-9);
            assert!(cmd.steer.abs() <= lim.steer_max + 1e-9);
            assert!(
                (cmd.accel - u_prev[0]).abs() <= lim.jerk_max * dt + 1e-6,
                "jerk"
            );
            assert!(
                (cmd.steer - u_prev[1]).abs() <= lim.steer_rate_max * dt + 1e-6,
                "steer rate"
            );
            // The whole planned input sequence respects the boxes and rates too.
            let plan = mpc.planned_inputs();
            for (k, u) in plan.iter().enumerate() {
                assert!(u[0] >= lim.accel_min - 1e-9 && u[0] <= lim.accel_max + 1e-9);
                assert!(u[1].abs() <= lim.steer_max + 1e-9);
                let prev = if k == 0 { u_prev } else { plan[k - 1] };
                assert!(
                    (u[0] - prev[0]).abs() <= lim.jerk_max * dt + 1e-4,
                    "planned jerk at {k}"
                );
                assert!(
                    (u[1] - prev[1]).abs() <= lim.steer_rate_max * dt + 1e-4,
                    "planned steer rate at {k}"
                );
            }
            x = x.step(cmd.accel, cmd.steer, dt, &lim);
            u_prev = [cmd.accel, cmd.steer];
        }
        assert!((x.y - target_y).abs() < 0.15, "lateral {}", x.y);
        assert!((x.v - target_v).abs() < 0.3, "speed {}", x.v);
        assert!(x.psi.abs() < 0.02, "heading {}", x.psi);
        assert_eq!(mpc.stats().failures, 0);
    }

    /// Stopping from 15 m/s: the speed reaches zero and braking never exceeds the limit.
    #[test]
    fn brakes_to_a_stop_within_limits() {
        for qp in METHODS {
            stop_within_limits(MpcConfig {
                qp,
                ..MpcConfig::default()
            });
        }
    }

    fn stop_within_limits(cfg: MpcConfig) {
        let lim = cfg.limits;
        let mut mpc = Mpc::new(cfg.clone()).expect("mpc");
        let mut x = BicycleState {
            x: 0.0,
            y: 0.0,
            psi: 0.0,
            v: 15.0,
        };
        let mut u_prev = [0.0, 0.0];
        let mut min_a: f64 = 0.0;
        for _ in 0..100 {
            let r = straight_reference(x.x, 0.0, 0.0, 0.0, cfg.horizon, cfg.dt);
            let r: Vec<[f64; 4]> = r
                .iter()
                .map(|p| [x.x + (p[0] - x.x).min(0.0), 0.0, 0.0, 0.0])
                .collect();
            let cmd = mpc.solve(&x, u_prev, &r);
            assert!(cmd.ok);
            min_a = min_a.min(cmd.accel);
            assert!((cmd.accel - u_prev[0]).abs() <= lim.jerk_max * cfg.dt + 1e-6);
            x = x.step(cmd.accel, cmd.steer, cfg.dt, &lim);
            u_prev = [cmd.accel, cmd.steer];
        }
        assert!(x.v < 0.1, "speed {}", x.v);
        assert!(
            min_a >= lim.accel_min - 1e-9 && min_a < -2.0,
            "braked with {min_a}"
        );
        assert!(x.y.abs() < 0.05);
    }

    /// More SQP rounds lower the nonlinear plan cost on a sharp turn (the linearisation of
    /// the shifted plan is poor there) and stop early once the correction vanishes.
    #[test]
    fn sqp_rounds_approach_the_nonlinear_optimum() {
        use crate::bench::mpc_table::score_plan;
        let x = BicycleState {
            v: 10.0,
            ..Default::default()
        };
        // A quarter circle of radius 15 m to the left.
        let r: Vec<[f64; 4]> = (1..=20)
            .map(|k| {
                let a = k as f64 * 10.0 * 0.1 / 15.0;
                [15.0 * a.sin(), 15.0 * (1.0 - a.cos()), a, 10.0]
            })
            .collect();
        let cost = |rounds: u32| {
            let cfg = MpcConfig {
                control_moves: 20,
                sqp_iterations: rounds,
                ..MpcConfig::default()
            };
            let mut mpc = Mpc::new(cfg.clone()).expect("mpc");
            let cmd = mpc.solve(&x, [0.0, 0.0], &r);
            assert!(cmd.ok);
            let x0 = [x.x, x.y, x.psi, x.v];
            score_plan(&cfg, x0, [0.0, 0.0], &r, mpc.planned_inputs()).cost
        };
        let (one, many) = (cost(1), cost(30));
        assert!(many < 0.9 * one, "1 round {one}, 30 rounds {many}");
        assert!(
            (cost(100) - many).abs() <= 1e-9 * many,
            "converged by 30 rounds"
        );
        assert!(Mpc::new(MpcConfig {
            sqp_iterations: 0,
            ..MpcConfig::default()
        })
        .is_err());
    }

    /// An active-set solve that hits its cap is finished by clarabel and counted; the
    /// commands stay valid.
    #[test]
    fn capped_active_set_hands_over_to_clarabel() {
        let cfg = MpcConfig {
            qp: QpMethod::ActiveSet,
            active_set_max_iter: 1,
            ..MpcConfig::default()
        };
        let mut mpc = Mpc::new(cfg.clone()).expect("mpc");
        let x = BicycleState {
            v: 15.0,
            ..Default::default()
        };
        // A full stop from 15 m/s with a sharp swerve activates several limits at once.
        let r: Vec<[f64; 4]> = (1..=cfg.horizon)
            .map(|k| [0.5 * k as f64, 4.0, 0.3, 0.0])
            .collect();
        let cmd = mpc.solve(&x, [0.0, 0.0], &r);
        assert!(cmd.ok);
        let st = mpc.stats();
        assert_eq!((st.solves, st.failures, st.qp_fallbacks), (1, 0, 1));
        assert!(cmd.accel >= -cfg.limits.jerk_max * cfg.dt - 1e-9);
        assert!(Mpc::new(MpcConfig {
            active_set_max_iter: 0,
            ..MpcConfig::default()
        })
        .is_err());
    }

    #[test]
    fn bad_input_falls_back_without_panicking() {
        let mut mpc = Mpc::new(MpcConfig::default()).expect("mpc");
        let x = BicycleState {
            x: f64::NAN,
            ..Default::default()
        };
        let cmd = mpc.solve(&x, [0.5, 0.1], &[[0.0; 4]]);
        assert!(!cmd.ok);
        assert!(cmd.accel < 0.0 && (cmd.steer - 0.1).abs() < 1e-12);
        assert_eq!(mpc.stats().failures, 1);
        let cmd = mpc.solve(&BicycleState::default(), [0.0, 0.0], &[]);
        assert!(!cmd.ok);
        assert!(Mpc::new(MpcConfig {
            horizon: 0,
            ..MpcConfig::default()
        })
        .is_err());
    }
}
