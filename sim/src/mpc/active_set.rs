//! A dense dual active-set QP solver (Goldfarb & Idnani, 1983) for the MPC's small,
//! strictly convex problems: minimise ½ xᵀHx + qᵀx subject to aᵢᵀx ≤ bᵢ.
//!
//! The method starts at the unconstrained minimum −H⁻¹q and adds the most violated
//! constraint at a time, dropping active constraints whose multiplier would turn
//! negative, so every iterate is optimal for its active set and the multipliers stay
//! dual feasible. It keeps J = U⁻¹ (from H = UᵀU) rotated so that its first columns span
//! the active normals, and R, the triangular factor of the active normals in that basis;
//! additions and drops update both with Givens rotations in O(n²); J is formed only when
//! the unconstrained minimum violates a constraint. On problems with few active
//! constraints — the usual MPC step — it costs about one Cholesky factorisation plus an
//! O(n²) update per active constraint, and it solves to rounding error rather than to an
//! interior-point tolerance.
//!
//! Constraint rows are sparse ([`ConstraintRows`]); all n×n matrices are column-major.

// Index loops mirror the linear algebra (rows, columns) more clearly than iterators.
#![allow(clippy::needless_range_loop)]

use super::qp::ConstraintRows;
use super::QpFailure;

/// Machine epsilon, the scale of the method's zero tests.
const EPS: f64 = f64::EPSILON;

/// Σ aᵢbᵢ with four running sums (so the compiler can keep them in vector lanes).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (ac, bc) = (a.chunks_exact(4), b.chunks_exact(4));
    let tail: f64 = ac
        .remainder()
        .iter()
        .zip(bc.remainder())
        .map(|(x, y)| x * y)
        .sum();
    let mut acc = [0.0; 4];
    for (x, y) in ac.zip(bc) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Workspace for one problem size; [`DualActiveSet::solve`] allocates nothing.
#[derive(Debug, Clone)]
pub(crate) struct DualActiveSet {
    n: usize,
    m: usize,
    max_iter: u32,
    /// Cholesky factor U (H = UᵀU), upper triangle.
    chol: Vec<f64>,
    /// J, initially U⁻¹; column k at `j[k n..(k + 1) n]`.
    j: Vec<f64>,
    /// R, upper triangular, iq × iq in use; column k at `r[k n..]`.
    r: Vec<f64>,
    d: Vec<f64>,
    z: Vec<f64>,
    /// R⁻¹ d over the active set: minus the multipliers' step direction.
    rd: Vec<f64>,
    /// Multipliers of the active constraints (plus the one being added).
    u: Vec<f64>,
    /// Rows in the active set, in R's column order (plus the one being added).
    active: Vec<usize>,
    is_active: Vec<bool>,
    /// Slacks bᵢ − aᵢᵀx.
    s: Vec<f64>,
}

/// What a successful solve did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ActiveSetReport {
    /// Constraint additions plus drops.
    pub iterations: u32,
    /// Active constraints at the solution.
    pub active: usize,
}

impl DualActiveSet {
    /// Workspace for `rows.n` variables and `rows.len()` constraints, stopping after
    /// `max_iter` additions and drops.
    pub(crate) fn new(rows: &ConstraintRows, max_iter: u32) -> DualActiveSet {
        let n = rows.n;
        let m = rows.len();
        DualActiveSet {
            n,
            m,
            max_iter,
            chol: vec![0.0; n * n],
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            d: vec![0.0; n],
            z: vec![0.0; n],
            rd: vec![0.0; n + 1],
            u: vec![0.0; n + 1],
            active: vec![0; n + 1],
            is_active: vec![false; m],
            s: vec![0.0; m],
        }
    }

