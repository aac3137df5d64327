//! Model predictive control of the ego with clarabel.
//!
//! A linear time-varying MPC in condensed (inputs-only) form: the kinematic bicycle is
//! linearised along the nominal trajectory obtained by rolling out the previous solution
//! shifted by one step (the warm start), the predicted states are eliminated
//! (X = X̄ + Γ δU), and the QP over the 2N input corrections δU is
//!
//! ```text
//! minimise  ½ δUᵀ P δU + qᵀ δU
//! subject to u_min ≤ ū + δU ≤ u_max,   |Δu| ≤ rate_max · dt   (Δu_0 from the applied input)
//! ```
//!
//! with P = ΓᵀQΓ + R + DᵀSD. The constraint matrix never changes and P is always dense
//! upper-triangular, so the clarabel solver is built once on the first problem (presolve
//! off) and afterwards only its values are replaced with `update_P`/`update_q`/`update_b`.
//! A failed solve yields a safe command (brake, hold steering) and is counted.

// Index loops mirror the maths (blocks, channels) more clearly than iterators here.
#![allow(clippy::needless_range_loop)]

use crate::error::SimError;
use crate::geometry::wrap_angle;
use crate::vehicle::{BicycleLimits, BicycleState};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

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
    /// Interior-point iteration limit.
    pub max_iter: u32,
    /// Relative/absolute gap and feasibility tolerance.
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
    /// Interior-point iterations.
    pub iterations: u32,
}

/// Counters over the MPC's lifetime (or since [`Mpc::reset_stats`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MpcStats {
    /// Solves attempted.
    pub solves: u64,
    /// Solves that failed (fallback used).
    pub failures: u64,
    /// Wall time of the last solve (s); timing only, never fed back into the dynamics.
    pub last_solve_s: f64,
    /// Summed wall time of all solves (s).
    pub total_solve_s: f64,
    /// Longest solve (s).
    pub max_solve_s: f64,
    /// Thread CPU time of the last solve (s; 0 where the platform has no thread clock).
    pub last_solve_cpu_s: f64,
}

/// The MPC controller; keep one per environment and call [`Mpc::solve`] every step.
pub struct Mpc {
    cfg: MpcConfig,
    solver: Option<DefaultSolver<f64>>,
    u_nom: Vec<[f64; 2]>,
    have_warm: bool,
    xbar: Vec<[f64; 4]>,
    a_k: Vec<[[f64; 4]; 4]>,
    b_k: Vec<[[f64; 2]; 4]>,
    gamma: Vec<[[f64; 2]; 4]>,
    gb: Vec<[[f64; 2]; 4]>,
    cb: Vec<[f64; 2]>,
    moves: usize,
    block_len: usize,
    h: Vec<f64>,
    p_vals: Vec<f64>,
    q_vec: Vec<f64>,
    b_vec: Vec<f64>,
    a_csc: CscMatrix<f64>,
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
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

impl Mpc {
    /// Creates the controller; the solver itself is built on the first solve.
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
        let m = cfg.control_moves;
        let block_len = n / m;
        let nv = 2 * m;
        // Constraint matrix: [I; -I; D; -D] (column-major, rows sorted).
        let mut colptr = vec![0usize];
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        for j in 0..nv {
            let k = j / 2;
            let n = m;
            rowval.push(j);
            nzval.push(1.0);
            rowval.push(nv + j);
            nzval.push(-1.0);
            rowval.push(2 * nv + j);
            nzval.push(1.0);
            if k + 1 < n {
                rowval.push(2 * nv + j + 2);
                nzval.push(-1.0);
            }
            rowval.push(3 * nv + j);
            nzval.push(-1.0);
            if k + 1 < n {
                rowval.push(3 * nv + j + 2);
                nzval.push(1.0);
            }
            colptr.push(rowval.len());
        }
        let a_csc = CscMatrix::new(4 * nv, nv, colptr, rowval, nzval);
        let mut p_colptr = vec![0usize];
        let mut p_rowval = Vec::new();
        for j in 0..nv {
            p_rowval.extend(0..=j);
            p_colptr.push(p_rowval.len());
        }
        let mut mpc = Mpc {
            u_nom: vec![[0.0; 2]; n],
            have_warm: false,
            xbar: vec![[0.0; 4]; n + 1],
            a_k: vec![[[0.0; 4]; 4]; n],
            b_k: vec![[[0.0; 2]; 4]; n],
            gamma: vec![[[0.0; 2]; 4]; n * n],
            gb: vec![[[0.0; 2]; 4]; n * m],
            cb: vec![[0.0; 2]; m],
            moves: m,
            block_len,
            h: vec![0.0; nv * nv],
            p_vals: vec![0.0; p_rowval.len()],
            q_vec: vec![0.0; nv],
            b_vec: vec![0.0; 4 * nv],
            a_csc,
            p_colptr,
            p_rowval,
            solver: None,
            stats: MpcStats::default(),
            cfg,
        };
        // Build the clarabel solver now (symbolic analysis, allocations) on a typical
        // problem, so the first control step does not pay for it.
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

