//! `[plant]` and the simulated board's true plant `[sim.plant]`: θ of eq. (1), or a physical
//! description (`[plant.physical]`, `[sim.plant.physical]`) from which θ follows.

use super::*;

/// θ of the table at `at` (`plant` or `sim.plant`), in its physical range
/// ([`Theta::check_range`]; θ6, θ7 of either sign with `signed_friction`).
pub(crate) fn validate_theta(
    src: &Source,
    at: &[&str],
    t: [f64; 7],
    gravity: f64,
    signed_friction: bool,
) -> Result<Theta, ConfigError> {
    let theta = Theta::from_array(t, gravity);
    theta.check_range_with(signed_friction).map_err(|e| {
        let mut k = key(at);
        k.extend(e.key_path());
        src.error(&k, e.message)
    })?;
    Ok(theta)
}

/// An error at `at` (a key that may be missing): its line, or that of its table.
pub(crate) fn error_at(src: &Source, at: &[&str], message: String) -> ConfigError {
    let mut e = src.error(&key(at), message);
    if e.line.is_none() && e.file == src.path.display().to_string() {
        e.line = src.error(&key(&at[..at.len() - 1]), String::new()).line;
    }
    e
}

/// `p` checked ([`Physical::check`], `strict` for a rig's own description), errors at `at`.
fn check_physical(
    src: &Source,
    at: &[&str],
    p: &Physical,
    strict: bool,
) -> Result<(), ConfigError> {
    p.check(strict).map_err(|e| {
        let mut k = key(at);
        let path = e.key_path();
        if path.first().map(String::as_str) == Some("gravity") {
            // γ is a key of the enclosing [plant] table.
            k.pop();
        }
        k.extend(path);
        src.error(&k, e.message)
    })
}

/// `[plant]`: θ1..θ7, or a physical description (`[plant.physical]`) from which θ follows;
/// both, or θ incomplete without one, is an error naming the key.
pub(crate) fn validate_plant(
    src: &Source,
    p: &raw::RawPlant,
) -> Result<(Theta, Option<Physical>), ConfigError> {
    let given = [
        p.theta1, p.theta2, p.theta3, p.theta4, p.theta5, p.theta6, p.theta7,
    ];
    if let Some(ph) = p.physical {
        if let Some(i) = given.iter().position(Option::is_some) {
            let k = pendubot_model::THETA_KEYS[i];
            return Err(error_at(
                src,
                &["plant", k],
                format!(
                    "a θ table beside a physical one: [plant] gives {k} and [plant.physical]; \
                     give θ1…θ7 or the physical description, not both (θ follows from it)"
                ),
            ));
        }
        let physical = Physical {
            mass_kg: ph.mass_kg,
            length_m: ph.length_m,
            com_m: ph.com_m,
            inertia_kgm2: ph.inertia_kgm2,
            motor_inertia_kgm2: ph.motor_inertia_kgm2,
            gear_ratio: ph.gear_ratio,
            viscous_friction_nms: ph.viscous_friction_nms,
            coulomb_friction_nm: ph.coulomb_friction_nm,
            gravity: p.gravity,
        };
        check_physical(src, &["plant", "physical"], &physical, true)?;
        let t = physical.model_theta();
        let theta = validate_theta(src, &["plant", "physical"], t.to_array(), t.gravity, false)?;
        return Ok((theta, Some(physical)));
    }
    let mut t = [0.0; 7];
    for (i, v) in given.iter().enumerate() {
        let k = pendubot_model::THETA_KEYS[i];
        t[i] = v.ok_or_else(|| {
            error_at(
                src,
                &["plant", k],
                "missing: [plant] needs theta1…theta7, or a [plant.physical] table instead"
                    .to_string(),
            )
        })?;
    }
    Ok((validate_theta(src, &["plant"], t, p.gravity, false)?, None))
}

