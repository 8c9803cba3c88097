//! The feedback laws of section III: κ_u and κ_r (III-B), κ0 (III-D) and the partial feedback
//! linearization with a PD outer loop (III-C, eq. 8 corrected) used to design the throws.
//!
//! Units: rad, rad/s, N·m. All methods are allocation-free and may run in the loop.

use nalgebra::{RowVector4, Vector2};
use pendubot_model::{Equilibrium, Matrix4, State, Theta, delta};

/// A local stabilizer `κ(x) = −K (x − A)` with its Lyapunov function `V(x) = (x − A)ᵀ P (x − A)`
/// (section III-B; `x − A` wrapped). κ_u is the one at `A_u`, κ_r the one at `A_r`.
///
/// Not in the paper: κ_u may add a compensation of the Coulomb friction the model knows
/// ([`FrictionCompensation`], docs/deviations.md "κ_u under Coulomb friction"); with zero
/// amplitudes (the default) the law is the paper's.
#[derive(Debug, Clone, PartialEq)]
pub struct Stabilizer {
    /// The node `A` it stabilizes.
    pub at: Equilibrium,
    /// `K` (the paper's `K_u`, `K_r` as a row).
    pub k: RowVector4<f64>,
    /// `P` (the paper's `P_u`, `P_r`).
    pub p: Matrix4,
    /// The Coulomb friction compensation ([`FrictionCompensation::OFF`]: none).
    pub friction: FrictionCompensation,
    a: State,
}

/// The compensation of Coulomb friction `ĉ_i sign(φ̇_i)` that the model knows, added to a
/// stabilizer: `u_f(x̂) = a1 s(φ̇1) − a2 s(φ̇2)`, `s(v) = tanh(v / ε)`, on x̂'s velocities.
///
/// The amplitudes come from `pendubot design lqr` (`pendubot_design::friction`): `a1` cancels
/// joint 1's friction together with the offset it leaves in the observer's estimate; `a2`
/// moves κ_u's target, for joint 2 sliding, to the static balance of link 2 against its
/// friction with link 1 at A (without it the LQR meets 0.03 N·m on joint 2 with an offset of
/// about 1 rad along φ1 = −φ2, its weakest direction).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionCompensation {
    /// `[a1, a2]`, N·m.
    pub amplitude_nm: [f64; 2],
    /// `ε`, rad/s (> 0).
    pub epsilon_rad_s: f64,
}

impl FrictionCompensation {
    /// No compensation: the paper's law.
    pub const OFF: FrictionCompensation = FrictionCompensation {
        amplitude_nm: [0.0, 0.0],
        epsilon_rad_s: 0.05,
    };

    /// `u_f(x)`, N·m (0 when both amplitudes are 0).
    #[inline]
    pub fn u(&self, x: &State) -> f64 {
        let [a1, a2] = self.amplitude_nm;
        if a1 == 0.0 && a2 == 0.0 {
            return 0.0;
        }
        let e = self.epsilon_rad_s;
        a1 * (x[1] / e).tanh() - a2 * (x[3] / e).tanh()
    }
}

impl Stabilizer {
    /// Builds κ at `at` from its gain `K` and Lyapunov matrix `P` (no friction compensation).
    pub fn new(at: Equilibrium, k: [f64; 4], p: Matrix4) -> Stabilizer {
        Stabilizer {
            at,
            k: RowVector4::from(k),
            p,
            friction: FrictionCompensation::OFF,
            a: at.state(),
        }
    }

    /// The same stabilizer with the friction compensation `friction`.
    pub fn with_friction(mut self, friction: FrictionCompensation) -> Stabilizer {
        self.friction = friction;
        self
    }

    /// `κ(x) = −K (x − A) + u_f(x)` (`u_f` = 0 without friction compensation).
    #[inline]
    pub fn u(&self, x: &State) -> f64 {
        -(self.k * delta(x, &self.a))[0] + self.friction.u(x)
    }

    /// `V(x) = (x − A)ᵀ P (x − A)`: V_u for κ_u, V_r for κ_r.
    #[inline]
    pub fn v(&self, x: &State) -> f64 {
        let d = delta(x, &self.a);
        d.dot(&(self.p * d))
    }
}

