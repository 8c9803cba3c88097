//! Non-negative least squares, `min ‖A x − b‖₂ subject to x ≥ 0`, by the active-set method of
//! Lawson and Hanson ("Solving Least Squares Problems", 1974, ch. 23), the algorithm behind
//! MATLAB's `lsqnonneg` that the paper used (section III-A, footnote 2).
//!
//! Written here rather than taken from the `nnls` crate: that crate pulls in `ndarray` and
//! `ndarray-stats` (and their trees) for a problem with seven unknowns, while nalgebra is
//! already in the workspace. Each passive-set subproblem is solved by SVD of the selected
//! columns, not by normal equations, so the conditioning is that of `A`, not of `AᵀA`.
//!
//! Offline code (identification), not for the real-time loop: it allocates.

use nalgebra::{DMatrix, DVector};

/// The result of [`nnls`].
#[derive(Debug, Clone, PartialEq)]
pub struct NnlsSolution {
    /// The minimizer, every entry `≥ 0`.
    pub x: DVector<f64>,
    /// `‖A x − b‖₂`.
    pub residual_norm: f64,
    /// Outer iterations (columns moved into the passive set).
    pub iterations: usize,
}

/// The solver gave up: the iteration cap was reached (this points at a degenerate problem).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NnlsNoConvergence {
    /// The cap that was reached.
    pub iterations: usize,
}

/// Solves `min ‖A x − b‖₂, x ≥ 0` (Lawson–Hanson). `a` is `m × n`, `b` has `m` rows.
///
/// Returns `Err` only if the iteration cap (`3 n` outer iterations, as in `lsqnonneg`, but at
/// least 30) is reached. A mismatch of `b` and `a` yields an empty `x` error-free only when
/// `n = 0`; callers pass consistent shapes.
pub fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> Result<NnlsSolution, NnlsNoConvergence> {
    let (m, n) = a.shape();
    let mut x = DVector::<f64>::zeros(n);
    if n == 0 || m != b.len() {
        return Ok(NnlsSolution {
            residual_norm: b.norm(),
            x,
            iterations: 0,
        });
    }
    // The tolerance of lsqnonneg: 10 · eps · ‖A‖₁ · max(m, n).
    let norm1 = (0..n).map(|j| a.column(j).abs().sum()).fold(0.0, f64::max);
    let tol = 10.0 * f64::EPSILON * norm1 * (m.max(n) as f64);
    let cap = (3 * n).max(30);
    let mut passive = vec![false; n];
    let mut iterations = 0;
    loop {
        let w = a.tr_mul(&(b - a * &x));
        // The most promising column among the active (zero) ones.
        let candidate = (0..n)
            .filter(|&j| !passive[j] && w[j] > tol)
            .max_by(|&i, &j| w[i].total_cmp(&w[j]));
        let Some(j) = candidate else { break };
        if iterations >= cap {
            return Err(NnlsNoConvergence { iterations });
        }
        iterations += 1;
        passive[j] = true;
        // Inner loop: keep the passive-set least-squares solution feasible.
        for _ in 0..=n {
            let z = passive_solution(a, b, &passive);
            let infeasible = (0..n).any(|i| passive[i] && z[i] <= tol);
            if !infeasible {
                x = z;
                break;
            }
            // Step from x towards z until the first passive entry hits zero.
            let alpha = (0..n)
                .filter(|&i| passive[i] && z[i] <= tol)
                .map(|i| x[i] / (x[i] - z[i]))
                .fold(f64::INFINITY, f64::min);
            x += (z - &x) * alpha;
            for i in 0..n {
                if passive[i] && x[i] <= tol {
                    passive[i] = false;
                    x[i] = 0.0;
                }
            }
        }
    }
    let residual_norm = (a * &x - b).norm();
    Ok(NnlsSolution {
        x,
        residual_norm,
        iterations,
    })
}

