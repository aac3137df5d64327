//! The condensed QP in dense form and its fixed constraint structure.
//!
//! ```text
//! minimise  ½ δᵀ H δ + qᵀ δ   subject to   A δ ≤ b,   A = [I; −I; D; −D]
//! ```
//!
//! over the n = 2m move corrections δ = (δa_0, δδ_0, δa_1, …), where row i of D is
//! e_i − e_{i−2} (the change of one input channel from the previous move; e_{−1}, e_{−2}
//! are zero, so the first move's rate is against the applied input). A never changes,
//! so both QP backends take it from [`ConstraintRows`], built once.

use clarabel::algebra::CscMatrix;

/// One problem's values; the structure (sizes, A) is fixed per controller.
#[derive(Debug, Clone)]
pub(super) struct DenseQp {
    /// Number of variables n.
    pub n: usize,
    /// H, n×n column-major; only the upper triangle (row ≤ column) is written and read.
    pub h: Vec<f64>,
    /// Gradient q (length n).
    pub q: Vec<f64>,
    /// Right-hand sides b (length 4n), in the row order of [`ConstraintRows`].
    pub b: Vec<f64>,
}

impl DenseQp {
    /// A zeroed problem over `n` variables.
    pub(super) fn new(n: usize) -> DenseQp {
        DenseQp {
            n,
            h: vec![0.0; n * n],
            q: vec![0.0; n],
            b: vec![0.0; 4 * n],
        }
    }
}

/// The constraint matrix A = [I; −I; D; −D] row by row (compressed rows), with at most
/// two nonzeros per row.
#[derive(Debug, Clone)]
pub(crate) struct ConstraintRows {
    /// Number of variables (columns).
    pub n: usize,
    /// Row r holds `col[start[r]..start[r + 1]]` / `val[..]`.
    pub start: Vec<usize>,
    /// Column of each nonzero.
    pub col: Vec<usize>,
    /// Value of each nonzero.
    pub val: Vec<f64>,
}

impl ConstraintRows {
    /// The rows for `n` variables (two input channels, so D couples i and i − 2).
    pub(super) fn move_blocking(n: usize) -> ConstraintRows {
        let mut rows = ConstraintRows {
            n,
            start: vec![0],
            col: Vec::with_capacity(6 * n),
            val: Vec::with_capacity(6 * n),
        };
        for sign in [1.0, -1.0] {
            for i in 0..n {
                rows.push(&[(i, sign)]);
            }
        }
        for sign in [1.0, -1.0] {
            for i in 0..n {
                if i >= 2 {
                    rows.push(&[(i - 2, -sign), (i, sign)]);
                } else {
                    rows.push(&[(i, sign)]);
                }
            }
        }
        rows
    }

    fn push(&mut self, entries: &[(usize, f64)]) {
        for &(c, v) in entries {
            self.col.push(c);
            self.val.push(v);
        }
        self.start.push(self.col.len());
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    /// The nonzeros (column, value) of row `r`.
    #[inline]
    pub fn row(&self, r: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let span = self.start[r]..self.start[r + 1];
        self.col[span.clone()]
            .iter()
            .copied()
            .zip(self.val[span].iter().copied())
    }

    /// aᵣᵀ x.
    #[inline]
    pub fn dot(&self, r: usize, x: &[f64]) -> f64 {
        let mut s = 0.0;
        for (c, v) in self.row(r) {
            s += v * x[c];
        }
        s
    }

    /// The same matrix in compressed columns (rows sorted within each column), as
    /// clarabel takes it.
    pub(super) fn to_csc(&self) -> CscMatrix<f64> {
        let mut per_col: Vec<Vec<(usize, f64)>> = vec![Vec::new(); self.n];
        for r in 0..self.len() {
            for (c, v) in self.row(r) {
                per_col[c].push((r, v));
            }
        }
        let mut colptr = vec![0usize];
        let mut rowval = Vec::with_capacity(self.col.len());
        let mut nzval = Vec::with_capacity(self.col.len());
        for entries in per_col {
            for (r, v) in entries {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        CscMatrix::new(self.len(), self.n, colptr, rowval, nzval)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The compressed columns equal the matrix the MPC handed clarabel before the rows
    /// were shared with the active-set solver (column j: I, −I, D, −D entries in row order).
    #[test]
    fn csc_matches_the_hand_built_matrix() {
        for m in [1usize, 2, 5, 10] {
            let nv = 2 * m;
            let mut colptr = vec![0usize];
            let mut rowval = Vec::new();
            let mut nzval = Vec::new();
            for j in 0..nv {
                let k = j / 2;
                rowval.push(j);
                nzval.push(1.0);
                rowval.push(nv + j);
                nzval.push(-1.0);
                rowval.push(2 * nv + j);
                nzval.push(1.0);
                if k + 1 < m {
                    rowval.push(2 * nv + j + 2);
                    nzval.push(-1.0);
                }
                rowval.push(3 * nv + j);
                nzval.push(-1.0);
                if k + 1 < m {
                    rowval.push(3 * nv + j + 2);
                    nzval.push(1.0);
                }
                colptr.push(rowval.len());
            }
            let a = ConstraintRows::move_blocking(nv).to_csc();
            assert_eq!((a.m, a.n), (4 * nv, nv));
            assert_eq!(a.colptr, colptr, "m = {m}");
            assert_eq!(a.rowval, rowval, "m = {m}");
            assert_eq!(a.nzval, nzval, "m = {m}");
        }
    }

    #[test]
    fn rows_evaluate_differences() {
        let a = ConstraintRows::move_blocking(4);
        let x = [1.0, 2.0, 4.0, 8.0];
        let ax: Vec<f64> = (0..a.len()).map(|r| a.dot(r, &x)).collect();
        assert_eq!(
            ax,
            [
                1.0, 2.0, 4.0, 8.0, -1.0, -2.0, -4.0, -8.0, 1.0, 2.0, 3.0, 6.0, -1.0, -2.0, -3.0,
                -6.0
            ]
        );
    }
}
