//! The interior-point QP backend: clarabel, built once and then only given new values.
//!
//! H is always dense upper-triangular and A never changes, so the solver is built on the
//! first problem (presolve off) and afterwards updated with `update_P` / `update_q` /
//! `update_b`. Should an update be refused, the solver is built again from the problem.

use super::qp::{ConstraintRows, DenseQp};
use super::{MpcConfig, QpFailure};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

/// clarabel over the MPC's QP.
pub(super) struct ClarabelQp {
    settings: DefaultSettings<f64>,
    solver: Option<DefaultSolver<f64>>,
    a_csc: CscMatrix<f64>,
    p_colptr: Vec<usize>,
    p_rowval: Vec<usize>,
    /// The upper triangle of H packed by columns (clarabel's value order).
    p_vals: Vec<f64>,
}

impl ClarabelQp {
    /// A backend for the QPs of `rows`' size, with the tolerances of `cfg`.
    pub(super) fn new(cfg: &MpcConfig, rows: &ConstraintRows) -> ClarabelQp {
        let nv = rows.n;
        let mut p_colptr = vec![0usize];
        let mut p_rowval = Vec::with_capacity(nv * (nv + 1) / 2);
        for j in 0..nv {
            p_rowval.extend(0..=j);
            p_colptr.push(p_rowval.len());
        }
        let settings = DefaultSettings::<f64> {
            verbose: false,
            presolve_enable: false,
            max_iter: cfg.max_iter,
            tol_gap_abs: cfg.tol,
            tol_gap_rel: cfg.tol,
            tol_feas: cfg.tol,
            iterative_refinement_enable: cfg.iterative_refinement,
            equilibrate_enable: cfg.equilibrate,
            ..DefaultSettings::default()
        };
        ClarabelQp {
            settings,
            solver: None,
            a_csc: rows.to_csc(),
            p_vals: vec![0.0; p_rowval.len()],
            p_colptr,
            p_rowval,
        }
    }

    /// Solves `qp`, writing the minimiser into `x`; returns the iteration count.
    pub(super) fn solve(&mut self, qp: &DenseQp, x: &mut [f64]) -> Result<u32, QpFailure> {
        let nv = qp.n;
        let mut p = 0;
        for j in 0..nv {
            for i in 0..=j {
                self.p_vals[p] = qp.h[j * nv + i];
                p += 1;
            }
        }
        let updated = match self.solver.as_mut() {
            Some(s) => s
                .update_P(&self.p_vals)
                .and_then(|_| s.update_q(&qp.q))
                .and_then(|_| s.update_b(&qp.b))
                .is_ok(),
            None => false,
        };
        if !updated {
            self.solver = None;
            let p_csc = CscMatrix::new(
                nv,
                nv,
                self.p_colptr.clone(),
                self.p_rowval.clone(),
                self.p_vals.clone(),
            );
            let cones = [SupportedConeT::NonnegativeConeT(4 * nv)];
            let built = DefaultSolver::new(
                &p_csc,
                &qp.q,
                &self.a_csc,
                &qp.b,
                &cones,
                self.settings.clone(),
            );
            self.solver = Some(built.map_err(|_| QpFailure::Setup)?);
        }
        let Some(solver) = self.solver.as_mut() else {
            return Err(QpFailure::Setup);
        };
        solver.solve();
        let sol = &solver.solution;
        if !matches!(
            sol.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return Err(QpFailure::NotSolved);
        }
        if sol.x.len() != nv || sol.x.iter().any(|v| !v.is_finite()) {
            return Err(QpFailure::NonFinite);
        }
        x.copy_from_slice(&sol.x);
        Ok(sol.iterations)
    }
}
