//! Steps 2–5 of an MPC solve: linearise the bicycle along the nominal trajectory,
//! eliminate the states (condensing), and write the QP's cost and constraint bounds.
//!
//! Every buffer is allocated once, in [`Condenser::new`]; a solve only overwrites them.
//! The prediction matrix is built by a forward recursion directly per control move and
//! the cost by backward (adjoint) recursions, so a solve costs O(N m) 4×2 products;
//! both use the Jacobians' structural zeros. The arithmetic is pinned by
//! `tests/mpc_golden.rs`.

// Index loops mirror the maths (stages, blocks, channels) more clearly than iterators.
#![allow(clippy::needless_range_loop)]

use super::qp::DenseQp;
use super::MpcConfig;
use crate::geometry::wrap_angle;

/// A 4×2 block: how the two inputs of one stage move the four states of a later stage.
type Block = [[f64; 2]; 4];

/// Workspace of the condensed formulation over horizon N with m control moves.
#[derive(Debug, Clone)]
pub(super) struct Condenser {
    horizon: usize,
    moves: usize,
    block_len: usize,
    /// The control move of each stage.
    block: Vec<usize>,
    /// Nominal states x̄_0..x̄_N (x, y, ψ, v).
    xbar: Vec<[f64; 4]>,
    /// Dynamics Jacobians A_k along the nominal trajectory.
    a_k: Vec<[[f64; 4]; 4]>,
    /// Input Jacobians B_k along the nominal trajectory.
    b_k: Vec<Block>,
    /// Γ summed over each control move: block (k, b) maps move b's correction to
    /// δx_{k+1}; row-major N×m, blocks after b(k) unused.
    gb: Vec<Block>,
    /// The nominal input change at each move boundary (Δū at the move's first step).
    cb: Vec<[f64; 2]>,
}

impl Condenser {
    /// Buffers for horizon `horizon` and `moves` control moves (1 ≤ moves ≤ horizon).
    pub(super) fn new(horizon: usize, moves: usize) -> Condenser {
        Condenser {
            horizon,
            moves,
            block_len: horizon / moves,
            block: (0..horizon)
                .map(|k| (k / (horizon / moves)).min(moves - 1))
                .collect(),
            xbar: vec![[0.0; 4]; horizon + 1],
            a_k: vec![[[0.0; 4]; 4]; horizon],
            b_k: vec![[[0.0; 2]; 4]; horizon],
            gb: vec![[[0.0; 2]; 4]; horizon * moves],
            cb: vec![[0.0; 2]; moves],
        }
    }

    /// The control move that holds the inputs of stage `k`.
    #[inline]
    pub(super) fn block_of(&self, k: usize) -> usize {
        self.block[k]
    }

