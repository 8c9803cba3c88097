//! κ_u's compensation of the Coulomb friction the model knows (not in the paper;
//! docs/deviations.md, "κ_u under Coulomb friction"): the amplitudes `[a1, a2]` of
//! `u_f = a1 s(φ̇1) − a2 s(φ̇2)` (`pendubot_control::FrictionCompensation`) for a friction
//! `d_i = −ĉ_i sign(φ̇_i)` on each joint, from the linearization at the node, K and the
//! observer gain L. K itself (and with it P and V) stays the paper's LQR.
//!
//! * **Joint 2** (unactuated): a torque `d2` on joint 2 meets the LQR's weakest direction; its
//!   static offset is about 33 rad of φ1 per N·m on the paper's plant. The compensation moves
//!   κ_u's target to the static balance `x_s` of link 2 against `d2` with φ1 at the node:
//!   `u = −K (x − x_s d2) + u_s d2`, i.e. `u_f = h2 d2` with `h2 = K x_s + u_s`, `a2 = h2 ĉ2`
//!   (144 on the paper's plant).
//! * **Joint 1** (actuated): cancelling `d1` needs `−d1`, and more: the observer, whose model
//!   has no friction, sees `d1` as a disturbance and carries an offset `e = M1 d1`,
//!   `M1 = −(F − L C)⁻¹ G`, that K turns into torque. So `u_f = −(1 + K M1) d1`,
//!   `a1 = (1 + K M1) ĉ1` (8.7 on the paper's plant, against 1 without the observer's offset).
//!   For joint 2 the observer's offset is left out: measured, it made the creep worse (94 of
//!   100 random starts ended near upright with `a2 = h2 ĉ2`, 70 with the offset included).

use crate::lqr::{LqrDesign, LqrError};
use nalgebra::{Matrix2, Vector2, Vector4};
use pendubot_control::observer::ObserverGain;
use pendubot_model::{Equilibrium, Matrix4, Theta};

/// The compensation's gains per N·m of friction and its amplitudes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionDesign {
    /// `1 + K M1`: a1 per N·m of ĉ1.
    pub h1: f64,
    /// `h2 = K x_s + u_s`: a2 per N·m of ĉ2.
    pub h2: f64,
    /// `[a1, a2]` = `[h1 ĉ1, h2 ĉ2]`, N·m.
    pub amplitude_nm: [f64; 2],
    /// The static offset of φ1 that ĉ2 on joint 2 leaves under the LQR alone (state
    /// feedback), rad: `|e1ᵀ (F − G K)⁻¹ E2| ĉ2`.
    pub offset_rad: f64,
}

/// The joint-2 torque's column of the linearization: `[0, (N⁻¹)₁₂, 0, (N⁻¹)₂₂]`.
fn joint2_column(theta: &Theta, at: Equilibrium) -> Result<Vector4<f64>, LqrError> {
    let n_inv = theta
        .n(at.state()[2])
        .try_inverse()
        .ok_or(LqrError::Singular("N"))?;
    Ok(Vector4::new(0.0, n_inv[(0, 1)], 0.0, n_inv[(1, 1)]))
}

/// `(x_s, u_s)` per unit `d2`: the static balance with φ1 at the node, from the velocity rows
/// of `F x + G u + E2 d2 = 0` with `x = (0, 0, φ2, 0)`.
fn static_balance(
    f: &Matrix4,
    g: &Vector4<f64>,
    e2: &Vector4<f64>,
) -> Result<(f64, f64), LqrError> {
    let m = Matrix2::new(f[(1, 2)], g[1], f[(3, 2)], g[3]);
    let s = m
        .try_inverse()
        .ok_or(LqrError::Singular("the static balance of link 2"))?
        * Vector2::new(-e2[1], -e2[3]);
    Ok((s[0], s[1]))
}

