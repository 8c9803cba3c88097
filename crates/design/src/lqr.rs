//! ZOH discretization, the discrete algebraic Riccati equation and discrete LQR (section III-B).
//!
//! The paper designs κ_u and κ_r as `u = −K (x − A)` from a ZOH discretization of the
//! linearization (eq. 4, 5) at `T_s`, with `Q = diag(13, 5, 5, 3)` and `R = 1`, and uses the
//! Riccati solution `P` as the Lyapunov matrix of `V(x) = (x − A)ᵀ P (x − A)`.
//!
//! * ZOH: `exp([[F, G], [0, 0]] T_s) = [[A_d, B_d], [0, I]]`, with nalgebra's Padé matrix
//!   exponential.
//! * DARE `X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q`: the structure-preserving doubling algorithm
//!   (SDA; Chu, Fan, Lin and Wang 2004), which converges quadratically even when closed-loop
//!   poles sit near the unit circle as they do here (moduli ≈ 0.9995), followed by a check of
//!   the residual. The solver is tested against MATLAB's published `dare` example.

use nalgebra::{Complex, DMatrix, SMatrix};
use pendubot_model::{Equilibrium, InputVector, Matrix4, Theta};

/// Why a design failed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LqrError {
    /// A matrix that had to be inverted was singular.
    #[error("singular matrix in {0}")]
    Singular(&'static str),
    /// The doubling iteration did not converge.
    #[error("riccati iteration did not converge after {0} doublings")]
    NoConvergence(usize),
    /// The solution does not satisfy the equation (relative residual quoted).
    #[error("riccati solution has relative residual {0:e}")]
    Residual(f64),
    /// A weight was not finite, or `Q`/`R` not positive (semi)definite.
    #[error("bad weights: {0}")]
    BadWeights(&'static str),
}

/// `(A_d, B_d)`: zero-order-hold discretization of `ẋ = F x + G u` at period `ts`.
#[allow(non_snake_case)]
pub fn zoh<const N: usize, const M: usize>(
    F: &SMatrix<f64, N, N>,
    G: &SMatrix<f64, N, M>,
    ts: f64,
) -> (SMatrix<f64, N, N>, SMatrix<f64, N, M>) {
    let mut big = DMatrix::<f64>::zeros(N + M, N + M);
    big.view_mut((0, 0), (N, N)).copy_from(&(F * ts));
    big.view_mut((0, N), (N, M)).copy_from(&(G * ts));
    let e = big.exp();
    let ad = SMatrix::<f64, N, N>::from_fn(|i, j| e[(i, j)]);
    let bd = SMatrix::<f64, N, M>::from_fn(|i, j| e[(i, N + j)]);
    (ad, bd)
}

/// Solves the discrete algebraic Riccati equation
/// `X = AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q` for its stabilizing solution.
#[allow(non_snake_case)]
pub fn dare<const N: usize, const M: usize>(
    A: &SMatrix<f64, N, N>,
    B: &SMatrix<f64, N, M>,
    Q: &SMatrix<f64, N, N>,
    R: &SMatrix<f64, M, M>,
) -> Result<SMatrix<f64, N, N>, LqrError> {
    if !(A.iter().chain(B.iter()).chain(Q.iter()).chain(R.iter())).all(|v| v.is_finite()) {
        return Err(LqrError::BadWeights("non-finite entry"));
    }
    let R_inv = R.try_inverse().ok_or(LqrError::Singular("R"))?;
    let I = SMatrix::<f64, N, N>::identity();
    // SDA: A_{k+1} = A_k W A_k, G_{k+1} = G_k + A_k W G_k A_kᵀ, H_{k+1} = H_k + A_kᵀ H_k W A_k,
    // with W = (I + G_k H_k)⁻¹; H_k converges to X.
    let mut a = *A;
    let mut g = B * R_inv * B.transpose();
    let mut h = *Q;
    const MAX_DOUBLINGS: usize = 100;
    let mut converged = false;
    for _ in 0..MAX_DOUBLINGS {
        let w = (I + g * h)
            .try_inverse()
            .ok_or(LqrError::Singular("I + G H"))?;
        let a_next = a * w * a;
        let g_next = g + a * w * g * a.transpose();
        let h_next = h + a.transpose() * h * w * a;
        let change = (h_next - h).norm() / h_next.norm().max(f64::MIN_POSITIVE);
        a = a_next;
        g = (g_next + g_next.transpose()) * 0.5;
        h = (h_next + h_next.transpose()) * 0.5;
        if change < 1e-15 || a.norm() < 1e-300 {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(LqrError::NoConvergence(MAX_DOUBLINGS));
    }
    let residual = dare_residual(A, B, Q, R, &h)?;
    if residual > 1e-9 {
        return Err(LqrError::Residual(residual));
    }
    Ok(h)
}

/// The relative residual `‖AᵀXA − AᵀXB (R + BᵀXB)⁻¹ BᵀXA + Q − X‖ / ‖X‖`.
#[allow(non_snake_case)]
pub fn dare_residual<const N: usize, const M: usize>(
    A: &SMatrix<f64, N, N>,
    B: &SMatrix<f64, N, M>,
    Q: &SMatrix<f64, N, N>,
    R: &SMatrix<f64, M, M>,
    X: &SMatrix<f64, N, N>,
) -> Result<f64, LqrError> {
    let s = (R + B.transpose() * X * B)
        .try_inverse()
        .ok_or(LqrError::Singular("R + BᵀXB"))?;
    let rhs = A.transpose() * X * A - A.transpose() * X * B * s * B.transpose() * X * A + Q;
    Ok((rhs - X).norm() / X.norm().max(f64::MIN_POSITIVE))
}

/// `(K, X)`: the discrete LQR gain `K = (R + BᵀXB)⁻¹ BᵀXA` for `u = −K x` and the Riccati
/// solution `X`.
#[allow(non_snake_case)]
pub fn dlqr<const N: usize, const M: usize>(
    A: &SMatrix<f64, N, N>,
    B: &SMatrix<f64, N, M>,
    Q: &SMatrix<f64, N, N>,
    R: &SMatrix<f64, M, M>,
) -> Result<(SMatrix<f64, M, N>, SMatrix<f64, N, N>), LqrError> {
    let X = dare(A, B, Q, R)?;
    let s = (R + B.transpose() * X * B)
        .try_inverse()
        .ok_or(LqrError::Singular("R + BᵀXB"))?;
    Ok((s * B.transpose() * X * A, X))
}

/// The weights and period of one LQR design.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrWeights {
    /// The diagonal of `Q` (paper: 13, 5, 5, 3).
    pub q_diag: [f64; 4],
    /// `R` (paper: 1).
    pub r: f64,
    /// The sampling period `T_s`, s (paper: 0.0005).
    pub ts: f64,
}

impl LqrWeights {
    /// The weights of section III-B: `Q = diag(13, 5, 5, 3)`, `R = 1`, `T_s = 0.0005 s`.
    pub const PAPER: LqrWeights = LqrWeights {
        q_diag: [13.0, 5.0, 5.0, 3.0],
        r: 1.0,
        ts: 0.0005,
    };
}

/// A local stabilizer `κ(x) = −K (x − A)` and its Lyapunov matrix `P`.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrDesign {
    /// The node it stabilizes.
    pub at: Equilibrium,
    /// `K` (row), for `u = −K (x − A)`.
    pub k: [f64; 4],
    /// `P`, the DARE solution, for `V(x) = (x − A)ᵀ P (x − A)`.
    pub p: Matrix4,
    /// The discretized model `A_d`, `B_d`.
    pub ad: Matrix4,
    /// The discretized input column.
    pub bd: InputVector,
    /// Closed-loop discrete poles, eigenvalues of `A_d − B_d K`.
    pub poles: Vec<Complex<f64>>,
}

