//! Dense row-major matrix products on host buffers, for the fused PPO update.
//!
//! One safe function over the `gemm` crate (the kernel candle's CPU matmul calls), with
//! either operand read transposed through its strides, so no transpose is ever copied,
//! and the product written into (or added to) a caller's buffer, so nothing is allocated.

use gemm::Parallelism;

/// How an operand of [`matmul`] is stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Layout {
    /// As the product needs it: `(rows, cols)` row-major.
    Plain,
    /// Transposed: the `(rows, cols)` operand is stored `(cols, rows)` row-major.
    Transposed,
}

impl Layout {
    /// Row and column strides (in elements) of a `(rows, cols)` operand stored this way.
    fn strides(self, rows: usize, cols: usize) -> (isize, isize) {
        match self {
            Layout::Plain => (cols as isize, 1),
            Layout::Transposed => (1, rows as isize),
        }
    }
}

/// `out = a · b` (or `out += a · b` when `accumulate`), with `a` of shape `(m, k)`, `b`
/// of shape `(k, n)`, each stored as its [`Layout`] says, and `out` `(m, n)` row-major.
///
/// # Panics
/// When a buffer's length does not match its shape (a bug in the caller, never input).
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    out: &mut [f32],
    a: &[f32],
    a_layout: Layout,
    b: &[f32],
    b_layout: Layout,
    (m, k, n): (usize, usize, usize),
    accumulate: bool,
) {
    assert!(
        out.len() == m * n && a.len() == m * k && b.len() == k * n,
        "matmul: buffers of {}, {} and {} values for ({m} x {k}) · ({k} x {n})",
        out.len(),
        a.len(),
        b.len()
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            out.fill(0.0);
        }
        return;
    }
    let (a_rs, a_cs) = a_layout.strides(m, k);
    let (b_rs, b_cs) = b_layout.strides(k, n);
    // SAFETY: `gemm` reads `a[i * a_rs + p * a_cs]` for i < m, p < k, which with the
    // strides above is an index below m * k = a.len() for either layout (Plain:
    // i * k + p; Transposed: i + p * m); likewise `b` below k * n = b.len(); it writes
    // `out[i * n + j]` for i < m, j < n, below m * n = out.len(). `out` is a unique
    // borrow, so it overlaps neither input, and `gemm` keeps no pointer after it
    // returns. Lengths are checked above and m, n, k are non-zero.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.as_ptr(),
            a_cs,
            a_rs,
            b.as_ptr(),
            b_cs,
            b_rs,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook triple loop over plain row-major operands.
    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut out = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                out[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        out
    }

    fn transpose(x: &[f32], rows: usize, cols: usize) -> Vec<f32> {
        let mut t = vec![0.0; x.len()];
        for r in 0..rows {
            for c in 0..cols {
                t[c * rows + r] = x[r * cols + c];
            }
        }
        t
    }

    #[test]
    fn every_layout_matches_the_triple_loop_and_accumulates() {
        let (m, k, n) = (7, 5, 3);
        let a: Vec<f32> = (0..m * k).map(|i| (i as f32 * 0.37).sin()).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i as f32 * 0.91).cos()).collect();
        let want = naive(&a, &b, m, k, n);
        let (at, bt) = (transpose(&a, m, k), transpose(&b, k, n));
        for (a_buf, al) in [(&a, Layout::Plain), (&at, Layout::Transposed)] {
            for (b_buf, bl) in [(&b, Layout::Plain), (&bt, Layout::Transposed)] {
                let mut out = vec![9.0; m * n];
                matmul(&mut out, a_buf, al, b_buf, bl, (m, k, n), false);
                for (x, y) in out.iter().zip(&want) {
                    assert!((x - y).abs() < 1e-5, "{al:?} {bl:?}: {x} vs {y}");
                }
                matmul(&mut out, a_buf, al, b_buf, bl, (m, k, n), true);
                for (x, y) in out.iter().zip(&want) {
                    assert!((x - 2.0 * y).abs() < 1e-5, "accumulate: {x} vs {y}");
                }
            }
        }
    }

    #[test]
    #[should_panic(expected = "matmul: buffers")]
    fn a_wrong_length_is_refused_before_any_read() {
        let mut out = vec![0.0; 4];
        matmul(
            &mut out,
            &[0.0; 3],
            Layout::Plain,
            &[0.0; 4],
            Layout::Plain,
            (2, 2, 2),
            false,
        );
    }
}
