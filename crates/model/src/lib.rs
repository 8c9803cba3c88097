//! The pendubot plant: the Euler–Lagrange model of eq. (1) of the paper, its energies, its
//! linearization at the four equilibria, a fixed-step RK4 integrator and angle wrapping.
//!
//! # Conventions (the one place they are written down)
//!
//! * State `x = [φ1, φ̇1, φ2, φ̇2]` ([`State`]). φ1 is the absolute angle of link 1 measured
//!   **from upright**, counter-clockwise positive; φ2 is the angle of link 2 **relative to
//!   link 1**. Units are SI throughout: rad, rad/s, N·m, s.
//! * Equilibria ([`Equilibrium`]): `A_u = (0,0,0,0)`, `A_r = (π,0,0,0)`, `A_ru = (π,0,π,0)`,
//!   `A_ur = (0,0,π,0)`.
//! * Angles live on the circle. Every difference `x − A` used by a feedback law, a Lyapunov
//!   function or a set test wraps the two angle components into `[−π, π)`: use [`delta`].
//! * The gravity vector is the corrected one of `docs/conventions.md` (erratum 1):
//!   `P(φ) = [−θ4 γ sin φ1 − θ5 γ sin(φ1+φ2); −θ5 γ sin(φ1+φ2)]`.
//!
//! # Real-time contract
//!
//! Everything here works on fixed-size nalgebra types, allocates nothing and never panics on
//! finite input, so it may be called from the control loop.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

mod config_error;
mod physical;
mod theta_range;
pub use config_error::ConfigError;
pub use physical::{ATAN_FRICTION_SLOPE, PHYSICAL_KEYS, Physical};
pub use theta_range::{MAX_GRAVITY, MAX_THETA, THETA_KEYS};

use nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use std::f64::consts::PI;

/// The state `x = [φ1, φ̇1, φ2, φ̇2]`.
pub type State = SVector<f64, 4>;
/// A 4×4 matrix on the state (linearizations, Lyapunov matrices).
pub type Matrix4 = SMatrix<f64, 4, 4>;
/// The input column of a linearization, `G = ∂f/∂u`.
pub type InputVector = SVector<f64, 4>;

/// The control period of the paper, `T_s = 0.0005 s` (section III).
pub const TS_PAPER: f64 = 0.0005;

/// `(sin a, cos a)` to within 2 ulp of the correctly rounded values (absolute error below
/// 3e-16 for |a| < 10⁶; a test checks against the C library), several times faster than the
/// C library's `sin` and `cos`: the model evaluates four of these per `f(x, u)` and the
/// simulator calls `f` 16 times a period, so they were half of a simulation's time.
///
/// Method: `a = k π/2 + r` with `k` the nearest integer and `|r| ≤ π/4`, `r` computed with
/// π/2 split in three parts (Cody–Waite; `k · P1` is exact for |k| < 2²⁰), then the Taylor
/// series of sin to r¹⁷ and of cos to r¹⁸ (truncation error below 1e-19 on |r| ≤ π/4), and
/// the quadrant from `k mod 4`. Outside |a| < 10⁶, and for non-finite `a`, the C library.
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    const P1: f64 = 1.5707963267341256;
    const P2: f64 = 6.077100506303966e-11;
    const P3: f64 = 2.0222662487959506e-21;
    if a.is_nan() || a.abs() >= 1.0e6 {
        return (a.sin(), a.cos());
    }
    let k = round_small(a * std::f64::consts::FRAC_2_PI);
    let r = ((a - k * P1) - k * P2) - k * P3;
    let (s, c) = sin_cos_kernel(r);
    match (k as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `sin a` (see [`sin_cos`]).
#[inline]
pub fn sin(a: f64) -> f64 {
    sin_cos(a).0
}

/// `cos a` (see [`sin_cos`]).
#[inline]
pub fn cos(a: f64) -> f64 {
    sin_cos(a).1
}

/// The nearest integer to `v` (ties to even) for |v| < 2⁵¹, without a library call.
#[inline(always)]
fn round_small(v: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵²
    (v + MAGIC) - MAGIC
}

/// sin and cos of `r`, |r| ≤ π/4: Taylor series in Horner form.
#[inline(always)]
fn sin_cos_kernel(r: f64) -> (f64, f64) {
    // 1/n! for n = 3, 5, …, 17 (sin) and n = 2, 4, …, 18 (cos), signs alternating.
    const S3: f64 = -1.0 / 6.0;
    const S5: f64 = 1.0 / 120.0;
    const S7: f64 = -1.0 / 5040.0;
    const S9: f64 = 1.0 / 362_880.0;
    const S11: f64 = -1.0 / 39_916_800.0;
    const S13: f64 = 1.0 / 6_227_020_800.0;
    const S15: f64 = -1.0 / 1_307_674_368_000.0;
    const S17: f64 = 1.0 / 355_687_428_096_000.0;
    const C2: f64 = -0.5;
    const C4: f64 = 1.0 / 24.0;
    const C6: f64 = -1.0 / 720.0;
    const C8: f64 = 1.0 / 40_320.0;
    const C10: f64 = -1.0 / 3_628_800.0;
    const C12: f64 = 1.0 / 479_001_600.0;
    const C14: f64 = -1.0 / 87_178_291_200.0;
    const C16: f64 = 1.0 / 20_922_789_888_000.0;
    const C18: f64 = -1.0 / 6_402_373_705_728_000.0;
    // Estrin's scheme: a shorter dependency chain than Horner's (the kernel is latency-bound).
    let z = r * r;
    let z2 = z * z;
    let z4 = z2 * z2;
    let ps = (S3 + z * S5) + z2 * (S7 + z * S9) + z4 * ((S11 + z * S13) + z2 * (S15 + z * S17));
    let pc = (C4 + z * C6) + z2 * (C8 + z * C10) + z4 * ((C12 + z * C14) + z2 * (C16 + z * C18));
    let s = r + (r * z) * ps;
    let c = 1.0 + z * C2 + z2 * pc;
    (s, c)
}

/// The model parameters θ1..θ7 of eq. (1) and the gravity γ.
///
/// `θ1 = m1 a1² + m2 l1² + I1`, `θ2 = m1 a2² + I2`, `θ3 = m2 l1 a2`, `θ4 = m1 a1 + m2 l1`,
/// `θ5 = m2 a2`, `θ6 = ν1`, `θ7 = ν2` (section II).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Theta {
    pub theta1: f64,
    pub theta2: f64,
    pub theta3: f64,
    pub theta4: f64,
    pub theta5: f64,
    pub theta6: f64,
    pub theta7: f64,
    /// γ, the gravitational acceleration in m/s².
    pub gravity: f64,
}