impl LqrDesign {
    /// The largest modulus of the closed-loop poles (< 1 means stable).
    pub fn spectral_radius(&self) -> f64 {
        self.poles.iter().map(|z| z.norm()).fold(0.0, f64::max)
    }
}

/// Designs κ at `at` from θ: linearize (eq. 4/5), ZOH at `T_s`, discrete LQR.
pub fn design(theta: &Theta, at: Equilibrium, w: &LqrWeights) -> Result<LqrDesign, LqrError> {
    if !(w.ts > 0.0 && w.ts.is_finite()) {
        return Err(LqrError::BadWeights("period must be positive"));
    }
    let positive = |v: f64| v.is_finite() && v > 0.0;
    if !positive(w.r) || w.q_diag.iter().any(|q| !q.is_finite() || *q < 0.0) {
        return Err(LqrError::BadWeights("Q must be >= 0 and R > 0"));
    }
    let (f, g) = theta.linearize(at);
    let (ad, bd) = zoh(&f, &g, w.ts);
    let q = Matrix4::from_diagonal(&nalgebra::Vector4::from(w.q_diag));
    let r = SMatrix::<f64, 1, 1>::new(w.r);
    let (k, p) = dlqr(&ad, &bd, &q, &r)?;
    let closed = ad - bd * k;
    let poles = closed.complex_eigenvalues().iter().copied().collect();
    Ok(LqrDesign {
        at,
        k: [k[0], k[1], k[2], k[3]],
        p,
        ad,
        bd,
        poles,
    })
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // matrices compared entry by entry, as printed
mod tests {
    use super::*;
    use nalgebra::{Matrix2, Vector2};
    use pendubot_model::State;

    /// MATLAB's documented `dare` example: A = [−0.9 −0.3; 0.7 0.1], B = [1; 1],
    /// Q = diag(1, 3), R = 0.1 gives X = [4.7687 0.9438; 0.9438 3.2369].
    #[test]
    fn dare_matches_matlab_reference() {
        let a = Matrix2::new(-0.9, -0.3, 0.7, 0.1);
        let b = Vector2::new(1.0, 1.0);
        let q = Matrix2::new(1.0, 0.0, 0.0, 3.0);
        let r = SMatrix::<f64, 1, 1>::new(0.1);
        let x = dare(&a, &b, &q, &r).unwrap();
        let expected = Matrix2::new(4.7687, 0.9438, 0.9438, 3.2369);
        assert!((x - expected).abs().max() < 5e-5, "X = {x}");
    }

    #[test]
    fn zoh_of_a_double_integrator_is_exact() {
        let f = Matrix2::new(0.0, 1.0, 0.0, 0.0);
        let g = Vector2::new(0.0, 1.0);
        let (ad, bd) = zoh(&f, &g, 0.1);
        assert!((ad - Matrix2::new(1.0, 0.1, 0.0, 1.0)).abs().max() < 1e-14);
        assert!((bd - Vector2::new(0.005, 0.1)).abs().max() < 1e-14);
    }

    fn assert_printed(actual: f64, printed: &str, what: &str) {
        assert!(
            pendubot_model::matches_printed(actual, printed),
            "{what} = {actual} does not match printed {printed}"
        );
    }

    /// Three significant figures: |a − p| ≤ 0.5 in the third significant digit of p.
    fn assert_3sf(actual: f64, reference: f64, what: &str) {
        let tol = 0.5 * 10f64.powi(reference.abs().log10().floor() as i32 - 2);
        assert!(
            (actual - reference).abs() <= tol,
            "{what} = {actual} vs {reference} (3 s.f.)"
        );
    }

    #[test]
    fn reproduces_the_papers_k_u_and_p_u() {
        let d = design(&Theta::PAPER, Equilibrium::Upright, &LqrWeights::PAPER).unwrap();
        for (i, p) in ["-91.7", "-15.2", "-89.1", "-10.6"].iter().enumerate() {
            assert_printed(d.k[i], p, &format!("K_u[{i}]"));
        }
        // P_u to three significant figures, against the full DARE solution of the notes
        // (whose printed rounding in the paper is 10⁶ × [1.45 0.25 1.30 0.14; …]).
        #[rustfmt::skip]
        let p_u = [
            [1446590.0, 249952.0, 1299749.0, 140735.0],
            [249952.0, 43934.0, 226931.0, 24714.0],
            [1299749.0, 226931.0, 1191330.0, 127912.0],
            [140735.0, 24714.0, 127912.0, 13954.0],
        ];
        for i in 0..4 {
            for j in 0..4 {
                assert_3sf(d.p[(i, j)], p_u[i][j], &format!("P_u[{i}][{j}]"));
            }
        }
        // And to the digits the paper prints (10⁶ × two decimals).
        #[rustfmt::skip]
        let printed = [
            ["1.45", "0.25", "1.30", "0.14"],
            ["0.25", "0.04", "0.23", "0.02"],
            ["1.30", "0.23", "1.19", "0.13"],
            ["0.14", "0.02", "0.13", "0.01"],
        ];
        for i in 0..4 {
            for j in 0..4 {
                assert_printed(
                    d.p[(i, j)] / 1e6,
                    printed[i][j],
                    &format!("P_u[{i}][{j}]/1e6"),
                );
            }
        }
    }

    #[test]
    fn reproduces_the_papers_k_r_and_p_r() {
        let d = design(&Theta::PAPER, Equilibrium::Rest, &LqrWeights::PAPER).unwrap();
        for (i, p) in ["-6.68", "1.95", "-9.3", "-0.96"].iter().enumerate() {
            assert_printed(d.k[i], p, &format!("K_r[{i}]"));
        }
        #[rustfmt::skip]
        let p_r = [
            [100810.0, -762.2, 81924.0, -263.0],
            [-762.2, 3403.8, -3089.4, 1838.2],
            [81924.0, -3089.4, 90700.0, -1487.9],
            [-263.0, 1838.2, -1487.9, 1043.4],
        ];
        for i in 0..4 {
            for j in 0..4 {
                assert_3sf(d.p[(i, j)], p_r[i][j], &format!("P_r[{i}][{j}]"));
            }
        }
        #[rustfmt::skip]
        let printed = [
            ["10.1", "-0.08", "8.19", "-0.03"],
            ["-0.08", "0.34", "-0.31", "0.18"],
            ["8.19", "-0.31", "9.07", "-0.15"],
            ["-0.03", "0.18", "-0.15", "0.10"],
        ];
        for i in 0..4 {
            for j in 0..4 {
                assert_printed(
                    d.p[(i, j)] / 1e4,
                    printed[i][j],
                    &format!("P_r[{i}][{j}]/1e4"),
                );
            }
        }
    }

    /// Runs `x_{k+1} = A_d x_k + B_d u_k` with `u = sign · (−K x)` and returns the final norm.
    fn simulate_discrete(d: &LqrDesign, sign: f64, steps: usize) -> f64 {
        let k = nalgebra::RowVector4::from(d.k);
        let mut x = State::new(0.05, 0.0, -0.03, 0.1);
        for _ in 0..steps {
            let u = sign * -(k * x)[0];
            x = d.ad * x + d.bd * u;
        }
        x.norm()
    }

    #[test]
    fn closed_loop_is_stable_and_the_opposite_sign_is_not() {
        for at in [Equilibrium::Upright, Equilibrium::Rest] {
            let d = design(&Theta::PAPER, at, &LqrWeights::PAPER).unwrap();
            assert!(d.spectral_radius() < 1.0, "{at:?}: poles {:?}", d.poles);
            // 20 s of closed loop: converges; with u = +K x it diverges.
            assert!(
                simulate_discrete(&d, 1.0, 40_000) < 1e-3,
                "{at:?} did not converge"
            );
            let wrong = simulate_discrete(&d, -1.0, 40_000);
            assert!(
                wrong.is_nan() || wrong > 1.0,
                "{at:?}: wrong sign did not diverge"
            );
            let flipped = d.ad + d.bd * nalgebra::RowVector4::from(d.k);
            let rho = flipped
                .complex_eigenvalues()
                .iter()
                .map(|z| z.norm())
                .fold(0.0, f64::max);
            assert!(rho > 1.0, "{at:?}: opposite sign has spectral radius {rho}");
        }
    }

    #[test]
    fn rejects_bad_weights() {
        let w = LqrWeights {
            r: 0.0,
            ..LqrWeights::PAPER
        };
        assert!(matches!(
            design(&Theta::PAPER, Equilibrium::Upright, &w),
            Err(LqrError::BadWeights(_))
        ));
        let w = LqrWeights {
            ts: f64::NAN,
            ..LqrWeights::PAPER
        };
        assert!(design(&Theta::PAPER, Equilibrium::Upright, &w).is_err());
    }
}
