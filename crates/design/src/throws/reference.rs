//! The link-1 reference `φ*(t)` of a throw and the PFL + PD policy that follows it (eq. 8).

use pendubot_model::State;
use std::f64::consts::PI;

/// The link-1 reference `φ*(t) = φ0 + Δ m(t/T) + Σ a_i sin(iπ t/T)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// φ0, rad (the start node's φ1).
    pub phi0: f64,
    /// Δ, rad: the net swing of link 1.
    pub delta: f64,
    /// T, s (0: a step).
    pub duration_s: f64,
    /// a1..a3, rad.
    pub harmonics: [f64; 3],
}

impl Reference {
    /// `(φ*, φ̇*)` at time t.
    pub fn at(&self, t: f64) -> (f64, f64) {
        if self.duration_s <= 0.0 {
            return (self.phi0 + self.delta, 0.0);
        }
        let tt = self.duration_s;
        let s = (t / tt).clamp(0.0, 1.0);
        let inside = t < tt;
        let m = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let dm = if inside {
            30.0 * s * s * (1.0 - s) * (1.0 - s) / tt
        } else {
            0.0
        };
        let mut phi = self.phi0 + self.delta * m;
        let mut dphi = self.delta * dm;
        for (i, a) in self.harmonics.iter().enumerate() {
            let w = (i + 1) as f64 * PI;
            phi += a * (w * s).sin();
            if inside {
                dphi += a * w / tt * (w * s).cos();
            }
        }
        (phi, dphi)
    }
}

/// A PFL + PD throw policy: gains and reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Policy {
    /// J^P, 1/s².
    pub jp: f64,
    /// J^D, 1/s.
    pub jd: f64,
    /// The reference.
    pub reference: Reference,
}

impl Policy {
    /// `v = J^D (φ̇* − φ̇1) + J^P (φ* − φ1)`, with φ1 unwrapped.
    pub fn v(&self, x: &State, t: f64) -> f64 {
        let (phi, dphi) = self.reference.at(t);
        self.jd * (dphi - x[1]) + self.jp * (phi - x[0])
    }

    pub(crate) fn to_vec(self) -> [f64; 7] {
        let r = self.reference;
        [
            self.jp,
            self.jd,
            r.duration_s,
            r.harmonics[0],
            r.harmonics[1],
            r.harmonics[2],
            r.delta,
        ]
    }

    pub(crate) fn from_vec(v: [f64; 7], phi0: f64) -> Policy {
        Policy {
            jp: v[0].max(1.0),
            jd: v[1].max(0.5),
            reference: Reference {
                phi0,
                delta: v[6],
                duration_s: v[2].max(0.0),
                harmonics: [v[3], v[4], v[5]],
            },
        }
    }
}