impl Theta {
    /// The parameters identified in section III-A of the paper, with γ = 9.81 m/s².
    pub const PAPER: Theta = Theta {
        theta1: 0.0266,
        theta2: 0.0092,
        theta3: 0.0074,
        theta4: 0.1803,
        theta5: 0.0634,
        theta6: 0.0130,
        theta7: 0.0042,
        gravity: 9.81,
    };

    /// θ1..θ7 as an array (index 0 is θ1).
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.theta1,
            self.theta2,
            self.theta3,
            self.theta4,
            self.theta5,
            self.theta6,
            self.theta7,
        ]
    }

    /// Builds θ from an array (index 0 is θ1) and γ.
    pub fn from_array(t: [f64; 7], gravity: f64) -> Theta {
        Theta {
            theta1: t[0],
            theta2: t[1],
            theta3: t[2],
            theta4: t[3],
            theta5: t[4],
            theta6: t[5],
            theta7: t[6],
            gravity,
        }
    }

    /// `N(φ)`: the inertia matrix of eq. (1).
    pub fn n(&self, phi2: f64) -> Matrix2<f64> {
        let c2 = cos(phi2);
        let n12 = self.theta2 + self.theta3 * c2;
        Matrix2::new(
            self.theta1 + self.theta2 + 2.0 * self.theta3 * c2,
            n12,
            n12,
            self.theta2,
        )
    }

    /// `O(φ, φ̇)`: the Coriolis and centrifugal matrix of eq. (1).
    pub fn o(&self, phi2: f64, dphi1: f64, dphi2: f64) -> Matrix2<f64> {
        let s = self.theta3 * sin(phi2);
        Matrix2::new(-s * dphi2, -s * dphi2 - s * dphi1, s * dphi1, 0.0)
    }

    /// `P(φ)`: the gravity vector, the gradient of `U(φ) = θ4 γ cos φ1 + θ5 γ cos(φ1+φ2)`
    /// (eq. 1 corrected, erratum 1 in `docs/conventions.md`).
    pub fn p(&self, phi1: f64, phi2: f64) -> Vector2<f64> {
        let s12 = self.gravity * self.theta5 * sin(phi1 + phi2);
        Vector2::new(-self.gravity * self.theta4 * sin(phi1) - s12, -s12)
    }

    /// `Q(φ̇) = [θ6 φ̇1; θ7 φ̇2]`: viscous friction of eq. (1).
    pub fn q(&self, dphi1: f64, dphi2: f64) -> Vector2<f64> {
        Vector2::new(self.theta6 * dphi1, self.theta7 * dphi2)
    }

    /// The joint accelerations `φ̈ = N⁻¹ (R − O φ̇ − P − Q) + N⁻¹ [d1; d2]` of eq. (1), with an
    /// optional external torque `d` on each joint (disturbances in the simulator).
    #[inline]
    pub fn accelerations(&self, x: &State, u: f64, d: Vector2<f64>) -> Vector2<f64> {
        let (phi1, dphi1, phi2, dphi2) = (x[0], x[1], x[2], x[3]);
        let (s1, c1) = sin_cos(phi1);
        let (s2, c2) = sin_cos(phi2);
        // sin(φ1 + φ2) from the two: one trigonometric evaluation fewer.
        let s12_unit = s1 * c2 + c1 * s2;
        let th = self;
        // N, O φ̇, P and Q written out (same as the methods above, fused for speed).
        let n11 = th.theta1 + th.theta2 + 2.0 * th.theta3 * c2;
        let n12 = th.theta2 + th.theta3 * c2;
        let n22 = th.theta2;
        let s = th.theta3 * s2;
        let o_dphi1 = -s * dphi2 * dphi1 + (-s * dphi2 - s * dphi1) * dphi2;
        let o_dphi2 = s * dphi1 * dphi1;
        let s12 = th.gravity * th.theta5 * s12_unit;
        let p1 = -th.gravity * th.theta4 * s1 - s12;
        let p2 = -s12;
        let r1 = u + d[0] - o_dphi1 - p1 - th.theta6 * dphi1;
        let r2 = d[1] - o_dphi2 - p2 - th.theta7 * dphi2;
        let inv_det = 1.0 / (n11 * n22 - n12 * n12);
        Vector2::new(
            (n22 * r1 - n12 * r2) * inv_det,
            (n11 * r2 - n12 * r1) * inv_det,
        )
    }

    /// `f(x, u)`: the state equation (2) built from eq. (1).
    #[inline]
    pub fn f(&self, x: &State, u: f64) -> State {
        self.f_disturbed(x, u, Vector2::zeros())
    }

    /// `f(x, u)` with an external torque `d` on each joint (for the simulated board).
    #[inline]
    pub fn f_disturbed(&self, x: &State, u: f64, d: Vector2<f64>) -> State {
        let a = self.accelerations(x, u, d);
        State::new(x[1], a[0], x[3], a[1])
    }

    /// `g_e(x) = ∂f/∂u`: the input vector field, `[0, (N⁻¹ e1)_1, 0, (N⁻¹ e1)_2]`.
    pub fn g_e(&self, x: &State) -> State {
        let n = self.n(x[2]);
        let det = n[(0, 0)] * n[(1, 1)] - n[(0, 1)] * n[(1, 0)];
        State::new(0.0, n[(1, 1)] / det, 0.0, -n[(1, 0)] / det)
    }

    /// `K(x) = ½ φ̇ᵀ N(φ) φ̇`: kinetic energy (section III-A).
    pub fn kinetic(&self, x: &State) -> f64 {
        let v = Vector2::new(x[1], x[3]);
        0.5 * v.dot(&(self.n(x[2]) * v))
    }

    /// `U_r(x) = θ4 γ (cos φ1 + 1) + θ5 γ (cos(φ1+φ2) + 1)`: potential energy relative to
    /// `A_r` (section III-A).
    pub fn u_r(&self, x: &State) -> f64 {
        self.gravity * (self.theta4 * (cos(x[0]) + 1.0) + self.theta5 * (cos(x[0] + x[2]) + 1.0))
    }

    /// `U_ur(x)`: potential energy relative to `A_ur`, `θ4 γ (cos φ1 − 1) + θ5 γ (cos(φ1+φ2) + 1)`
    /// (section III-C.2).
    pub fn u_ur(&self, x: &State) -> f64 {
        self.gravity * (self.theta4 * (cos(x[0]) - 1.0) + self.theta5 * (cos(x[0] + x[2]) + 1.0))
    }

    /// `U_ru(x)`: potential energy relative to `A_ru`, `θ4 γ (cos φ1 + 1) + θ5 γ (cos(φ1+φ2) − 1)`
    /// (section III-C.2).
    pub fn u_ru(&self, x: &State) -> f64 {
        self.gravity * (self.theta4 * (cos(x[0]) + 1.0) + self.theta5 * (cos(x[0] + x[2]) - 1.0))
    }

    /// `W_r(x) = K(x) + U_r(x)`: total energy relative to `A_r` (section III-D).
    pub fn w_r(&self, x: &State) -> f64 {
        self.kinetic(x) + self.u_r(x)
    }

    /// `W_ur(x) = K(x) + U_ur(x)` (section III-C.2).
    pub fn w_ur(&self, x: &State) -> f64 {
        self.kinetic(x) + self.u_ur(x)
    }

    /// `W_ru(x) = K(x) + U_ru(x)` (section III-C.2).
    pub fn w_ru(&self, x: &State) -> f64 {
        self.kinetic(x) + self.u_ru(x)
    }

    /// `(F, G)`: the linearization `ẋ ≈ F (x − A) + G u` of eq. (2) at an equilibrium,
    /// analytic (eq. 4 at `A_u`, eq. 5 at `A_r`).
    ///
    /// At an equilibrium `φ̇ = 0` and `P(φ) = 0`, so the derivative of `N⁻¹` multiplies zero and
    /// the quadratic Coriolis terms drop out: `∂φ̈/∂φ = −N⁻¹ ∂P/∂φ`, `∂φ̈/∂φ̇ = −N⁻¹ diag(θ6, θ7)`.
    #[allow(non_snake_case)]
    pub fn linearize(&self, at: Equilibrium) -> (Matrix4, InputVector) {
        jacobian(self, &at.state(), 0.0)
    }
}