    /// Minimises ½ xᵀHx + qᵀx subject to `rows` x ≤ `b`; H is n×n column-major and only
    /// its upper triangle is read. Writes the minimiser into `x`.
    pub(crate) fn solve(
        &mut self,
        h: &[f64],
        q: &[f64],
        rows: &ConstraintRows,
        b: &[f64],
        x: &mut [f64],
    ) -> Result<ActiveSetReport, QpFailure> {
        let n = self.n;
        if rows.n != n || rows.len() != self.m || h.len() != n * n || q.len() != n {
            return Err(QpFailure::Setup);
        }
        if b.len() != self.m || x.len() != n {
            return Err(QpFailure::Setup);
        }
        // 1. H = UᵀU and the unconstrained minimum x = −H⁻¹q; J = U⁻¹ only once a
        //    constraint is violated there (often none is).
        self.factor(h)?;
        self.unconstrained(q, x);
        let c1: f64 = (0..n).map(|i| h[i * n + i]).sum();
        let c2: f64 = (0..n).map(|i| 1.0 / self.chol[i * n + i]).sum();
        let psi_tol = self.m as f64 * EPS * c1 * c2 * 100.0;
        let mut iq = 0usize;
        let mut r_norm = 1.0f64;
        let mut iterations = 0u32;
        let mut have_j = false;
        self.is_active.fill(false);
        loop {
            // 2. Slacks; stop once the summed violation is at rounding level.
            let mut psi = 0.0;
            for i in 0..self.m {
                let si = b[i] - rows.dot(i, x);
                self.s[i] = si;
                psi += si.min(0.0);
            }
            if !psi.is_finite() {
                return Err(QpFailure::NonFinite);
            }
            if psi.abs() <= psi_tol {
                break;
            }
            // 3. The most violated inactive constraint p.
            let mut p = usize::MAX;
            let mut worst = 0.0;
            for i in 0..self.m {
                if !self.is_active[i] && self.s[i] < worst {
                    worst = self.s[i];
                    p = i;
                }
            }
            if p == usize::MAX {
                break;
            }
            if !have_j {
                self.invert();
                have_j = true;
            }
            self.u[iq] = 0.0;
            self.active[iq] = p;
            // 4. Step toward satisfying p, dropping constraints that block the step.
            loop {
                iterations += 1;
                if iterations > self.max_iter {
                    return Err(QpFailure::IterationLimit);
                }
                self.directions(rows, p, iq);
                // Dual (partial) step: the largest step keeping the multipliers ≥ 0.
                let mut t1 = f64::INFINITY;
                let mut drop = usize::MAX;
                for k in 0..iq {
                    if self.rd[k] > 0.0 && self.u[k] / self.rd[k] < t1 {
                        t1 = self.u[k] / self.rd[k];
                        drop = k;
                    }
                }
                // Primal (full) step: the step that makes p active.
                let zz: f64 = self.z.iter().map(|v| v * v).sum();
                let t2 = if zz > EPS {
                    // z·n_p with n_p = −a_p.
                    let znp: f64 = rows.row(p).map(|(c, v)| -v * self.z[c]).sum();
                    -self.s[p] / znp
                } else {
                    f64::INFINITY
                };
                let t = t1.min(t2);
                if !t.is_finite() {
                    // No primal and no dual step: the constraints are inconsistent.
                    return Err(QpFailure::Infeasible);
                }
                for k in 0..iq {
                    self.u[k] -= t * self.rd[k];
                }
                self.u[iq] += t;
                if t2.is_finite() {
                    for (xi, zi) in x.iter_mut().zip(&self.z) {
                        *xi += t * zi;
                    }
                }
                if t2.is_finite() && t2 <= t1 {
                    // Full step: p joins the active set.
                    if !self.add_constraint(iq, &mut r_norm) {
                        return Err(QpFailure::Degenerate);
                    }
                    self.is_active[p] = true;
                    iq += 1;
                    break;
                }
                // Partial or dual-only step: drop the blocking constraint and go on.
                self.is_active[self.active[drop]] = false;
                self.delete_constraint(drop, iq);
                iq -= 1;
                self.s[p] = b[p] - rows.dot(p, x);
            }
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(QpFailure::NonFinite);
        }
        Ok(ActiveSetReport {
            iterations,
            active: iq,
        })
    }

    /// Cholesky factor U of H (upper, column-major).
    fn factor(&mut self, h: &[f64]) -> Result<(), QpFailure> {
        let n = self.n;
        let u = &mut self.chol;
        for jc in 0..n {
            for i in 0..=jc {
                let (ci, cj) = (&u[i * n..i * n + i], &u[jc * n..jc * n + i]);
                let sum = h[jc * n + i] - dot(ci, cj);
                if i < jc {
                    u[jc * n + i] = sum / u[i * n + i];
                } else {
                    if !(sum > 0.0 && sum.is_finite()) {
                        return Err(QpFailure::NotConvex);
                    }
                    u[jc * n + jc] = sum.sqrt();
                }
            }
        }
        Ok(())
    }

