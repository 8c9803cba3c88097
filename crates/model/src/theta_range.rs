//! The physical range of θ and γ ([`Theta::check_range`]): what a configuration's `[plant]` and
//! `[sim.plant]` may hold and what `bench grid` may scale a θi to, checked in one place.

use crate::{ConfigError, Theta};

/// θ1..θ7 at most (SI: kg·m², kg·m, N·m·s).
pub const MAX_THETA: f64 = 1e3;
/// γ at most, m/s².
pub const MAX_GRAVITY: f64 = 100.0;
/// The names of θ1..θ7 as keys.
pub const THETA_KEYS: [&str; 7] = [
    "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7",
];

impl Theta {
    /// Checks θ against its physical range: θ1..θ5 in (0, [`MAX_THETA`]] (inertias and first
    /// moments), θ6, θ7 in [0, [`MAX_THETA`]] (viscous friction), γ in (0, [`MAX_GRAVITY`]], and
    /// `N(φ)` positive definite for every φ2 (θ1 θ2 > θ3²). The error's key is `theta1` …
    /// `theta7` or `gravity`, relative to the table θ is read from; NaN is out of every range.
    pub fn check_range(&self) -> Result<(), ConfigError> {
        self.check_range_with(false)
    }

    /// [`Theta::check_range`], with θ6 and θ7 in [−[`MAX_THETA`], [`MAX_THETA`]] when
    /// `signed_friction`: a simulated plant (`[sim.plant]`), which the benchmark's model
    /// criterion gives negative viscous friction.
    pub fn check_range_with(&self, signed_friction: bool) -> Result<(), ConfigError> {
        for (i, v) in self.to_array().into_iter().enumerate() {
            let positive = i < 5;
            let ok = if positive {
                v > 0.0 && v <= MAX_THETA
            } else if signed_friction {
                v.abs() <= MAX_THETA
            } else {
                (0.0..=MAX_THETA).contains(&v)
            };
            if !ok {
                let range = if positive {
                    "(0, ".to_string()
                } else if signed_friction {
                    format!("[-{MAX_THETA}, ")
                } else {
                    "[0, ".to_string()
                };
                return Err(ConfigError::at_key(
                    THETA_KEYS[i],
                    format!("must be in {range}{MAX_THETA}], got {v:?}"),
                ));
            }
        }
        if !(self.gravity > 0.0 && self.gravity <= MAX_GRAVITY) {
            return Err(ConfigError::at_key(
                "gravity",
                format!("must be in (0, {MAX_GRAVITY}] m/s², got {:?}", self.gravity),
            ));
        }
        if self.theta1 * self.theta2 <= self.theta3 * self.theta3 {
            return Err(ConfigError::at_key(
                "theta3",
                format!(
                    "the inertia matrix N is singular for some φ2: need theta1·theta2 > theta3² ({:e} <= {:e})",
                    self.theta1 * self.theta2,
                    self.theta3 * self.theta3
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
    fn the_papers_theta_is_in_range_and_each_bound_names_its_key() {
        Theta::PAPER.check_range().unwrap();
        let with = |i: usize, v: f64| {
            let mut t = Theta::PAPER.to_array();
            t[i] = v;
            Theta::from_array(t, 9.81).check_range()
        };
        for (i, name) in THETA_KEYS.iter().enumerate() {
            let e = with(i, 2.0 * MAX_THETA).unwrap_err();
            assert_eq!(e.key.as_deref(), Some(*name), "{e}");
            assert!(with(i, -1e-9).is_err());
            assert!(with(i, f64::NAN).is_err());
            assert_eq!(with(i, 0.0).is_err(), i < 5, "θ{} = 0", i + 1);
        }
        // θ3 large against θ1 θ2: N singular.
        assert_eq!(
            with(2, 1.0).unwrap_err().key.as_deref(),
            Some("theta3"),
            "singular N"
        );
        let mut g = Theta::PAPER;
        g.gravity = 0.0;
        assert_eq!(g.check_range().unwrap_err().key.as_deref(), Some("gravity"));
    }
}