/// The true plant of `[sim.plant]`: `[plant]`'s with θ overrides, or a physical description
/// (`[sim.plant.physical]`, over `[plant.physical]` key by key). Its θ, the physical
/// description when there is one, the motor's mass-matrix share and the `atan` friction.
pub(crate) fn validate_true_plant(
    src: &Source,
    s: &raw::RawSim,
    plant: Theta,
    physical: Option<Physical>,
) -> Result<TruePlant, ConfigError> {
    let o = &s.plant;
    let overrides = [
        o.theta1, o.theta2, o.theta3, o.theta4, o.theta5, o.theta6, o.theta7,
    ];
    let gravity = o.gravity.unwrap_or(plant.gravity);
    let Some(po) = o.physical else {
        // θ overrides over [plant]'s θ (derived, when [plant] is physical: then without the
        // motor's share, which stays in the mass matrix).
        let (base, dm, cf) = match physical {
            Some(ph) => (
                ph.theta(),
                ph.motor_inertia_matrix(),
                ph.coulomb_friction_nm,
            ),
            None => (plant, [0.0; 3], [0.0; 2]),
        };
        let mut t = base.to_array();
        for (i, v) in overrides.iter().enumerate() {
            if let Some(v) = v {
                t[i] = *v;
            }
        }
        let theta = validate_theta(src, &["sim", "plant"], t, gravity, true)?;
        let physical = physical.filter(|_| overrides.iter().all(Option::is_none));
        return Ok(TruePlant {
            theta,
            physical: physical.map(|p| Physical { gravity, ..p }),
            motor_inertia: dm,
            atan_friction_nm: cf,
        });
    };
    if let Some(i) = overrides.iter().position(Option::is_some) {
        let k = pendubot_model::THETA_KEYS[i];
        return Err(error_at(
            src,
            &["sim", "plant", k],
            format!(
                "a θ override beside a physical true plant: [sim.plant] gives {k} and \
                 [sim.plant.physical]; give one of them"
            ),
        ));
    }
    let need = |v: Option<[f64; 2]>, base: Option<[f64; 2]>, k: &str| {
        v.or(base).ok_or_else(|| {
            error_at(
                src,
                &["sim", "plant", "physical", k],
                "missing: [plant] is θ only, so [sim.plant.physical] needs every key".to_string(),
            )
        })
    };
    let need1 = |v: Option<f64>, base: Option<f64>, k: &str| {
        need(v.map(|v| [v, 0.0]), base.map(|v| [v, 0.0]), k).map(|a| a[0])
    };
    // Each key from [sim.plant.physical], else from [plant.physical].
    macro_rules! pick {
        ($need:ident, $k:ident) => {
            $need(po.$k, physical.map(|b| b.$k), stringify!($k))?
        };
    }
    let true_physical = Physical {
        mass_kg: pick!(need, mass_kg),
        length_m: pick!(need, length_m),
        com_m: pick!(need, com_m),
        inertia_kgm2: pick!(need, inertia_kgm2),
        motor_inertia_kgm2: pick!(need1, motor_inertia_kgm2),
        gear_ratio: pick!(need1, gear_ratio),
        viscous_friction_nms: pick!(need, viscous_friction_nms),
        coulomb_friction_nm: pick!(need, coulomb_friction_nm),
        gravity,
    };
    check_physical(src, &["sim", "plant", "physical"], &true_physical, false)?;
    let t = true_physical.theta();
    let theta = validate_theta(
        src,
        &["sim", "plant", "physical"],
        t.to_array(),
        gravity,
        true,
    )?;
    Ok(TruePlant {
        theta,
        physical: Some(true_physical),
        motor_inertia: true_physical.motor_inertia_matrix(),
        atan_friction_nm: true_physical.coulomb_friction_nm,
    })
}

/// The simulated board's true plant ([`validate_true_plant`]).
pub(crate) struct TruePlant {
    pub(crate) theta: Theta,
    /// Its physical description, when there is one.
    pub(crate) physical: Option<Physical>,
    /// The motor's `[ΔM11, ΔM12, ΔM22]`.
    pub(crate) motor_inertia: [f64; 3],
    /// `cf` of `cf·atan(100 φ̇)` from the physical description.
    pub(crate) atan_friction_nm: [f64; 2],
}
