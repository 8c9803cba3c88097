//! The time-varying LQR that turns a recorded throw into a closed-loop one: the backward
//! discrete Riccati recursion along a nominal trajectory `x*(τ_k)`, `u*(τ_k)`.
//!
//! At each sample the model of eq. (1) is linearized at `(x*_k, u*_k)` (central differences of
//! `f`) and discretized by zero-order hold over `T_s`; then, from the terminal cost
//! `P_N = β · P_target` (the target node's Riccati matrix, scaled),
//!
//! ```text
//! K_k = (R + B_kᵀ P_{k+1} B_k)⁻¹ B_kᵀ P_{k+1} A_k
//! P_k = Q + A_kᵀ P_{k+1} (A_k − B_k K_k)
//! ```
//!
//! and the tracking law is `u = u*_k − K_k (x̂ − x*_k)` (see `pendubot_control::schedule`).
//!
//! The ZOH is the power series of `exp([[F, G], [0, 0]] T_s)` to fifth order: with
//! `‖F‖ T_s < 0.1` here its truncation error is below 1e-9, and it costs a few matrix products
//! instead of a Padé exponential per sample (a test compares it with [`crate::lqr::zoh`]).

use crate::lqr::LqrError;
use nalgebra::RowVector4;
use pendubot_model::{Matrix4, State, Theta};
pub use pendubot_model::{jacobian, zoh_series};

/// The weights of a time-varying LQR design along a throw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TvlqrWeights {
    /// `diag(Q)` per period.
    pub q: [f64; 4],
    /// `R`.
    pub r: f64,
    /// β: the terminal cost is `β · P_target`.
    pub terminal_scale: f64,
}

/// The gains `K_k` of the tracking law along `(xs, us)`, from the backward recursion with
/// terminal cost `terminal_scale · p_target`.
#[allow(non_snake_case)]
pub fn gains(
    theta: &Theta,
    xs: &[State],
    us: &[f64],
    ts: f64,
    w: &TvlqrWeights,
    p_target: &Matrix4,
) -> Result<Vec<RowVector4<f64>>, LqrError> {
    if xs.len() != us.len() || xs.is_empty() {
        return Err(LqrError::BadWeights(
            "trajectory lengths differ or are zero",
        ));
    }
    let ok = |v: f64, positive: bool| v.is_finite() && if positive { v > 0.0 } else { v >= 0.0 };
    if !ok(w.r, true) || w.q.iter().any(|q| !ok(*q, false)) || !ok(w.terminal_scale, false) {
        return Err(LqrError::BadWeights("Q ≥ 0, R > 0 and β ≥ 0 are required"));
    }
    let Q = Matrix4::from_diagonal(&nalgebra::Vector4::from(w.q));
    let mut P = p_target * w.terminal_scale;
    let mut out = vec![RowVector4::zeros(); xs.len()];
    for k in (0..xs.len()).rev() {
        let (F, G) = jacobian(theta, &xs[k], us[k]);
        let (A, B) = zoh_series(&F, &G, ts);
        let pb = P * B;
        let s = w.r + B.dot(&pb);
        if s.is_nan() || s <= 0.0 {
            return Err(LqrError::Singular("R + BᵀPB"));
        }
        let K = (pb.transpose() * A) / s;
        let next = Q + A.transpose() * P * (A - B * K);
        P = (next + next.transpose()) * 0.5;
        if !P.iter().all(|v| v.is_finite()) {
            return Err(LqrError::Residual(f64::INFINITY));
        }
        out[k] = K;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::{LqrWeights, design, zoh};
    use pendubot_model::Equilibrium;

    #[test]
    fn the_series_matches_the_pade_zoh() {
        let th = Theta::PAPER;
        for x in [
            Equilibrium::Upright.state(),
            State::new(1.0, 3.0, -2.0, 5.0),
        ] {
            let (f, g) = jacobian(&th, &x, 0.7);
            let (a1, b1) = zoh(&f, &g, 0.0005);
            let (a2, b2) = zoh_series(&f, &g, 0.0005);
            assert!((a1 - a2).norm() < 1e-10, "{}", (a1 - a2).norm());
            assert!((b1 - b2).norm() < 1e-12, "{}", (b1 - b2).norm());
        }
    }

    #[test]
    fn the_jacobian_matches_the_analytic_linearization() {
        let th = Theta::PAPER;
        for e in Equilibrium::ALL {
            let (f, g) = jacobian(&th, &e.state(), 0.0);
            let (fa, ga) = th.linearize(e);
            assert!((f - fa).norm() < 1e-5, "{e:?}");
            assert!((g - ga).norm() < 1e-6, "{e:?}");
        }
    }

    #[test]
    fn at_an_equilibrium_the_recursion_converges_to_the_lqr_gain() {
        // Sitting at A_u with the LQR's own weights and terminal cost P_u, every K_k is K_u.
        let th = Theta::PAPER;
        let d = design(&th, Equilibrium::Upright, &LqrWeights::PAPER).unwrap();
        let n = 200;
        let xs = vec![Equilibrium::Upright.state(); n];
        let us = vec![0.0; n];
        let w = TvlqrWeights {
            q: LqrWeights::PAPER.q_diag,
            r: LqrWeights::PAPER.r,
            terminal_scale: 1.0,
        };
        let k = gains(&th, &xs, &us, 0.0005, &w, &d.p).unwrap();
        for kk in [&k[0], &k[n - 1]] {
            for j in 0..4 {
                let rel = (kk[j] - d.k[j]).abs() / d.k[j].abs();
                assert!(rel < 1e-4, "K[{j}] = {} vs {}", kk[j], d.k[j]);
            }
        }
        // A weaker terminal cost gives a different (smaller) gain at the end.
        let w0 = TvlqrWeights {
            terminal_scale: 0.0,
            ..w
        };
        let k0 = gains(&th, &xs, &us, 0.0005, &w0, &d.p).unwrap();
        let k_u_norm = d.k.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(k0[n - 1].norm() < 0.1 * k_u_norm);
        assert!(gains(&th, &xs, &us[..3], 0.0005, &w, &d.p).is_err());
    }
}