/// The unconstrained least-squares solution on the passive columns, zero elsewhere.
fn passive_solution(a: &DMatrix<f64>, b: &DVector<f64>, passive: &[bool]) -> DVector<f64> {
    let cols: Vec<usize> = (0..passive.len()).filter(|&j| passive[j]).collect();
    let sub = a.select_columns(cols.iter());
    let svd = sub.svd(true, true);
    let eps = f64::EPSILON * svd.singular_values.max() * (a.nrows().max(cols.len()) as f64);
    let zp = svd
        .solve(b, eps)
        .unwrap_or_else(|_| DVector::zeros(cols.len()));
    let mut z = DVector::zeros(passive.len());
    for (k, &j) in cols.iter().enumerate() {
        z[j] = zp[k];
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solve(rows: usize, cols: usize, a: &[f64], b: &[f64]) -> DVector<f64> {
        let a = DMatrix::from_row_slice(rows, cols, a);
        let b = DVector::from_column_slice(b);
        nnls(&a, &b).unwrap().x
    }

    #[test]
    fn identity_clips_negative_entries() {
        // min (x1 − 1)² + (x2 + 2)², x ≥ 0  →  (1, 0).
        let x = solve(2, 2, &[1.0, 0.0, 0.0, 1.0], &[1.0, -2.0]);
        assert!((x[0] - 1.0).abs() < 1e-14 && x[1] == 0.0, "{x}");
    }

    #[test]
    fn consistent_positive_system_is_solved_exactly() {
        // Rows x1 = 2, x2 = 1, x1 + x2 = 3.
        let x = solve(3, 2, &[1.0, 0.0, 0.0, 1.0, 1.0, 1.0], &[2.0, 1.0, 3.0]);
        assert!(
            (x[0] - 2.0).abs() < 1e-13 && (x[1] - 1.0).abs() < 1e-13,
            "{x}"
        );
    }

    #[test]
    fn hand_solved_case_with_an_active_constraint() {
        // min (x1 + x2 − 1)² + (x1 − x2 − 3)²: unconstrained (2, −1); with x2 = 0 the
        // minimum of (x1 − 1)² + (x1 − 3)² is at x1 = 2, and ∂/∂x2 there is
        // 2(1) − 2(−1) = 4 > 0, so (2, 0) satisfies the KKT conditions.
        let x = solve(2, 2, &[1.0, 1.0, 1.0, -1.0], &[1.0, 3.0]);
        assert!((x[0] - 2.0).abs() < 1e-13 && x[1] == 0.0, "{x}");
    }

    #[test]
    fn all_negative_gives_zero() {
        let x = solve(2, 2, &[1.0, 0.0, 0.0, 1.0], &[-1.0, -2.0]);
        assert_eq!(x, DVector::zeros(2));
    }

    /// A small deterministic generator for the test matrices (no dependency needed).
    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*state >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn random_problems_satisfy_the_kkt_conditions() {
        let mut s = 42;
        for case in 0..200 {
            let (m, n) = (5 + case % 20, 1 + case % 7);
            let a = DMatrix::from_fn(m, n, |_, _| lcg(&mut s));
            let b = DVector::from_fn(m, |_, _| lcg(&mut s));
            let sol = nnls(&a, &b).unwrap();
            let w = a.tr_mul(&(&b - &a * &sol.x));
            for j in 0..n {
                assert!(sol.x[j] >= 0.0);
                if sol.x[j] > 0.0 {
                    assert!(
                        w[j].abs() < 1e-9,
                        "case {case}: gradient {} on a free x",
                        w[j]
                    );
                } else {
                    assert!(w[j] < 1e-9, "case {case}: x[{j}] = 0 but w = {}", w[j]);
                }
            }
            assert!((sol.residual_norm - (&a * &sol.x - &b).norm()).abs() < 1e-12);
        }
    }

    #[test]
    fn matches_unconstrained_least_squares_when_that_is_positive() {
        let mut s = 9;
        let a = DMatrix::from_fn(40, 7, |_, _| lcg(&mut s));
        let truth = DVector::from_column_slice(&[0.3, 1.0, 2.0, 0.1, 5.0, 0.7, 0.2]);
        let noise = DVector::from_fn(40, |_, _| 1e-3 * lcg(&mut s));
        let b = &a * &truth + noise;
        let ls = a.clone().svd(true, true).solve(&b, 1e-14).unwrap();
        let x = nnls(&a, &b).unwrap().x;
        assert!((x - ls).norm() < 1e-12);
    }
}
