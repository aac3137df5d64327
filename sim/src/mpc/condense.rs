//! Steps 2–5 of an MPC solve: linearise the bicycle along the nominal trajectory,
//! eliminate the states (condensing), and write the QP's cost and constraint bounds.
//!
//! Every buffer is allocated once, in [`Condenser::new`]; a solve only overwrites them.
//! The order of every floating-point sum is part of the contract (the MPC's arithmetic
//! is pinned by `tests/mpc_golden.rs`): each entry of the Hessian and the gradient
//! accumulates over the stages in increasing order, then the input and rate weights.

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
    /// Nominal states x̄_0..x̄_N (x, y, ψ, v).
    xbar: Vec<[f64; 4]>,
    /// Dynamics Jacobians A_k along the nominal trajectory.
    a_k: Vec<[[f64; 4]; 4]>,
    /// Input Jacobians B_k along the nominal trajectory.
    b_k: Vec<Block>,
    /// Γ: block (k, j), j ≤ k, maps δu_j to δx_{k+1}; row-major N×N.
    gamma: Vec<Block>,
    /// Γ summed over each control move: block (k, b); row-major N×m.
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
            xbar: vec![[0.0; 4]; horizon + 1],
            a_k: vec![[[0.0; 4]; 4]; horizon],
            b_k: vec![[[0.0; 2]; 4]; horizon],
            gamma: vec![[[0.0; 2]; 4]; horizon * horizon],
            gb: vec![[[0.0; 2]; 4]; horizon * moves],
            cb: vec![[0.0; 2]; moves],
        }
    }

    /// The control move that holds the inputs of stage `k`.
    #[inline]
    pub(super) fn block_of(&self, k: usize) -> usize {
        (k / self.block_len).min(self.moves - 1)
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

    /// Step 3: the prediction matrix Γ (Γ_kk = B_k, Γ_kj = A_k Γ_{k−1,j}), then summed
    /// over each control move (move blocking).
    pub(super) fn predict(&mut self) {
        let n = self.horizon;
        let m = self.moves;
        for k in 0..n {
            self.gamma[k * n + k] = self.b_k[k];
            for j in 0..k {
                self.gamma[k * n + j] = propagate(&self.a_k[k], &self.gamma[(k - 1) * n + j]);
            }
        }
        for k in 0..n {
            self.gb[k * m..(k + 1) * m].fill([[0.0; 2]; 4]);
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
    }

    /// Step 4: H = ΓᵀQΓ + R + DᵀSD and the gradient over the 2m move corrections, for
    /// reference states `reference` (shorter references repeat their last entry), the
    /// nominal inputs `u_nom` and the previously applied input `u_prev`.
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
        for k in 0..n {
            let f = if k + 1 == n { cfg.terminal_factor } else { 1.0 };
            let qw = [cfg.q[0] * f, cfg.q[1] * f, cfg.q[2] * f, cfg.q[3] * f];
            let r = reference[k.min(reference.len() - 1)];
            let xb = self.xbar[k + 1];
            let e = [
                xb[0] - r[0],
                xb[1] - r[1],
                wrap_angle(xb[2] - r[2]),
                xb[3] - r[3],
            ];
            let row = &self.gb[k * m..(k + 1) * m];
            for bj in 0..=self.block_of(k) {
                let gj = &row[bj];
                for cj in 0..2 {
                    let col = 2 * bj + cj;
                    let mut g = 0.0;
                    for s in 0..4 {
                        g += gj[s][cj] * qw[s] * e[s];
                    }
                    qp.q[col] += g;
                    let hcol = &mut qp.h[col * nv..col * nv + col + 1];
                    for bi in 0..=bj {
                        let gi = &row[bi];
                        for ci in 0..2 {
                            let r = 2 * bi + ci;
                            if r > col {
                                continue;
                            }
                            let mut hv = 0.0;
                            for s in 0..4 {
                                hv += gi[s][ci] * qw[s] * gj[s][cj];
                            }
                            hcol[r] += hv;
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
        for b in 0..self.moves {
            for c in 0..2 {
                let j = 2 * b + c;
                let (mut hi, mut lo) = (f64::INFINITY, f64::INFINITY);
                for k in 0..self.horizon {
                    if self.block_of(k) == b {
                        hi = hi.min(u_hi[c] - u_nom[k][c]);
                        lo = lo.min(u_nom[k][c] - u_lo[c]);
                    }
                }
                let cb = self.cb[b][c];
                qp.b[j] = hi.max(0.0);
                qp.b[nv + j] = lo.max(0.0);
                qp.b[2 * nv + j] = (rate[c] - cb).max(0.0);
                qp.b[3 * nv + j] = (rate[c] + cb).max(0.0);
            }
        }
    }
}

/// A_k · G for the bicycle's Jacobian, skipping its structural zeros and ones: rows 0–1
/// are e_r + (·, ·) on ψ and v, row 2 is e_2 + (·) on v, row 3 is e_3. Each sum keeps the
/// order of the full 4-term product, so the result is the same to the bit.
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