    /// J = U⁻¹: column c solves U y = e_c by back substitution, column by column of U.
    fn invert(&mut self) {
        let n = self.n;
        let u = &self.chol;
        self.j.fill(0.0);
        for c in 0..n {
            let y = &mut self.j[c * n..(c + 1) * n];
            y[c] = 1.0;
            for k in (0..=c).rev() {
                y[k] /= u[k * n + k];
                let yk = y[k];
                let ucol = &u[k * n..k * n + k];
                for (yi, ui) in y[..k].iter_mut().zip(ucol) {
                    *yi -= yk * ui;
                }
            }
        }
    }

    /// x = −H⁻¹q = −U⁻¹ U⁻ᵀ q by two triangular solves.
    fn unconstrained(&mut self, q: &[f64], x: &mut [f64]) {
        let n = self.n;
        let u = &self.chol;
        // Uᵀ y = −q, forward (row i of Uᵀ is column i of U).
        for i in 0..n {
            x[i] = (-q[i] - dot(&u[i * n..i * n + i], &x[..i])) / u[i * n + i];
        }
        // U x = y, backward, column by column.
        for k in (0..n).rev() {
            x[k] /= u[k * n + k];
            let xk = x[k];
            let (head, _) = x.split_at_mut(k);
            for (xi, ui) in head.iter_mut().zip(&u[k * n..k * n + k]) {
                *xi -= xk * ui;
            }
        }
    }

    /// d = Jᵀ n_p, z = J₂ d₂ (the primal step direction), rd = R⁻¹ d₁ (minus the dual
    /// step direction), for constraint p with normal n_p = −a_p and `iq` active rows.
    fn directions(&mut self, rows: &ConstraintRows, p: usize, iq: usize) {
        let n = self.n;
        for i in 0..n {
            let col = &self.j[i * n..(i + 1) * n];
            self.d[i] = rows.row(p).map(|(c, v)| -v * col[c]).sum();
        }
        self.z.fill(0.0);
        for k in iq..n {
            let dk = self.d[k];
            let col = &self.j[k * n..(k + 1) * n];
            for (zi, jk) in self.z.iter_mut().zip(col) {
                *zi += dk * jk;
            }
        }
        for i in (0..iq).rev() {
            let mut sum = self.d[i];
            for k in i + 1..iq {
                sum -= self.r[k * n + i] * self.rd[k];
            }
            self.rd[i] = sum / self.r[i * n + i];
        }
    }