/// `(F, G) = (∂f/∂x, ∂f/∂u)` at `(x, u)`, the exact derivatives of eq. (2) built from eq. (1).
///
/// With `r = R − O φ̇ − P − Q` the right-hand side of eq. (1), `φ̈ = N⁻¹ r` and, for each
/// coordinate `z`, `∂φ̈/∂z = N⁻¹ (∂r/∂z − (∂N/∂z) φ̈)`; `N` depends on `φ2` alone. (The
/// planner linearizes every knot of every iteration with it: analytic, it costs about a
/// fifth of the nine evaluations of `f` that central differences took, issue 24.)
#[allow(non_snake_case)]
pub fn jacobian(theta: &Theta, x: &State, u: f64) -> (Matrix4, InputVector) {
    let th = theta;
    let (dphi1, dphi2) = (x[1], x[3]);
    let (s1, c1) = sin_cos(x[0]);
    let (s2, c2) = sin_cos(x[2]);
    let c12 = c1 * c2 - s1 * s2;
    let a = th.accelerations(x, u, Vector2::zeros());
    let n11 = th.theta1 + th.theta2 + 2.0 * th.theta3 * c2;
    let n12 = th.theta2 + th.theta3 * c2;
    let n22 = th.theta2;
    let inv_det = 1.0 / (n11 * n22 - n12 * n12);
    // N⁻¹ v.
    let solve = |v1: f64, v2: f64| {
        (
            (n22 * v1 - n12 * v2) * inv_det,
            (n11 * v2 - n12 * v1) * inv_det,
        )
    };
    let s = th.theta3 * s2;
    let g5 = th.gravity * th.theta5 * c12;
    // ∂r/∂φ1, ∂r/∂φ2 (with −(∂N/∂φ2) φ̈, ∂N/∂φ2 = −θ3 sin φ2 [[2, 1], [1, 0]]), ∂r/∂φ̇1, ∂r/∂φ̇2.
    let d_phi1 = solve(th.gravity * th.theta4 * c1 + g5, g5);
    let dn_a = (s * (2.0 * a[0] + a[1]), s * a[0]);
    let d_phi2 = solve(
        th.theta3 * c2 * (2.0 * dphi1 * dphi2 + dphi2 * dphi2) + g5 + dn_a.0,
        -th.theta3 * c2 * dphi1 * dphi1 + g5 + dn_a.1,
    );
    let d_dphi1 = solve(2.0 * s * dphi2 - th.theta6, -2.0 * s * dphi1);
    let d_dphi2 = solve(2.0 * s * (dphi1 + dphi2), -th.theta7);
    let d_u = solve(1.0, 0.0);
    #[rustfmt::skip]
    let F = Matrix4::new(
        0.0,       1.0,        0.0,       0.0,
        d_phi1.0,  d_dphi1.0,  d_phi2.0,  d_dphi2.0,
        0.0,       0.0,        0.0,       1.0,
        d_phi1.1,  d_dphi1.1,  d_phi2.1,  d_dphi2.1,
    );
    (F, InputVector::new(0.0, d_u.0, 0.0, d_u.1))
}

