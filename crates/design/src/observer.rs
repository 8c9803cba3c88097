//! The observer gain L of `x̂' = f(x̂, u) + L (y − ŷ)` (section III-E) as a steady-state Kalman
//! gain of the linearization, like the paper's ("the solution to the algebraic Riccati equation
//! associated to the Kalman estimator"): process noise of intensity `q_vel` on both joint
//! accelerations, measurement noise `r` on both angles. It is computed by duality with the
//! discrete LQR on the ZOH model at `T_s` and scaled back to continuous time (`L = L_d / T_s`),
//! which is accurate because the poles are far below the Nyquist rate.
//!
//! One L serves all four equilibria; [`error_poles`] checks it at each of them.

use crate::lqr::{LqrError, dlqr, zoh};
use nalgebra::{Complex, Matrix2, Matrix4, SMatrix, Vector4};
use pendubot_control::observer::ObserverGain;
use pendubot_model::{Equilibrium, Theta};

/// `C`: the measured outputs φ1 and φ2.
pub fn c_matrix() -> SMatrix<f64, 2, 4> {
    let mut c = SMatrix::<f64, 2, 4>::zeros();
    c[(0, 0)] = 1.0;
    c[(1, 2)] = 1.0;
    c
}

/// L (rows as in the configuration) from the linearization at `at`.
pub fn design_l(
    theta: &Theta,
    at: Equilibrium,
    ts: f64,
    q_vel: f64,
    r: f64,
) -> Result<ObserverGain, LqrError> {
    if !(q_vel > 0.0 && r > 0.0) {
        return Err(LqrError::BadWeights("q_vel and r must be positive"));
    }
    let (f, g) = theta.linearize(at);
    let (ad, _) = zoh(&f, &g, ts);
    let q = Matrix4::from_diagonal(&Vector4::new(0.0, q_vel, 0.0, q_vel));
    let rr = Matrix2::identity() * r;
    let (k, _) = dlqr(&ad.transpose(), &c_matrix().transpose(), &q, &rr)?;
    Ok(k.transpose() / ts)
}

/// The eigenvalues of the error dynamics `F − L C` at an equilibrium.
pub fn error_poles(theta: &Theta, at: Equilibrium, l: &ObserverGain) -> Vec<Complex<f64>> {
    let (f, _) = theta.linearize(at);
    (f - l * c_matrix())
        .complex_eigenvalues()
        .iter()
        .copied()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_control::observer::{L_PAPER, gain_from_rows};

    #[test]
    fn the_kalman_gain_is_stable_at_all_equilibria_and_faster_than_the_papers() {
        let th = Theta::PAPER;
        let l = design_l(&th, Equilibrium::Upright, 0.0005, 1.0, 1.0).unwrap();
        let paper = gain_from_rows(&L_PAPER);
        let slowest = |l: &ObserverGain| {
            Equilibrium::ALL
                .iter()
                .flat_map(|e| error_poles(&th, *e, l))
                .map(|z| z.re)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        assert!(slowest(&paper) < 0.0 && slowest(&paper) > -7.0);
        let s = slowest(&l);
        assert!(s < -30.0, "slowest error pole {s}");
        // More measurement noise: a slower observer.
        let slow = design_l(&th, Equilibrium::Upright, 0.0005, 1.0, 5.0).unwrap();
        assert!(slowest(&slow) > s);
        assert!(design_l(&th, Equilibrium::Upright, 0.0005, 1.0, 0.0).is_err());
    }
}
