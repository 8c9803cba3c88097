//! The physical description of a pendubot (masses, lengths, centres of mass, inertias about
//! the joint axes, motor inertia and gear ratio, viscous and Coulomb friction), the form the
//! double-pendulum benchmark's plants are given in, and θ of eq. (1) derived from it.
//!
//! The mass matrix of that description is the benchmark's (`double_pendulum`'s `plant.py`):
//!
//! ```text
//! M11 = I1 + I2 + m2 l1² + 2 m2 l1 r2 cos φ2 + (gr² + 1) Ir
//! M12 = I2 + m2 l1 r2 cos φ2 − gr Ir
//! M22 = I2 + gr² Ir
//! ```
//!
//! (the shoulder motor's rotor reflected through the gear, and the elbow motor's rotor, which
//! rides on link 1). Without motor inertia it is `N(φ)` of eq. (1) with
//! `θ1 = I1 + m2 l1²`, `θ2 = I2`, `θ3 = m2 l1 r2`, `θ4 = m1 r1 + m2 l1`, `θ5 = m2 r2`,
//! `θ6 = b1`, `θ7 = b2`; the motor terms are kept apart ([`Physical::motor_inertia_matrix`]),
//! since θ cannot hold them. Coulomb friction is the benchmark's `cf · atan(100 φ̇)`; it is not
//! part of θ either (the simulated board applies it).
//!
//! Units SI: kg, m, kg·m², N·m·s/rad, N·m. Not real-time code (configuration time).

use crate::{ConfigError, Theta};

/// A physical description of the plant (see the module doc); index 0 is link/joint 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Physical {
    /// `[m1, m2]`, kg.
    pub mass_kg: [f64; 2],
    /// `[l1, l2]`, m.
    pub length_m: [f64; 2],
    /// `[r1, r2]`: the centres of mass from the joint axes, m.
    pub com_m: [f64; 2],
    /// `[I1, I2]`: the links' inertias about their joint axes, kg·m².
    pub inertia_kgm2: [f64; 2],
    /// `Ir`: the motor's rotor inertia, kg·m².
    pub motor_inertia_kgm2: f64,
    /// `gr`: the gear ratio.
    pub gear_ratio: f64,
    /// `[b1, b2]`: viscous friction, N·m·s/rad.
    pub viscous_friction_nms: [f64; 2],
    /// `[cf1, cf2]`: Coulomb friction `cf · atan(100 φ̇)`, N·m.
    pub coulomb_friction_nm: [f64; 2],
    /// γ, m/s².
    pub gravity: f64,
}

/// The configuration keys of [`Physical`] (relative to its table), in field order.
pub const PHYSICAL_KEYS: [&str; 8] = [
    "mass_kg",
    "length_m",
    "com_m",
    "inertia_kgm2",
    "motor_inertia_kgm2",
    "gear_ratio",
    "viscous_friction_nms",
    "coulomb_friction_nm",
];

/// The slope of the benchmark's smooth Coulomb law `cf · atan(100 φ̇)`, s/rad.
pub const ATAN_FRICTION_SLOPE: f64 = 100.0;

impl Physical {
    /// The double-pendulum project's design C.1, model 1.1 pendubot (the leaderboards'
    /// plant): no motor inertia, no friction, γ = 9.81.
    pub const DFKI_C1: Physical = Physical {
        mass_kg: [0.5234602302310271, 0.6255677234174437],
        length_m: [0.2, 0.3],
        com_m: [0.2, 0.25569305436052964],
        inertia_kgm2: [0.031887199591513114, 0.05086984812807257],
        motor_inertia_kgm2: 0.0,
        gear_ratio: 6.0,
        viscous_friction_nms: [0.0, 0.0],
        coulomb_friction_nm: [0.0, 0.0],
        gravity: 9.81,
    };