/// `(A_d, B_d)`: the ZOH discretization of `(F, G)` over `ts`, by the fifth-order series.
#[allow(non_snake_case)]
pub fn zoh_series(F: &Matrix4, G: &InputVector, ts: f64) -> (Matrix4, InputVector) {
    // A = Σ (F ts)^n / n!, B = Σ (F ts)^n / (n+1)! · G ts.
    let Ft = F * ts;
    let mut term = Matrix4::identity();
    let mut a = Matrix4::identity();
    let mut b_sum = Matrix4::identity();
    let mut fact = 1.0;
    for n in 1..=5 {
        term *= Ft;
        fact *= f64::from(n);
        a += term / fact;
        b_sum += term / (fact * f64::from(n + 1));
    }
    (a, b_sum * G * ts)
}

/// The four equilibria of the pendubot (section II).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Equilibrium {
    /// `A_u = (0, 0, 0, 0)`: both links up.
    Upright,
    /// `A_r = (π, 0, 0, 0)`: both links resting.
    Rest,
    /// `A_ur = (0, 0, π, 0)`: link 1 up, link 2 hanging down.
    UpRest,
    /// `A_ru = (π, 0, π, 0)`: link 1 hanging down, link 2 up.
    RestUp,
}

impl Equilibrium {
    /// All four, in the order u, r, ur, ru.
    pub const ALL: [Equilibrium; 4] = [
        Equilibrium::Upright,
        Equilibrium::Rest,
        Equilibrium::UpRest,
        Equilibrium::RestUp,
    ];