    #[inline]
    fn block_of(&self, k: usize) -> usize {
        (k / self.block_len).min(self.moves - 1)
    }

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

    /// Computes the command for state `x0`, previously applied input `u_prev`
    /// (acceleration, steering) and reference states `reference[k]` = (x, y, ψ, v) at
    /// stages k = 1..=N (shorter references repeat their last entry). Never panics.
    pub fn solve(
        &mut self,
        x0: &BicycleState,
        u_prev: [f64; 2],
        reference: &[[f64; 4]],
    ) -> MpcCommand {
        let t0 = std::time::Instant::now();
        let c0 = crate::bench::thread_cpu_seconds();
        let cmd = self.solve_inner(x0, u_prev, reference);
        self.stats.last_solve_cpu_s = crate::bench::thread_cpu_seconds() - c0;
        let el = t0.elapsed().as_secs_f64();
        self.stats.last_solve_s = el;
        self.stats.total_solve_s += el;
        self.stats.max_solve_s = self.stats.max_solve_s.max(el);
        cmd
    }

    fn solve_inner(
        &mut self,
        x0: &BicycleState,
        u_prev: [f64; 2],
        reference: &[[f64; 4]],
    ) -> MpcCommand {
        self.stats.solves += 1;
        let n = self.cfg.horizon;
        let m = self.moves;
        let nv = 2 * m;
        let dt = self.cfg.dt;
        let lim = self.cfg.limits;
        let l = lim.wheelbase;
        let finite = [x0.x, x0.y, x0.psi, x0.v, u_prev[0], u_prev[1]]
            .iter()
            .all(|v| v.is_finite());
        if reference.is_empty()
            || !finite
            || reference.iter().any(|r| r.iter().any(|v| !v.is_finite()))
        {
            return self.fallback(u_prev);
        }
        let u_lo = [lim.accel_min, -lim.steer_max];
        let u_hi = [lim.accel_max, lim.steer_max];
        let rate = [lim.jerk_max * dt, lim.steer_rate_max * dt];
        // 1. Nominal inputs: previous plan shifted by one step (warm start).
        if self.have_warm {
            self.u_nom.rotate_left(1);
            self.u_nom[n - 1] = self.u_nom[n.saturating_sub(2)];
        } else {
            for u in self.u_nom.iter_mut() {
                *u = u_prev;
            }
        }
        for u in self.u_nom.iter_mut() {
            for c in 0..2 {
                u[c] = u[c].clamp(u_lo[c], u_hi[c]);
            }
        }
        // 2. Nominal rollout and linearisation along it.
        self.xbar[0] = [x0.x, x0.y, x0.psi, x0.v];
        for k in 0..n {
            let [_, _, psi, v] = self.xbar[k];
            let [a, d] = self.u_nom[k];
            let (s, c) = psi.sin_cos();
            let td = d.tan();
            let x = self.xbar[k];
            self.xbar[k + 1] = [
                x[0] + dt * v * c,
                x[1] + dt * v * s,
                x[2] + dt * v * td / l,
                x[3] + dt * a,
            ];
            self.a_k[k] = [
                [1.0, 0.0, -dt * v * s, dt * c],
                [0.0, 1.0, dt * v * c, dt * s],
                [0.0, 0.0, 1.0, dt * td / l],
                [0.0, 0.0, 0.0, 1.0],
            ];
            let cd = d.cos();
            self.b_k[k] = [
                [0.0, 0.0],
                [0.0, 0.0],
                [0.0, dt * v / (l * cd * cd)],
                [dt, 0.0],
            ];
        }
        // 3. Condensed prediction matrix Γ: block (k, j) maps δu_j to δx_{k+1}, j <= k,
        //    then summed over each control move (move blocking): gb[k][b].
        for k in 0..n {
            for j in 0..=k {
                let blk = if j == k {
                    self.b_k[k]
                } else {
                    let prev = self.gamma[(k - 1) * n + j];
                    let a = &self.a_k[k];
                    let mut out = [[0.0; 2]; 4];
                    for (r, row) in out.iter_mut().enumerate() {
                        for (cc, o) in row.iter_mut().enumerate() {
                            *o = a[r][0] * prev[0][cc]
                                + a[r][1] * prev[1][cc]
                                + a[r][2] * prev[2][cc]
                                + a[r][3] * prev[3][cc];
                        }
                    }
                    out
                };
                self.gamma[k * n + j] = blk;
            }
        }
        for k in 0..n {
            for b in 0..m {
                self.gb[k * m + b] = [[0.0; 2]; 4];
            }
            for j in 0..=k {
                let b = self.block_of(j);
                let g = self.gamma[k * n + j];
                let o = &mut self.gb[k * m + b];
                for r in 0..4 {
                    o[r][0] += g[r][0];
                    o[r][1] += g[r][1];
                }
            }
        }
        // 4. Cost: H = ΓᵀQΓ + R + DᵀSD and gradient, over the 2m move variables.
        self.h.iter_mut().for_each(|v| *v = 0.0);
        self.q_vec.iter_mut().for_each(|v| *v = 0.0);
        for k in 0..n {
            let f = if k + 1 == n {
                self.cfg.terminal_factor
            } else {
                1.0
            };
            let qw = [
                self.cfg.q[0] * f,
                self.cfg.q[1] * f,
                self.cfg.q[2] * f,
                self.cfg.q[3] * f,
            ];
            let r = reference[k.min(reference.len() - 1)];
            let xb = self.xbar[k + 1];
            let e = [
                xb[0] - r[0],
                xb[1] - r[1],
                wrap_angle(xb[2] - r[2]),
                xb[3] - r[3],
            ];
            let bk = self.block_of(k);
            for bj in 0..=bk {
                let gj = &self.gb[k * m + bj];
                for cj in 0..2 {
                    let col = 2 * bj + cj;
                    let mut g = 0.0;
                    for s in 0..4 {
                        g += gj[s][cj] * qw[s] * e[s];
                    }
                    self.q_vec[col] += g;
                    for bi in 0..=bj {
                        let gi = &self.gb[k * m + bi];
                        for ci in 0..2 {
                            let row = 2 * bi + ci;
                            if row > col {
                                continue;
                            }
                            let mut hv = 0.0;
                            for s in 0..4 {
                                hv += gi[s][ci] * qw[s] * gj[s][cj];
                            }
                            self.h[col * nv + row] += hv;
                        }
                    }
                }
            }
        }
        for k in 0..n {
            let b = self.block_of(k);
            for c in 0..2 {
                let idx = 2 * b + c;
                self.h[idx * nv + idx] += self.cfg.r[c];
                self.q_vec[idx] += self.cfg.r[c] * self.u_nom[k][c];
            }
        }
        // Rate terms at move boundaries: Δu = c_b + δ_b − δ_{b−1} (δ_{−1} = 0, u_{−1} = u_prev).
        for b in 0..m {
            let kb = b * self.block_len;
            for c in 0..2 {
                let prev = if kb == 0 {
                    u_prev[c]
                } else {
                    self.u_nom[kb - 1][c]
                };
                let cb = self.u_nom[kb][c] - prev;
                self.cb[b][c] = cb;
                let sw = self.cfg.s[c];
                let idx = 2 * b + c;
                self.h[idx * nv + idx] += sw;
                self.q_vec[idx] += sw * cb;
                if b > 0 {
                    let pidx = idx - 2;
                    self.h[pidx * nv + pidx] += sw;
                    self.h[idx * nv + pidx] -= sw;
                    self.q_vec[pidx] -= sw * cb;
                }
            }
        }
        let mut p = 0;
        for j in 0..nv {
            for i in 0..=j {
                self.p_vals[p] = self.h[j * nv + i];
                p += 1;
            }
        }
        // 5. Constraint right-hand sides: boxes hold for every step of a move.
        for b in 0..m {
            for c in 0..2 {
                let j = 2 * b + c;
                let (mut hi, mut lo) = (f64::INFINITY, f64::INFINITY);
                for k in 0..n {
                    if self.block_of(k) == b {
                        hi = hi.min(u_hi[c] - self.u_nom[k][c]);
                        lo = lo.min(self.u_nom[k][c] - u_lo[c]);
                    }
                }
                let cb = self.cb[b][c];
                self.b_vec[j] = hi.max(0.0);
                self.b_vec[nv + j] = lo.max(0.0);
                self.b_vec[2 * nv + j] = (rate[c] - cb).max(0.0);
                self.b_vec[3 * nv + j] = (rate[c] + cb).max(0.0);
            }
        }
        // 6. Solve: build once, then update values only.
        let status = match self.solver.as_mut() {
            Some(s) => {
                let upd = s
                    .update_P(&self.p_vals)
                    .and_then(|_| s.update_q(&self.q_vec))
                    .and_then(|_| s.update_b(&self.b_vec));
                if upd.is_err() {
                    self.solver = None;
                    None
                } else {
                    s.solve();
                    Some(s.solution.status)
                }
            }
            None => None,
        };
        let status = match status {
            Some(st) => st,
            None => {
                let p_csc = CscMatrix::new(
                    nv,
                    nv,
                    self.p_colptr.clone(),
                    self.p_rowval.clone(),
                    self.p_vals.clone(),
                );
                let settings = DefaultSettings::<f64> {
                    verbose: false,
                    presolve_enable: false,
                    max_iter: self.cfg.max_iter,
                    tol_gap_abs: self.cfg.tol,
                    tol_gap_rel: self.cfg.tol,
                    tol_feas: self.cfg.tol,
                    iterative_refinement_enable: self.cfg.iterative_refinement,
                    equilibrate_enable: self.cfg.equilibrate,
                    ..DefaultSettings::default()
                };
                let cones = [SupportedConeT::NonnegativeConeT(4 * nv)];
                match DefaultSolver::new(
                    &p_csc,
                    &self.q_vec,
                    &self.a_csc,
                    &self.b_vec,
                    &cones,
                    settings,
                ) {
                    Ok(mut s) => {
                        s.solve();
                        let st = s.solution.status;
                        self.solver = Some(s);
                        st
                    }
                    Err(_) => return self.fallback(u_prev),
                }
            }
        };
        let Some(solver) = self.solver.as_ref() else {
            return self.fallback(u_prev);
        };
        let ok = matches!(status, SolverStatus::Solved | SolverStatus::AlmostSolved);
        let x = &solver.solution.x;
        if !ok || x.len() != nv || x.iter().any(|v| !v.is_finite()) {
            return self.fallback(u_prev);
        }
        let iterations = solver.solution.iterations;
        for k in 0..n {
            let b = self.block_of(k);
            for c in 0..2 {
                self.u_nom[k][c] = (self.u_nom[k][c] + x[2 * b + c]).clamp(u_lo[c], u_hi[c]);
            }
        }
        // Enforce the first-step rate limit exactly (numerical slack of the solver).
        let mut cmd = self.u_nom[0];
        for c in 0..2 {
            cmd[c] = cmd[c]
                .clamp(u_prev[c] - rate[c], u_prev[c] + rate[c])
                .clamp(u_lo[c], u_hi[c]);
        }
        self.u_nom[0] = cmd;
        self.have_warm = true;
        MpcCommand {
            accel: cmd[0],
            steer: cmd[1],
            ok: true,
            iterations,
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

    /// Closed loop on the same model: drive toward a lateral offset of 3.5 m at 15 m/s
    /// from 8 m/s and check the target is reached and every constraint holds.
    #[test]
    fn reaches_target_pose_and_speed_within_constraints() {
        let cfg = MpcConfig::default();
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
        let cfg = MpcConfig::default();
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