/// The compensation of `coulomb_nm` = `[ĉ1, ĉ2]` for the stabilizer `lqr` on `theta` with the
/// observer gain `l`.
pub fn compensation(
    theta: &Theta,
    lqr: &LqrDesign,
    l: &ObserverGain,
    coulomb_nm: [f64; 2],
) -> Result<FrictionDesign, LqrError> {
    let (f, g) = theta.linearize(lqr.at);
    let k = nalgebra::RowVector4::from(lqr.k);
    let error = f - l * crate::observer::c_matrix();
    let m1 = -error.try_inverse().ok_or(LqrError::Singular("F − L C"))? * g;
    let h1 = 1.0 + (k * m1)[0];
    let e2 = joint2_column(theta, lqr.at)?;
    let (phi2_s, u_s) = static_balance(&f, &g, &e2)?;
    let h2 = lqr.k[2] * phi2_s + u_s;
    let offset = (f - g * k)
        .try_inverse()
        .ok_or(LqrError::Singular("F − G K"))?
        * e2;
    let offset_rad = (offset[0] * coulomb_nm[1]).abs();
    if !(h1.is_finite() && h2.is_finite() && offset_rad.is_finite()) {
        return Err(LqrError::Singular("the friction compensation"));
    }
    Ok(FrictionDesign {
        h1,
        h2,
        amplitude_nm: [h1 * coulomb_nm[0], h2 * coulomb_nm[1]],
        offset_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::{LqrWeights, design};
    use crate::observer::design_l;

    #[test]
    fn the_compensation_removes_the_static_offsets_of_both_joints_friction() {
        let th = Theta::PAPER;
        let w = LqrWeights::PAPER;
        let up = design(&th, Equilibrium::Upright, &w).unwrap();
        let l = design_l(&th, Equilibrium::Upright, w.ts, 1.0, 1.0).unwrap();
        let d = compensation(&th, &up, &l, [0.05, 0.03]).unwrap();
        let (f, g) = th.linearize(Equilibrium::Upright);
        let k = nalgebra::RowVector4::from(up.k);
        let closed = f - g * k;
        let e2 = joint2_column(&th, Equilibrium::Upright).unwrap();
        // A constant d2 on joint 2: without the compensation the LQR tilts link 1 by tens of
        // rad per N·m (its weak direction); with u_f = h2 d2 link 1 stays at the node.
        let plain = -closed.try_inverse().unwrap() * e2;
        let comp = -closed.try_inverse().unwrap() * (e2 + g * d.h2);
        assert!(plain[0].abs() > 10.0, "{plain}");
        assert!(comp[0].abs() < 1e-9 * plain[0].abs(), "{comp}");
        // Link 2 leans just enough that gravity holds the friction: γ θ5 φ2 = −d2.
        assert!(
            (comp[2] * th.gravity * th.theta5 + 1.0).abs() < 1e-9,
            "{comp}"
        );
        // A constant d1 on joint 1 with the observer in the loop (its model knows no
        // friction): plant x' = F x + G (u + d1), estimate offset e = x − x̂ with
        // e' = (F − L C) e + G d1, u = −K x̂ − h1 d1. At rest x = 0: the compensation cancels
        // d1 and the offset the observer adds.
        let m1 = -(f - l * crate::observer::c_matrix()).try_inverse().unwrap() * g;
        // At x = 0, per unit d1: x̂ = −e, u = K e − h1 d1, and u + d1 must vanish.
        let u = (k * m1)[0] - d.h1;
        assert!((u + 1.0).abs() < 1e-9, "u + d1 = {}", u + 1.0);
        // The observer's offset is what makes h1 more than 1 (8.7 on this plant).
        assert!(d.h1 > 2.0, "h1 = {}", d.h1);
        assert_eq!(d.amplitude_nm, [0.05 * d.h1, 0.03 * d.h2]);
        assert!(
            (d.offset_rad - 0.03 * plain[0].abs()).abs() < 1e-12,
            "{}",
            d.offset_rad
        );
        // No friction, no compensation.
        let none = compensation(&th, &up, &l, [0.0, 0.0]).unwrap();
        assert_eq!(none.amplitude_nm, [0.0, 0.0]);
    }
}