    /// The equilibrium as a state.
    pub fn state(self) -> State {
        match self {
            Equilibrium::Upright => State::new(0.0, 0.0, 0.0, 0.0),
            Equilibrium::Rest => State::new(PI, 0.0, 0.0, 0.0),
            Equilibrium::UpRest => State::new(0.0, 0.0, PI, 0.0),
            Equilibrium::RestUp => State::new(PI, 0.0, PI, 0.0),
        }
    }

    /// The short name used on the command line: `upright`, `rest`, `ur`, `ru`.
    pub fn name(self) -> &'static str {
        match self {
            Equilibrium::Upright => "upright",
            Equilibrium::Rest => "rest",
            Equilibrium::UpRest => "ur",
            Equilibrium::RestUp => "ru",
        }
    }

    /// Parses a command-line name (see [`Equilibrium::name`]).
    pub fn from_name(s: &str) -> Option<Equilibrium> {
        Equilibrium::ALL.into_iter().find(|e| e.name() == s)
    }
}

/// Whether `actual` agrees with a number printed in the paper to the printed digits: it rounds
/// or truncates to `printed` at the literal's own number of decimals (the paper does both, e.g.
/// K_u's −91.75 is printed −91.7). Used by the tests that check the paper's tables.
pub fn matches_printed(actual: f64, printed: &str) -> bool {
    let Ok(p) = printed.parse::<f64>() else {
        return false;
    };
    let decimals = printed.split('.').nth(1).map_or(0, str::len) as i32;
    let unit = 10f64.powi(-decimals);
    let rounds = (actual - p).abs() <= 0.5 * unit + 1e-12;
    let truncated = (actual / unit).trunc() * unit;
    rounds || (truncated - p).abs() <= 1e-9 * unit.max(1.0)
}

/// Saturates a torque at `±limit_nm`; a non-finite value becomes 0 (the safe output).
#[inline]
pub fn saturate(tau_nm: f64, limit_nm: f64) -> f64 {
    if tau_nm.is_finite() {
        tau_nm.clamp(-limit_nm, limit_nm)
    } else {
        0.0
    }
}

/// Wraps an angle into `[−π, π)`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    // Inside the range already: unchanged (the common case, and exact).
    if (-PI..PI).contains(&a) {
        return a;
    }
    if a.is_nan() || a.abs() >= 1.0e6 {
        // Large or non-finite: the exact remainder.
        let w = (a + PI).rem_euclid(2.0 * PI) - PI;
        return if w >= PI { w - 2.0 * PI } else { w };
    }
    // a − 2π k with k the nearest integer to a / 2π, 2π split in two parts (k · TAU_HI is
    // exact for |k| < 2²⁰, i.e. |a| < 6.5·10⁶), then one correction into [−π, π).
    const TAU_HI: f64 = 6.2831853069365025;
    const TAU_LO: f64 = 2.430840202602477e-10;
    let k = round_small(a * (1.0 / (2.0 * PI)));
    let mut w = (a - k * TAU_HI) - k * TAU_LO;
    if w >= PI {
        w -= 2.0 * PI;
    } else if w < -PI {
        w += 2.0 * PI;
    }
    w
}

/// `x − A` with both angle components wrapped into `[−π, π)`.
#[inline]
pub fn delta(x: &State, a: &State) -> State {
    State::new(
        wrap_angle(x[0] - a[0]),
        x[1] - a[1],
        wrap_angle(x[2] - a[2]),
        x[3] - a[3],
    )
}

/// The state with both angles wrapped into `[−π, π)`.
#[inline]
pub fn wrap_state(x: &State) -> State {
    State::new(wrap_angle(x[0]), x[1], wrap_angle(x[2]), x[3])
}

/// One classical fourth-order Runge–Kutta step of `ẋ = f(x, u) + disturbance`, with `u` and `d`
/// held over the step (a zero-order hold).
#[inline]
pub fn rk4_step(theta: &Theta, x: &State, u: f64, d: Vector2<f64>, h: f64) -> State {
    rk4_step_by(x, h, |x| theta.f_disturbed(x, u, d))
}