/// The bootstrap controller `κ0(x) = −λ ⟨∇W_r(x), g_e(x)⟩` (section III-D).
///
/// Since the velocity block of `g_e` is `N⁻¹ e1` and `∂W_r/∂φ̇ = N φ̇`, this equals `−λ φ̇1`;
/// it is computed here from its definition and the identity is a test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    /// λ > 0 (paper: 0.2).
    pub lambda: f64,
}

impl Bootstrap {
    /// `∇W_r(x)`, analytic: `∂W_r/∂φ = ∂K/∂φ + ∂U_r/∂φ`, `∂W_r/∂φ̇ = N(φ) φ̇`.
    pub fn grad_w_r(theta: &Theta, x: &State) -> State {
        let (dphi1, dphi2) = (x[1], x[3]);
        let g = theta.gravity;
        // ∂K/∂φ2 = ½ φ̇ᵀ (∂N/∂φ2) φ̇ with ∂N/∂φ2 = −θ3 sin φ2 [[2, 1], [1, 0]].
        let dk_dphi2 = -theta.theta3 * x[2].sin() * (dphi1 * dphi1 + dphi1 * dphi2);
        let s12 = (x[0] + x[2]).sin();
        let du_dphi1 = -g * theta.theta4 * x[0].sin() - g * theta.theta5 * s12;
        let du_dphi2 = -g * theta.theta5 * s12;
        let m = theta.n(x[2]) * Vector2::new(dphi1, dphi2);
        State::new(du_dphi1, m[0], dk_dphi2 + du_dphi2, m[1])
    }

    /// `κ0(x) = −λ ⟨∇W_r(x), g_e(x)⟩`.
    #[inline]
    pub fn u(&self, theta: &Theta, x: &State) -> f64 {
        -self.lambda * Self::grad_w_r(theta, x).dot(&theta.g_e(x))
    }
}

/// Partial feedback linearization of link 1 (section III-C, eq. 6–8 with erratum 2):
/// `u = N̄11 v + Ō11 φ̇1 + Ō12 φ̇2 + P̄1 + Q̄1` gives `φ̈1 = v`.
///
/// Here `Ō11 φ̇1 + Ō12 φ̇2` is the first row of `O φ̇` reduced by `N12/N22` times the second row,
/// `P̄1 = P1 − N12 P2 / N22` and `Q̄1 = Q1 − N12 Q2 / N22`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pfl {
    /// The model the linearization is computed from.
    pub theta: Theta,
}

impl Pfl {
    /// The torque that makes `φ̈1 = v` on the model.
    #[allow(non_snake_case)]
    pub fn u(&self, x: &State, v: f64) -> f64 {
        let th = &self.theta;
        let N = th.n(x[2]);
        let O = th.o(x[2], x[1], x[3]);
        let P = th.p(x[0], x[2]);
        let Q = th.q(x[1], x[3]);
        let r = N[(0, 1)] / N[(1, 1)];
        let n11_bar = N[(0, 0)] - r * N[(1, 0)];
        let o11_bar = O[(0, 0)] - r * O[(1, 0)];
        let o12_bar = O[(0, 1)] - r * O[(1, 1)];
        let p1_bar = P[0] - r * P[1];
        let q1_bar = Q[0] - r * Q[1];
        n11_bar * v + o11_bar * x[1] + o12_bar * x[3] + p1_bar + q1_bar
    }
}

/// The PD outer loop of section III-C: `v = J^D (φ̇* − φ̇1) + J^P (φ* − φ1)`.
///
/// `φ1` is used unwrapped here: a throw is designed from a known start, with the reference
/// `φ*` chosen on the side the link should swing to (for example `φ* = 0` from `φ1 = π`
/// swings through the left, `φ* = 2π` through the right).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PdThrow {
    /// `J^P`, 1/s².
    pub jp: f64,
    /// `J^D`, 1/s.
    pub jd: f64,
    /// `φ*`, rad.
    pub phi_ref: f64,
    /// `φ̇*`, rad/s.
    pub dphi_ref: f64,
}