    /// Step 2: rolls the bicycle out from `x0` under `u_nom` and linearises along it.
    pub(super) fn linearise(&mut self, x0: [f64; 4], u_nom: &[[f64; 2]], dt: f64, l: f64) {
        self.xbar[0] = x0;
        for k in 0..self.horizon {
            let [_, _, psi, v] = self.xbar[k];
            let [a, d] = u_nom[k];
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
    }

    /// Step 3: the prediction matrix summed over each control move, by the forward
    /// recursion Γ_{k,b} = A_k Γ_{k−1,b} + [b(k) = b] B_k (Γ_{k,b} maps move b's
    /// correction to δx_{k+1}; it is zero for moves after b(k)).
    pub(super) fn predict(&mut self) {
        let m = self.moves;
        for k in 0..self.horizon {
            let bk = self.block_of(k);
            for b in 0..=bk {
                let prev = if k > 0 && b <= self.block_of(k - 1) {
                    propagate(&self.a_k[k], &self.gb[(k - 1) * m + b])
                } else {
                    [[0.0; 2]; 4]
                };
                self.gb[k * m + b] = prev;
            }
            let g = &mut self.gb[k * m + bk];
            let bm = &self.b_k[k];
            // B_k's only nonzeros: acceleration on v, steering on ψ.
            g[3][0] += bm[3][0];
            g[2][1] += bm[2][1];
        }
    }

    /// Step 4: H = ΓᵀQΓ + R + DᵀSD and the gradient over the 2m move corrections, for
    /// reference states `reference` (shorter references repeat their last entry), the
    /// nominal inputs `u_nom` and the previously applied input `u_prev`.
    ///
    /// ΓᵀQΓ and ΓᵀQe come from backward (adjoint) recursions rather than block products:
    /// with V_{k,b} = Q_k Γ_{k,b} + A_{k+1}ᵀ V_{k+1,b}, block (c, b) of ΓᵀQΓ is
    /// Σ_{k in move c} B_kᵀ V_{k,b}, and with λ_k = Q_k e_k + A_{k+1}ᵀ λ_{k+1} the gradient
    /// of move c is Σ_{k in move c} B_kᵀ λ_k — O(N m) small products instead of O(N m²).
    pub(super) fn cost(
        &mut self,
        cfg: &MpcConfig,
        reference: &[[f64; 4]],
        u_nom: &[[f64; 2]],
        u_prev: [f64; 2],
        qp: &mut DenseQp,
    ) {
        let n = self.horizon;
        let m = self.moves;
        let nv = 2 * m;
        qp.h.fill(0.0);
        qp.q.fill(0.0);
        let weight = |k: usize| -> [f64; 4] {
            let f = if k + 1 == n { cfg.terminal_factor } else { 1.0 };
            [cfg.q[0] * f, cfg.q[1] * f, cfg.q[2] * f, cfg.q[3] * f]
        };
        // Gradient: λ runs backward from the last stage.
        let mut lam = [0.0; 4];
        for k in (0..n).rev() {
            if k + 1 < n {
                lam = adjoint(&self.a_k[k + 1], lam);
            }
            let qw = weight(k);
            let r = reference[k.min(reference.len() - 1)];
            let xb = self.xbar[k + 1];
            let e = [
                xb[0] - r[0],
                xb[1] - r[1],
                wrap_angle(xb[2] - r[2]),
                xb[3] - r[3],
            ];
            for s in 0..4 {
                lam[s] += qw[s] * e[s];
            }
            let c = self.block_of(k);
            let bm = &self.b_k[k];
            qp.q[2 * c] += bm[3][0] * lam[3];
            qp.q[2 * c + 1] += bm[2][1] * lam[2];
        }
        // Hessian: for each move b, V runs backward over the stages move b reaches; block
        // (c, b) with c ≥ b is written transposed into the upper triangle.
        for b in 0..m {
            let mut v = [[0.0; 2]; 4];
            for k in (b * self.block_len..n).rev() {
                if k + 1 < n {
                    for cc in 0..2 {
                        let col =
                            adjoint(&self.a_k[k + 1], [v[0][cc], v[1][cc], v[2][cc], v[3][cc]]);
                        for s in 0..4 {
                            v[s][cc] = col[s];
                        }
                    }
                }
                let qw = weight(k);
                let g = &self.gb[k * m + b];
                for s in 0..4 {
                    v[s][0] += qw[s] * g[s][0];
                    v[s][1] += qw[s] * g[s][1];
                }
                let c = self.block_of(k);
                let bm = &self.b_k[k];
                // (B_kᵀ V)[ch][cc]: acceleration reads v's row 3, steering row 2.
                for cc in 0..2 {
                    let row = 2 * b + cc;
                    let w = [bm[3][0] * v[3][cc], bm[2][1] * v[2][cc]];
                    for ch in 0..2 {
                        let col = 2 * c + ch;
                        if row <= col {
                            qp.h[col * nv + row] += w[ch];
                        }
                    }
                }
            }
        }
        for k in 0..n {
            let b = self.block_of(k);
            for c in 0..2 {
                let idx = 2 * b + c;
                qp.h[idx * nv + idx] += cfg.r[c];
                qp.q[idx] += cfg.r[c] * u_nom[k][c];
            }
        }
        // Rate terms at move boundaries: Δu = c_b + δ_b − δ_{b−1} (δ_{−1} = 0, u_{−1} = u_prev).
        for b in 0..m {
            let kb = b * self.block_len;
            for c in 0..2 {
                let prev = if kb == 0 { u_prev[c] } else { u_nom[kb - 1][c] };
                let cb = u_nom[kb][c] - prev;
                self.cb[b][c] = cb;
                let sw = cfg.s[c];
                let idx = 2 * b + c;
                qp.h[idx * nv + idx] += sw;
                qp.q[idx] += sw * cb;
                if b > 0 {
                    let pidx = idx - 2;
                    qp.h[pidx * nv + pidx] += sw;
                    qp.h[idx * nv + pidx] -= sw;
                    qp.q[pidx] -= sw * cb;
                }
            }
        }
    }

    /// Step 5: constraint right-hand sides for input boxes `[u_lo, u_hi]` (holding for
    /// every step of a move) and per-step rate limits `rate`, each clamped at zero so
    /// that δ = 0 (the nominal plan) is always feasible. Needs [`Condenser::cost`] first
    /// (it sets the nominal rate at each move boundary).
    pub(super) fn bounds(
        &self,
        u_nom: &[[f64; 2]],
        u_lo: [f64; 2],
        u_hi: [f64; 2],
        rate: [f64; 2],
        qp: &mut DenseQp,
    ) {
        let nv = 2 * self.moves;
        // The tightest box margin over each move's stages: b[j] = hi, b[nv + j] = lo.
        qp.b[..2 * nv].fill(f64::INFINITY);
        for k in 0..self.horizon {
            let b = self.block[k];
            for c in 0..2 {
                let j = 2 * b + c;
                qp.b[j] = qp.b[j].min(u_hi[c] - u_nom[k][c]);
                qp.b[nv + j] = qp.b[nv + j].min(u_nom[k][c] - u_lo[c]);
            }
        }
        for b in 0..self.moves {
            for c in 0..2 {
                let j = 2 * b + c;
                let cb = self.cb[b][c];
                qp.b[j] = qp.b[j].max(0.0);
                qp.b[nv + j] = qp.b[nv + j].max(0.0);
                qp.b[2 * nv + j] = (rate[c] - cb).max(0.0);
                qp.b[3 * nv + j] = (rate[c] + cb).max(0.0);
            }
        }
    }
}

/// A_k · G for the bicycle's Jacobian, skipping its structural zeros and ones: rows 0–1
/// are e_r + (·, ·) on ψ and v, row 2 is e_2 + (·) on v, row 3 is e_3.
#[inline]
fn propagate(a: &[[f64; 4]; 4], g: &Block) -> Block {
    let mut out = [[0.0; 2]; 4];
    for c in 0..2 {
        out[0][c] = g[0][c] + a[0][2] * g[2][c] + a[0][3] * g[3][c];
        out[1][c] = g[1][c] + a[1][2] * g[2][c] + a[1][3] * g[3][c];
        out[2][c] = g[2][c] + a[2][3] * g[3][c];
        out[3][c] = g[3][c];
    }
    out
}

/// A_kᵀ · v for the bicycle's Jacobian (the transpose of [`propagate`]'s structure).
#[inline]
fn adjoint(a: &[[f64; 4]; 4], v: [f64; 4]) -> [f64; 4] {
    [
        v[0],
        v[1],
        a[0][2] * v[0] + a[1][2] * v[1] + v[2],
        a[0][3] * v[0] + a[1][3] * v[1] + a[2][3] * v[2] + v[3],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 4×4 · 4×2.
    fn mul(a: &[[f64; 4]; 4], g: &Block) -> Block {
        let mut o = [[0.0; 2]; 4];
        for r in 0..4 {
            for c in 0..2 {
                o[r][c] = (0..4).map(|s| a[r][s] * g[s][c]).sum();
            }
        }
        o
    }

    /// The recursions agree with ΓᵀQΓ and ΓᵀQe formed from explicit block products.
    #[test]
    fn recursions_match_explicit_products() {
        let cfg = MpcConfig::default();
        let n = cfg.horizon;
        for m in [1usize, 3, 7, 10, 20] {
            let mut c = Condenser::new(n, m);
            let u_nom: Vec<[f64; 2]> = (0..n)
                .map(|k| [0.3 * (k as f64 * 0.7).sin(), 0.2 * (k as f64 * 0.3).cos()])
                .collect();
            let reference: Vec<[f64; 4]> =
                (1..=n).map(|k| [1.1 * k as f64, 0.4, 0.05, 11.0]).collect();
            c.linearise([0.0, 0.1, 0.02, 10.0], &u_nom, cfg.dt, cfg.limits.wheelbase);
            c.predict();
            let mut qp = DenseQp::new(2 * m);
            c.cost(&cfg, &reference, &u_nom, [0.1, 0.0], &mut qp);
            // Explicit Γ_{k,j} = A_k ⋯ A_{j+1} B_j, summed per move.
            let nv = 2 * m;
            let mut g = vec![vec![[[0.0; 2]; 4]; m]; n];
            for k in 0..n {
                for j in 0..=k {
                    let mut blk = c.b_k[j];
                    for l in j + 1..=k {
                        blk = mul(&c.a_k[l], &blk);
                    }
                    let b = c.block_of(j);
                    for r in 0..4 {
                        for ch in 0..2 {
                            g[k][b][r][ch] += blk[r][ch];
                        }
                    }
                }
            }
            let mut h = vec![0.0; nv * nv];
            let mut q = vec![0.0; nv];
            for k in 0..n {
                let f = if k + 1 == n { cfg.terminal_factor } else { 1.0 };
                let xb = c.xbar[k + 1];
                let r = reference[k];
                let e = [
                    xb[0] - r[0],
                    xb[1] - r[1],
                    wrap_angle(xb[2] - r[2]),
                    xb[3] - r[3],
                ];
                for i in 0..nv {
                    let gi = |s: usize| g[k][i / 2][s][i % 2];
                    q[i] += (0..4).map(|s| gi(s) * cfg.q[s] * f * e[s]).sum::<f64>();
                    for j in 0..nv {
                        let gj = |s: usize| g[k][j / 2][s][j % 2];
                        h[j * nv + i] += (0..4).map(|s| gi(s) * cfg.q[s] * f * gj(s)).sum::<f64>();
                    }
                }
            }
            for k in 0..n {
                let b = c.block_of(k);
                for ch in 0..2 {
                    h[(2 * b + ch) * nv + 2 * b + ch] += cfg.r[ch];
                    q[2 * b + ch] += cfg.r[ch] * u_nom[k][ch];
                }
            }
            for b in 0..m {
                let kb = b * c.block_len;
                for ch in 0..2 {
                    let prev = if kb == 0 {
                        0.1 * (1 - ch) as f64
                    } else {
                        u_nom[kb - 1][ch]
                    };
                    let cb = u_nom[kb][ch] - prev;
                    let i = 2 * b + ch;
                    h[i * nv + i] += cfg.s[ch];
                    q[i] += cfg.s[ch] * cb;
                    if b > 0 {
                        h[(i - 2) * nv + i - 2] += cfg.s[ch];
                        h[i * nv + i - 2] -= cfg.s[ch];
                        q[i - 2] -= cfg.s[ch] * cb;
                    }
                }
            }
            let scale = h.iter().fold(1.0f64, |a, v| a.max(v.abs()));
            for col in 0..nv {
                for row in 0..=col {
                    let (got, want) = (qp.h[col * nv + row], h[col * nv + row]);
                    assert!(
                        (got - want).abs() <= 1e-12 * scale,
                        "m {m}: H[{row}][{col}] {got} vs {want}"
                    );
                }
                assert!(
                    (qp.q[col] - q[col]).abs() <= 1e-12 * scale.max(q[col].abs()),
                    "m {m}: q[{col}] {} vs {}",
                    qp.q[col],
                    q[col]
                );
            }
        }
    }
}