/// One classical fourth-order Runge–Kutta step of `ẋ = f(x)` for any right-hand side, e.g. a
/// plant with state-dependent joint torques (the simulated board's Coulomb friction and
/// scripted resets). [`rk4_step`] is this with `f = f(x, u) + N⁻¹ d`.
#[inline(always)]
pub fn rk4_step_by(x: &State, h: f64, f: impl Fn(&State) -> State) -> State {
    let k1 = f(x);
    let k2 = f(&(x + k1 * (0.5 * h)));
    let k3 = f(&(x + k2 * (0.5 * h)));
    let k4 = f(&(x + k3 * h));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// Integrates over `period` in `substeps` equal RK4 steps with `u` and `d` held.
#[inline]
pub fn integrate(
    theta: &Theta,
    x: &State,
    u: f64,
    d: Vector2<f64>,
    period: f64,
    substeps: u32,
) -> State {
    let h = period / f64::from(substeps.max(1));
    let mut x = *x;
    for _ in 0..substeps.max(1) {
        x = rk4_step(theta, &x, u, d, h);
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    const TH: Theta = Theta::PAPER;

    fn numerical_jacobian(th: &Theta, x: &State, u: f64) -> (Matrix4, InputVector) {
        let eps = 1e-6;
        let mut jf = Matrix4::zeros();
        for j in 0..4 {
            let mut xp = *x;
            let mut xm = *x;
            xp[j] += eps;
            xm[j] -= eps;
            let col = (th.f(&xp, u) - th.f(&xm, u)) / (2.0 * eps);
            jf.set_column(j, &col);
        }
        let g = (th.f(x, u + eps) - th.f(x, u - eps)) / (2.0 * eps);
        (jf, g)
    }

    #[test]
    fn the_jacobian_matches_finite_differences_away_from_the_equilibria() {
        let mut rng = 12345u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        // The paper's plant and one with every θ changed, so that no term hides behind another.
        let other = Theta::from_array([0.05, 0.02, 0.015, 0.4, 0.12, 0.01, 0.007], TH.gravity);
        for th in [TH, other] {
            for _ in 0..200 {
                let x = State::new(4.0 * next(), 8.0 * next(), 4.0 * next(), 12.0 * next());
                let u = 10.0 * next();
                let (f, g) = jacobian(&th, &x, u);
                let (fnum, gnum) = numerical_jacobian(&th, &x, u);
                let scale = 1.0 + fnum.abs().max();
                assert!(
                    (f - fnum).abs().max() < 1e-6 * scale,
                    "at {x}, u {u}: {f} vs {fnum}"
                );
                assert!((g - gnum).abs().max() < 1e-6 * (1.0 + gnum.abs().max()));
            }
        }
    }

    #[test]
    fn equilibria_are_equilibria() {
        for e in Equilibrium::ALL {
            let fx = TH.f(&e.state(), 0.0);
            assert!(fx.norm() < 1e-12, "{e:?}: f = {fx}");
        }
        // And a non-equilibrium is not (guards against a gravity vector that vanishes).
        assert!(TH.f(&State::new(0.3, 0.0, 0.0, 0.0), 0.0).norm() > 1.0);
    }

    fn assert_printed(actual: f64, printed: &str, what: &str) {
        assert!(
            matches_printed(actual, printed),
            "{what} = {actual} does not match printed {printed}"
        );
    }

    fn assert_printed_matrix(f: &Matrix4, printed: [[&str; 4]; 4], name: &str) {
        for (i, row) in printed.iter().enumerate() {
            for (j, p) in row.iter().enumerate() {
                assert_printed(f[(i, j)], p, &format!("{name}[{i}][{j}]"));
            }
        }
    }

    #[test]
    fn linearization_at_upright_matches_eq_4() {
        let (f, g) = TH.linearize(Equilibrium::Upright);
        #[rustfmt::skip]
        let printed = [
            ["0", "1", "0", "0"],
            ["61.4", "-0.63", "-24.2", "0.37"],
            ["0", "0", "0", "1"],
            ["-43.2", "1.14", "111", "-1.12"],
        ];
        assert_printed_matrix(&f, printed, "F_u");
        for (i, p) in ["0", "48", "0", "-87"].iter().enumerate() {
            assert_printed(g[i], p, &format!("G_u[{i}]"));
        }
    }

    #[test]
    fn linearization_at_rest_matches_eq_5() {
        let (fu, gu) = TH.linearize(Equilibrium::Upright);
        let (fr, gr) = TH.linearize(Equilibrium::Rest);
        #[rustfmt::skip]
        let printed = [
            ["0", "1", "0", "0"],
            ["-61.4", "-0.63", "24.2", "0.37"],
            ["0", "0", "0", "1"],
            ["43.2", "1.14", "-111", "-1.12"],
        ];
        assert_printed_matrix(&fr, printed, "F_r");
        assert_eq!(gr, gu);
        // Gravity entries flip sign, friction entries do not.
        assert!((fr[(1, 0)] + fu[(1, 0)]).abs() < 1e-12);
        assert_eq!(fr[(1, 1)], fu[(1, 1)]);
    }

    #[test]
    fn analytic_linearization_matches_finite_differences_at_all_equilibria() {
        for e in Equilibrium::ALL {
            let (f, g) = TH.linearize(e);
            let (fnum, gnum) = numerical_jacobian(&TH, &e.state(), 0.0);
            assert!((f - fnum).abs().max() < 1e-5, "{e:?}: {f} vs {fnum}");
            assert!((g - gnum).abs().max() < 1e-5, "{e:?}: {g} vs {gnum}");
        }
    }

    #[test]
    fn g_e_is_the_input_derivative() {
        let x = State::new(0.4, -1.0, 2.2, 3.0);
        let num = (TH.f(&x, 1e-3) - TH.f(&x, -1e-3)) / 2e-3;
        assert!((TH.g_e(&x) - num).norm() < 1e-8);
    }

    #[test]
    fn potentials_vanish_at_their_nodes() {
        assert!(TH.u_r(&Equilibrium::Rest.state()).abs() < 1e-12);
        assert!(TH.u_ur(&Equilibrium::UpRest.state()).abs() < 1e-12);
        assert!(TH.u_ru(&Equilibrium::RestUp.state()).abs() < 1e-12);
        // A_r is the minimum of U_r; upright holds 2 (θ4 + θ5) γ.
        let top = TH.u_r(&Equilibrium::Upright.state());
        assert!((top - 2.0 * (TH.theta4 + TH.theta5) * TH.gravity).abs() < 1e-12);
    }

    #[test]
    fn p_is_the_gradient_of_the_potential() {
        let x = State::new(0.7, 0.0, -1.9, 0.0);
        let eps = 1e-6;
        let du = |i: usize| {
            let mut xp = x;
            let mut xm = x;
            xp[i] += eps;
            xm[i] -= eps;
            (TH.u_r(&xp) - TH.u_r(&xm)) / (2.0 * eps)
        };
        let p = TH.p(x[0], x[2]);
        assert!((p[0] - du(0)).abs() < 1e-7);
        assert!((p[1] - du(2)).abs() < 1e-7);
    }

    #[test]
    fn rk4_conserves_energy_without_friction() {
        let th = Theta {
            theta6: 0.0,
            theta7: 0.0,
            ..TH
        };
        let h = TS_PAPER / 4.0;
        for x0 in [
            State::new(2.0, 0.0, 1.0, 0.0),
            State::new(0.1, 4.0, -2.5, -3.0),
            State::new(3.0, -5.0, 0.2, 5.0),
        ] {
            let w0 = th.w_r(&x0);
            let mut x = x0;
            let mut worst: f64 = 0.0;
            for _ in 0..(10.0 / h).round() as usize {
                x = rk4_step(&th, &x, 0.0, Vector2::zeros(), h);
                worst = worst.max(((th.w_r(&x) - w0) / w0).abs());
            }
            assert!(worst < 1e-8, "x0 = {x0:?}: relative energy drift {worst:e}");
            // The motion is not trivial: it moved a long way.
            assert!((x - x0).norm() > 0.1);
        }
    }

    /// The simulated board's default, one RK4 step per period `T_s`: energy drift over 10 s and
    /// the distance to a 32-substep reference after a 1 s swing, from three fast starts without
    /// friction (an encoder count is 1.5e-3 rad).
    #[test]
    fn rk4_at_one_step_per_period_converges() {
        let th = Theta {
            theta6: 0.0,
            theta7: 0.0,
            ..TH
        };
        let run = |x0: State, substeps: u32, periods: usize| {
            let mut x = x0;
            let mut drift: f64 = 0.0;
            let w0 = th.w_r(&x0);
            for _ in 0..periods {
                x = integrate(&th, &x, 0.0, Vector2::zeros(), TS_PAPER, substeps);
                drift = drift.max(((th.w_r(&x) - w0) / w0).abs());
            }
            (x, drift)
        };
        for x0 in [
            State::new(2.0, 0.0, 1.0, 0.0),
            State::new(0.1, 4.0, -2.5, -3.0),
            State::new(3.0, -5.0, 0.2, 5.0),
        ] {
            let (_, drift) = run(x0, 1, 20_000);
            assert!(
                drift < 1e-8,
                "x0 = {x0:?}: energy drift {drift:e} over 10 s"
            );
            let (x1, _) = run(x0, 1, 2000);
            let (x2, _) = run(x0, 2, 2000);
            let (reference, _) = run(x0, 32, 2000);
            let (e1, e2) = ((x1 - reference).abs().max(), (x2 - reference).abs().max());
            assert!(
                e1 < 1e-7,
                "x0 = {x0:?}: {e1:e} from the reference after 1 s"
            );
            // Fourth order: halving the step divides the error by about 16.
            assert!(e1 > 8.0 * e2 && e1 < 32.0 * e2, "{e1:e} vs {e2:e}");
        }
    }

    #[test]
    fn friction_dissipates_energy() {
        let mut x = State::new(2.0, 0.0, 1.0, 0.0);
        let w0 = TH.w_r(&x);
        for _ in 0..20_000 {
            x = rk4_step(&TH, &x, 0.0, Vector2::zeros(), TS_PAPER);
        }
        assert!(TH.w_r(&x) < 0.9 * w0);
    }

    #[test]
    fn fast_sin_cos_matches_the_c_library() {
        let mut rng_state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            // xorshift64*: uniform in [0, 1).
            rng_state ^= rng_state >> 12;
            rng_state ^= rng_state << 25;
            rng_state ^= rng_state >> 27;
            (rng_state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut points: Vec<f64> = (0..200_000).map(|_| (next() - 0.5) * 2000.0).collect();
        points.extend((0..200_000).map(|_| (next() - 0.5) * 8.0));
        points.extend((-400..=400).map(|k| f64::from(k) * std::f64::consts::FRAC_PI_4));
        points.extend([
            0.0, -0.0, 1e-300, -1e-20, 1e-8, 3.0e5, -9.99e5, 2.0e6, -5.0e7,
        ]);
        let mut worst: f64 = 0.0;
        for &a in &points {
            let (s, c) = sin_cos(a);
            worst = worst.max((s - a.sin()).abs()).max((c - a.cos()).abs());
            assert!(s.abs() <= 1.0 && c.abs() <= 1.0, "{a}");
        }
        assert!(worst < 3e-16, "largest difference {worst:e}");
        // Tiny angles keep their relative accuracy; non-finite ones give NaN as the library.
        assert_eq!(sin(1e-300), 1e-300);
        assert_eq!(cos(0.0), 1.0);
        assert!(sin(f64::NAN).is_nan() && cos(f64::INFINITY).is_nan());
    }

    #[test]
    fn f_matches_eq_1_written_with_the_c_library() {
        // eq. (1) straight from the matrices, with the library's sin and cos.
        let reference = |th: &Theta, x: &State, u: f64| {
            let (phi1, dphi1, phi2, dphi2) = (x[0], x[1], x[2], x[3]);
            let c2 = phi2.cos();
            let n = Matrix2::new(
                th.theta1 + th.theta2 + 2.0 * th.theta3 * c2,
                th.theta2 + th.theta3 * c2,
                th.theta2 + th.theta3 * c2,
                th.theta2,
            );
            let s = th.theta3 * phi2.sin();
            let o = Matrix2::new(-s * dphi2, -s * dphi2 - s * dphi1, s * dphi1, 0.0);
            let s12 = th.gravity * th.theta5 * (phi1 + phi2).sin();
            let p = Vector2::new(-th.gravity * th.theta4 * phi1.sin() - s12, -s12);
            let v = Vector2::new(dphi1, dphi2);
            let a =
                n.try_inverse().unwrap() * (Vector2::new(u, 0.0) - o * v - p - th.q(dphi1, dphi2));
            State::new(dphi1, a[0], dphi2, a[1])
        };
        for x in [
            State::new(0.4, -1.0, 2.2, 3.0),
            State::new(-3.0, 7.0, 0.01, -9.0),
            State::new(12.5, 0.0, -40.0, 1.0),
        ] {
            for u in [0.0, 2.5, -10.0] {
                let (f, r) = (TH.f(&x, u), reference(&TH, &x, u));
                assert!(
                    (f - r).norm() <= 1e-12 * r.norm().max(1.0),
                    "{x}: {f} vs {r}"
                );
            }
        }
    }

    #[test]
    fn wrap_angle_range() {
        for a in [
            -10.0,
            -PI,
            -PI + 1e-12,
            -1e-17,
            0.0,
            1.0,
            PI,
            3.0 * PI,
            -3.0 * PI,
            PI - 1e-16,
            7.0 * PI - 1e-15,
            1e6,
            -123_456.7,
            1e12,
        ] {
            let w = wrap_angle(a);
            assert!((-PI..PI).contains(&w), "{a} -> {w}");
            assert!(
                ((a - w) / (2.0 * PI)).fract().abs() < 1e-9
                    || ((a - w) / (2.0 * PI)).fract().abs() > 1.0 - 1e-9
            );
        }
        assert_eq!(wrap_angle(PI), -PI);
        let d = delta(
            &State::new(-PI + 0.1, 0.0, 0.0, 0.0),
            &Equilibrium::Rest.state(),
        );
        assert!((d[0] - 0.1).abs() < 1e-12);
    }

    #[test]
    fn printed_digit_comparison() {
        assert!(matches_printed(-91.75, "-91.7"));
        assert!(matches_printed(61.43, "61.4"));
        assert!(matches_printed(110.7, "111"));
        assert!(!matches_printed(61.52, "61.4"));
        assert!(!matches_printed(-0.9, "-0.96"));
    }

    #[test]
    fn equilibrium_names_round_trip() {
        for e in Equilibrium::ALL {
            assert_eq!(Equilibrium::from_name(e.name()), Some(e));
        }
        assert_eq!(Equilibrium::from_name("sideways"), None);
    }
}