    /// θ of eq. (1) of the rigid links (θ6, θ7 the viscous friction); the motor inertia is in
    /// [`Physical::motor_inertia_matrix`].
    pub fn theta(&self) -> Theta {
        let [m1, m2] = self.mass_kg;
        let [l1, _] = self.length_m;
        let [r1, r2] = self.com_m;
        let [i1, i2] = self.inertia_kgm2;
        Theta {
            theta1: i1 + m2 * l1 * l1,
            theta2: i2,
            theta3: m2 * l1 * r2,
            theta4: m1 * r1 + m2 * l1,
            theta5: m2 * r2,
            theta6: self.viscous_friction_nms[0],
            theta7: self.viscous_friction_nms[1],
            gravity: self.gravity,
        }
    }

    /// θ of the controller's model: [`Physical::theta`] with the motor's `(gr² + 1) Ir` of
    /// `M11` in θ1 (the `−gr Ir` of `M12` and the `gr² Ir` of `M22`, which θ cannot hold,
    /// left out; zero on both rigs of the repository).
    pub fn model_theta(&self) -> Theta {
        let mut t = self.theta();
        t.theta1 += self.motor_inertia_matrix()[0];
        t
    }

    /// The motor's share of the mass matrix, `[ΔM11, ΔM12, ΔM22] = Ir [gr² + 1, −gr, gr²]`.
    pub fn motor_inertia_matrix(&self) -> [f64; 3] {
        let ir = self.motor_inertia_kgm2;
        let gr = self.gear_ratio;
        [ir * (gr * gr + 1.0), -ir * gr, ir * gr * gr]
    }