impl PdThrow {
    /// `v` for the PFL inner loop.
    #[inline]
    pub fn v(&self, x: &State) -> f64 {
        self.jd * (self.dphi_ref - x[1]) + self.jp * (self.phi_ref - x[0])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_model::wrap_angle;

    #[test]
    fn kappa0_equals_minus_lambda_dphi1() {
        let th = Theta::PAPER;
        let k0 = Bootstrap { lambda: 0.2 };
        for x in [
            State::new(0.3, 1.5, -2.0, 4.0),
            State::new(3.0, -5.0, 1.0, 0.1),
            State::new(-1.2, 0.0, 2.9, -3.3),
        ] {
            assert!((k0.u(&th, &x) + 0.2 * x[1]).abs() < 1e-12, "x = {x}");
        }
    }

    #[test]
    fn grad_w_r_matches_finite_differences() {
        let th = Theta::PAPER;
        let x = State::new(0.7, 1.1, -2.3, 0.4);
        let g = Bootstrap::grad_w_r(&th, &x);
        for i in 0..4 {
            let mut xp = x;
            let mut xm = x;
            xp[i] += 1e-6;
            xm[i] -= 1e-6;
            let num = (th.w_r(&xp) - th.w_r(&xm)) / 2e-6;
            assert!(
                (g[i] - num).abs() < 1e-7,
                "component {i}: {} vs {num}",
                g[i]
            );
        }
    }

    #[test]
    fn kappa0_dissipates_energy() {
        let th = Theta::PAPER;
        let x = State::new(0.7, 1.1, -2.3, 0.4);
        let k0 = Bootstrap { lambda: 0.2 };
        let dw = Bootstrap::grad_w_r(&th, &x).dot(&th.f(&x, k0.u(&th, &x)));
        let dw0 = Bootstrap::grad_w_r(&th, &x).dot(&th.f(&x, 0.0));
        assert!(dw < dw0 && dw0 < 0.0);
    }

    #[test]
    fn pfl_linearizes_link_one() {
        let th = Theta::PAPER;
        let pfl = Pfl { theta: th };
        for (x, v) in [
            (State::new(0.3, 1.5, -2.0, 4.0), 12.0),
            (State::new(3.0, -5.0, 1.0, 0.1), -40.0),
        ] {
            let u = pfl.u(&x, v);
            let a = th.f(&x, u);
            assert!((a[1] - v).abs() < 1e-9, "φ̈1 = {} for v = {v}", a[1]);
        }
    }

    #[test]
    fn stabilizer_wraps_angles() {
        let k = Stabilizer::new(Equilibrium::Rest, [1.0, 0.0, 0.0, 0.0], Matrix4::identity());
        let near = State::new(-std::f64::consts::PI + 0.1, 0.0, 0.0, 0.0);
        assert!((k.u(&near) + 0.1).abs() < 1e-12);
        assert!((k.v(&near) - 0.01).abs() < 1e-12);
        let up = Stabilizer::new(
            Equilibrium::Upright,
            [0.0, 0.0, 1.0, 0.0],
            Matrix4::identity(),
        );
        let x = State::new(0.0, 0.0, wrap_angle(2.0 * std::f64::consts::PI - 0.2), 0.0);
        assert!((up.u(&x) - 0.2).abs() < 1e-12);
    }

    #[test]
    fn friction_compensation_adds_its_amplitudes_with_the_velocities_sign() {
        let k = Stabilizer::new(
            Equilibrium::Upright,
            [-90.0, -15.0, -89.0, -10.0],
            Matrix4::identity(),
        );
        let x = State::new(0.01, 0.3, -0.02, -0.4);
        let plain = k.u(&x);
        let f = FrictionCompensation {
            amplitude_nm: [0.4, 4.0],
            epsilon_rad_s: 0.05,
        };
        let with = k.clone().with_friction(f);
        // Sliding well beyond ε: a1 in φ̇1's direction, a2 against φ̇2's.
        let added = with.u(&x) - plain;
        assert!(
            (added - (0.4 * (6.0f64).tanh() + 4.0 * (8.0f64).tanh())).abs() < 1e-12,
            "{added}"
        );
        assert!(added > 4.39, "{added}");
        // At rest it adds nothing, and the default adds nothing anywhere.
        let rest = State::new(0.01, 0.0, -0.02, 0.0);
        assert_eq!(with.u(&rest), k.u(&rest));
        assert_eq!(FrictionCompensation::OFF.u(&x), 0.0);
        // V is the paper's either way.
        assert_eq!(with.v(&x), k.v(&x));
    }
}