    /// Rotates J so that d's tail is zero and appends d's head to R as column `iq`.
    /// False when the new normal is numerically dependent on the active ones.
    fn add_constraint(&mut self, iq: usize, r_norm: &mut f64) -> bool {
        let n = self.n;
        for jc in (iq + 1..n).rev() {
            let (mut cc, mut ss) = (self.d[jc - 1], self.d[jc]);
            let h = (cc * cc + ss * ss).sqrt();
            if h < EPS {
                continue;
            }
            self.d[jc] = 0.0;
            cc /= h;
            ss /= h;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                self.d[jc - 1] = -h;
            } else {
                self.d[jc - 1] = h;
            }
            let xny = ss / (1.0 + cc);
            let (left, right) = self.j.split_at_mut(jc * n);
            let a = &mut left[(jc - 1) * n..];
            let bcol = &mut right[..n];
            for (ak, bk) in a.iter_mut().zip(bcol.iter_mut()) {
                let (t1, t2) = (*ak, *bk);
                *ak = t1 * cc + t2 * ss;
                *bk = xny * (t1 + *ak) - t2;
            }
        }
        let col = &mut self.r[iq * n..iq * n + iq + 1];
        col.copy_from_slice(&self.d[..=iq]);
        let diag = self.d[iq].abs();
        if diag <= EPS * *r_norm {
            return false;
        }
        *r_norm = r_norm.max(diag);
        true
    }

    /// Removes the active constraint at position `pos` (of `iq`, with the constraint being
    /// added at position `iq`) and restores R to triangular form, rotating J alike.
    fn delete_constraint(&mut self, pos: usize, iq: usize) {
        let n = self.n;
        for i in pos..iq - 1 {
            self.active[i] = self.active[i + 1];
            self.u[i] = self.u[i + 1];
            self.r.copy_within((i + 1) * n..(i + 2) * n, i * n);
        }
        self.active[iq - 1] = self.active[iq];
        self.u[iq - 1] = self.u[iq];
        self.active[iq] = 0;
        self.u[iq] = 0.0;
        self.r[(iq - 1) * n..iq * n].fill(0.0);
        let iq = iq - 1;
        for jc in pos..iq {
            let (mut cc, mut ss) = (self.r[jc * n + jc], self.r[jc * n + jc + 1]);
            let h = (cc * cc + ss * ss).sqrt();
            if h < EPS {
                continue;
            }
            cc /= h;
            ss /= h;
            self.r[jc * n + jc + 1] = 0.0;
            if cc < 0.0 {
                self.r[jc * n + jc] = -h;
                cc = -cc;
                ss = -ss;
            } else {
                self.r[jc * n + jc] = h;
            }
            let xny = ss / (1.0 + cc);
            for k in jc + 1..iq {
                let (t1, t2) = (self.r[k * n + jc], self.r[k * n + jc + 1]);
                let nt1 = t1 * cc + t2 * ss;
                self.r[k * n + jc] = nt1;
                self.r[k * n + jc + 1] = xny * (t1 + nt1) - t2;
            }
            let (left, right) = self.j.split_at_mut((jc + 1) * n);
            let a = &mut left[jc * n..];
            let bcol = &mut right[..n];
            for (ak, bk) in a.iter_mut().zip(bcol.iter_mut()) {
                let (t1, t2) = (*ak, *bk);
                *ak = t1 * cc + t2 * ss;
                *bk = xny * (*ak + t1) - t2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::clarabel_qp::ClarabelQp;
    use super::super::qp::DenseQp;
    use super::super::MpcConfig;
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Largest violation of the optimality conditions of min ½xᵀHx + qᵀx, Ax ≤ b at x,
    /// with multipliers recovered on the constraints that are active (|slack| ≤ 1e-9).
    fn kkt_residual(qp: &DenseQp, rows: &ConstraintRows, x: &[f64]) -> f64 {
        let n = qp.n;
        let hx = |i: usize| -> f64 {
            (0..n)
                .map(|j| {
                    let (r, c) = if i <= j { (i, j) } else { (j, i) };
                    qp.h[c * n + r] * x[j]
                })
                .sum()
        };
        let grad: Vec<f64> = (0..n).map(|i| hx(i) + qp.q[i]).collect();
        let mut worst: f64 = 0.0;
        for r in 0..rows.len() {
            worst = worst.max(rows.dot(r, x) - qp.b[r]);
        }
        // Stationarity: −grad must be a nonnegative combination of the active rows;
        // solve for it by projected gradient on the (small) active set.
        let active: Vec<usize> = (0..rows.len())
            .filter(|&r| (qp.b[r] - rows.dot(r, x)).abs() <= 1e-9)
            .collect();
        let mut lam = vec![0.0; active.len()];
        for _ in 0..3_000 {
            for (k, &r) in active.iter().enumerate() {
                // Coordinate descent on ‖grad + Aᵀλ‖², λ ≥ 0.
                let mut res: Vec<f64> = grad.clone();
                for (kk, &rr) in active.iter().enumerate() {
                    for (c, v) in rows.row(rr) {
                        res[c] += lam[kk] * v;
                    }
                }
                let (mut num, mut den) = (0.0, 0.0);
                for (c, v) in rows.row(r) {
                    num += res[c] * v;
                    den += v * v;
                }
                lam[k] = (lam[k] - num / den).max(0.0);
            }
        }
        let mut res = grad;
        for (k, &r) in active.iter().enumerate() {
            for (c, v) in rows.row(r) {
                res[c] += lam[k] * v;
            }
        }
        res.iter().fold(worst, |w, v| w.max(v.abs()))
    }

    /// A random strictly convex QP over `n` variables with the MPC's constraint rows:
    /// H = MᵀM + diag, b ≥ 0 (so x = 0 is feasible), some bounds at zero.
    fn random_qp(rng: &mut ChaCha8Rng, n: usize) -> DenseQp {
        let mut qp = DenseQp::new(n);
        let mm: Vec<f64> = (0..n * n).map(|_| rng.random_range(-1.0..1.0)).collect();
        for c in 0..n {
            for r in 0..=c {
                let mut s: f64 = (0..n).map(|k| mm[k * n + r] * mm[k * n + c]).sum();
                if r == c {
                    s += rng.random_range(0.01..1.0);
                }
                qp.h[c * n + r] = s;
            }
        }
        for v in qp.q.iter_mut() {
            *v = rng.random_range(-20.0..20.0);
        }
        for v in qp.b.iter_mut() {
            *v = if rng.random_bool(0.15) {
                0.0
            } else {
                rng.random_range(0.0..2.0)
            };
        }
        qp
    }

    #[test]
    fn box_constrained_minimum_is_exact() {
        // min ½(x0² + x1²) − 3 x0 + 2 x1 subject to |x| ≤ 1 (rate rows loose): both bounds bind.
        let rows = ConstraintRows::move_blocking(2);
        let mut qp = DenseQp::new(2);
        qp.h = vec![1.0, 0.0, 0.0, 1.0];
        qp.q = vec![-3.0, 2.0];
        qp.b = vec![1.0, 1.0, 1.0, 1.0, 10.0, 10.0, 10.0, 10.0];
        let mut solver = DualActiveSet::new(&rows, 50);
        let mut x = [0.0; 2];
        let rep = solver
            .solve(&qp.h, &qp.q, &rows, &qp.b, &mut x)
            .expect("solve");
        assert_eq!(x, [1.0, -1.0]);
        assert_eq!(rep.active, 2);
    }

    #[test]
    fn random_problems_meet_kkt_and_agree_with_clarabel() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let cfg = MpcConfig {
            tol: 1e-10,
            max_iter: 200,
            iterative_refinement: true,
            ..MpcConfig::default()
        };
        for trial in 0..200 {
            let n = 2 * rng.random_range(1..=20usize);
            let rows = ConstraintRows::move_blocking(n);
            let qp = random_qp(&mut rng, n);
            let mut solver = DualActiveSet::new(&rows, 500);
            let mut x = vec![0.0; n];
            solver
                .solve(&qp.h, &qp.q, &rows, &qp.b, &mut x)
                .unwrap_or_else(|e| panic!("trial {trial}: {e:?}"));
            let res = kkt_residual(&qp, &rows, &x);
            assert!(res < 1e-7, "trial {trial} (n = {n}): KKT residual {res:e}");
            let mut xc = vec![0.0; n];
            ClarabelQp::new(&cfg, &rows)
                .solve(&qp, &mut xc)
                .expect("clarabel");
            let gap = x
                .iter()
                .zip(&xc)
                .fold(0.0f64, |g, (a, b)| g.max((a - b).abs()));
            assert!(
                gap < 1e-5,
                "trial {trial} (n = {n}): differs from clarabel by {gap:e}"
            );
        }
    }

    #[test]
    fn bad_problems_are_errors_not_panics() {
        let rows = ConstraintRows::move_blocking(2);
        let mut solver = DualActiveSet::new(&rows, 50);
        let mut x = [0.0; 2];
        // Indefinite Hessian.
        let h = [1.0, 0.0, 0.0, -1.0];
        let b = [1.0; 8];
        assert_eq!(
            solver.solve(&h, &[0.0, 0.0], &rows, &b, &mut x),
            Err(QpFailure::NotConvex)
        );
        // Non-finite data.
        let h = [1.0, 0.0, 0.0, 1.0];
        assert_eq!(
            solver.solve(&h, &[f64::NAN, 0.0], &rows, &b, &mut x),
            Err(QpFailure::NonFinite)
        );
        // Wrong sizes.
        assert_eq!(
            solver.solve(&h, &[0.0], &rows, &b, &mut x),
            Err(QpFailure::Setup)
        );
        // Infeasible: x0 ≤ −1 and −x0 ≤ −1.
        let b = [-1.0, 1.0, -1.0, 1.0, 9.0, 9.0, 9.0, 9.0];
        assert_eq!(
            solver.solve(&h, &[0.0, 0.0], &rows, &b, &mut x),
            Err(QpFailure::Infeasible)
        );
        // An iteration cap of one cannot fix two violated bounds.
        let mut capped = DualActiveSet::new(&rows, 1);
        let b = [1.0, 1.0, 1.0, 1.0, 10.0, 10.0, 10.0, 10.0];
        assert_eq!(
            capped.solve(&h, &[-3.0, 3.0], &rows, &b, &mut x),
            Err(QpFailure::IterationLimit)
        );
    }
}