    /// Checks the description: masses, lengths, centres of mass, inertias and the gear ratio
    /// positive, the motor inertia at least zero, γ in (0, 100], the frictions finite. With
    /// `strict` (a rig's own description, `[plant.physical]`) also: the frictions at least
    /// zero, every inertia at least `m r²` (an inertia about the axis below that of the point
    /// mass is inconsistent) and link 1's centre of mass within its length. Without it (a
    /// simulated plant, `[sim.plant.physical]`) these may break, as the benchmark's model
    /// criterion breaks them (negative friction, `m1 r1` × 1.25 at a fixed `I1`). The error's
    /// key is relative to the table (`mass_kg.1`, …).
    pub fn check(&self, strict: bool) -> Result<(), ConfigError> {
        let signed_friction = !strict;
        let positive = [
            (0, self.mass_kg),
            (1, self.length_m),
            (2, self.com_m),
            (3, self.inertia_kgm2),
        ];
        for (k, pair) in positive {
            for (i, v) in pair.into_iter().enumerate() {
                if !(v.is_finite() && v > 0.0) {
                    return Err(ConfigError::at_key(
                        format!("{}.{i}", PHYSICAL_KEYS[k]),
                        format!("must be finite and > 0, got {v:?}"),
                    ));
                }
            }
        }
        let ir = self.motor_inertia_kgm2;
        if !(ir.is_finite() && ir >= 0.0) {
            return Err(ConfigError::at_key(
                PHYSICAL_KEYS[4],
                format!("must be finite and >= 0, got {ir:?}"),
            ));
        }
        let gr = self.gear_ratio;
        if !(gr.is_finite() && gr > 0.0) {
            return Err(ConfigError::at_key(
                PHYSICAL_KEYS[5],
                format!("must be finite and > 0, got {gr:?}"),
            ));
        }
        for (k, pair) in [
            (6, self.viscous_friction_nms),
            (7, self.coulomb_friction_nm),
        ] {
            for (i, v) in pair.into_iter().enumerate() {
                if !(v.is_finite() && (signed_friction || v >= 0.0)) {
                    let need = if signed_friction {
                        "finite"
                    } else {
                        "finite and >= 0"
                    };
                    return Err(ConfigError::at_key(
                        format!("{}.{i}", PHYSICAL_KEYS[k]),
                        format!("must be {need}, got {v:?}"),
                    ));
                }
            }
        }
        for i in (0..2).filter(|_| strict) {
            let point = self.mass_kg[i] * self.com_m[i] * self.com_m[i];
            if self.inertia_kgm2[i] < point * (1.0 - 1e-9) {
                return Err(ConfigError::at_key(
                    format!("inertia_kgm2.{i}"),
                    format!(
                        "the inertia about the joint axis {:?} kg·m² is below m·r² = {point:?} kg·m² of the link's own mass at its centre of mass: inconsistent",
                        self.inertia_kgm2[i]
                    ),
                ));
            }
        }
        if strict && self.com_m[0] > self.length_m[0] {
            return Err(ConfigError::at_key(
                "com_m.0",
                format!(
                    "link 1's centre of mass {:?} m lies beyond its length {:?} m",
                    self.com_m[0], self.length_m[0]
                ),
            ));
        }
        if !(self.gravity > 0.0 && self.gravity <= crate::MAX_GRAVITY) {
            return Err(ConfigError::at_key(
                "gravity",
                format!(
                    "must be in (0, {}] m/s², got {:?}",
                    crate::MAX_GRAVITY,
                    self.gravity
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn theta_of_the_dfki_pendubot_follows_eq_1() {
        let p = Physical::DFKI_C1;
        let t = p.theta();
        let [m1, m2] = p.mass_kg;
        assert!((t.theta1 - (0.031887199591513114 + m2 * 0.04)).abs() < 1e-15);
        assert!((t.theta3 - m2 * 0.2 * 0.25569305436052964).abs() < 1e-15);
        assert!((t.theta4 - (m1 * 0.2 + m2 * 0.2)).abs() < 1e-15);
        assert!((t.theta5 - m2 * 0.25569305436052964).abs() < 1e-15);
        assert_eq!(t.theta2, p.inertia_kgm2[1]);
        assert_eq!([t.theta6, t.theta7], [0.0, 0.0]);
        t.check_range().unwrap();
        p.check(true).unwrap();
        // Without motor inertia the model's θ is the rigid one; with it θ1 takes (gr²+1) Ir.
        assert_eq!(p.model_theta(), t);
        let q = Physical {
            motor_inertia_kgm2: 1e-4,
            ..p
        };
        assert!((q.model_theta().theta1 - t.theta1 - 37e-4).abs() < 1e-15);
        for (got, want) in q.motor_inertia_matrix().iter().zip([37e-4, -6e-4, 36e-4]) {
            assert!((got - want).abs() < 1e-15, "{got} {want}");
        }
    }

    #[test]
    fn refuses_what_no_pendubot_has_naming_the_key() {
        let p = Physical::DFKI_C1;
        let key = |q: Physical, strict: bool| q.check(strict).unwrap_err().key.unwrap();
        let mut q = p;
        q.mass_kg[1] = 0.0;
        assert_eq!(key(q, true), "mass_kg.1");
        let mut q = p;
        q.length_m[0] = -0.2;
        assert_eq!(key(q, true), "length_m.0");
        let mut q = p;
        q.inertia_kgm2[0] = 0.01; // below m1 r1² = 0.0209
        assert_eq!(key(q, true), "inertia_kgm2.0");
        q.check(false).unwrap();
        let mut q = p;
        q.com_m[0] = 0.21; // beyond l1 = 0.2, m1 r1² still below I1
        assert_eq!(key(q, true), "com_m.0");
        q.check(false).unwrap();
        let q = Physical {
            motor_inertia_kgm2: -1e-5,
            ..p
        };
        assert_eq!(key(q, true), "motor_inertia_kgm2");
        let mut q = p;
        q.viscous_friction_nms[1] = -0.1;
        assert_eq!(key(q, true), "viscous_friction_nms.1");
        q.check(false).unwrap();
        let mut q = p;
        q.coulomb_friction_nm[0] = f64::NAN;
        assert_eq!(key(q, true), "coulomb_friction_nm.0");
    }
}
