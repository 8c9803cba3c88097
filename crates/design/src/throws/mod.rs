//! Throw design (section III-C): search a PFL + PD throw on the plant it will run on, record
//! its input at `T_s` as the open-loop schedule, and check the schedule by open-loop replay from
//! many start points sampled in its throw set S.
//!
//! The paper found its PD gains by trial and error on its hardware; they do not land on the
//! model of eq. (1) (see `docs/throws.md`). So here, as the paper did on its rig, the gains and
//! the reference are chosen by search on the (simulated) plant:
//!
//! * the throw is `u = sat(PFL(x, v))` with `v = J^D (φ̇*(t) − φ̇1) + J^P (φ*(t) − φ1)` (eq. 8
//!   corrected) and a reference `φ*(t) = φ0 + Δ m(t/T) + Σ a_i sin(iπ t/T)` (m: the minimum-jerk
//!   blend; the harmonics let the search shape the motion, e.g. the kick that topples link 2
//!   from `A_ru`);
//! * the PFL uses the controller's model θ, the motion happens on the true plant, and the torque
//!   is saturated at the board's limit, as on a rig;
//! * a candidate's cost is measured by replaying its recording open-loop from a fixed set of
//!   starts sampled in S: the fraction that does not reach the next node's catch set `V ≤ c`,
//!   then how deep the worst of them gets;
//! * the final check replays the chosen schedule from many fresh starts in S and, on landing,
//!   hands over to the node's stabilizer κ (saturated) to confirm the catch holds.
//!
//! The module is split along its jobs: [`reference`] (the link-1 reference and the PD policy),
//! [`rollout`] (recording and replaying a throw, the throw sets S and their sampling) and
//! [`search`] (the search over policies and the landing check).

pub mod reference;
pub mod rollout;
pub mod search;

pub use reference::{Policy, Reference};
pub use rollout::{
    Recording, Replay, ThrowSet, ThrowSetup, in_throw_set, record, record_nominal, replay,
    sample_start,
};
pub use search::{Designed, LandingReport, SearchOptions, landing_check, search};

use pendubot_model::Equilibrium;
use std::f64::consts::PI;

/// The three throws of the paper.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ThrowKind {
    /// α_r→u: from `A_r` to `A_u`.
    RToU,
    /// α_ur→r: from `A_ur` to `A_r`.
    UrToR,
    /// α_ru→r: from `A_ru` to `A_r`.
    RuToR,
}

impl ThrowKind {
    /// All three, in the order they are designed.
    pub const ALL: [ThrowKind; 3] = [ThrowKind::RToU, ThrowKind::UrToR, ThrowKind::RuToR];

    /// The node the throw starts from.
    pub fn start(self) -> Equilibrium {
        match self {
            ThrowKind::RToU => Equilibrium::Rest,
            ThrowKind::UrToR => Equilibrium::UpRest,
            ThrowKind::RuToR => Equilibrium::RestUp,
        }
    }

    /// The node it must land at.
    pub fn target(self) -> Equilibrium {
        match self {
            ThrowKind::RToU => Equilibrium::Upright,
            _ => Equilibrium::Rest,
        }
    }

    /// `r_to_u`, `ur_to_r`, `ru_to_r`: the name in file names and keys.
    pub fn name(self) -> &'static str {
        match self {
            ThrowKind::RToU => "r_to_u",
            ThrowKind::UrToR => "ur_to_r",
            ThrowKind::RuToR => "ru_to_r",
        }
    }

    /// The reference templates the coarse search starts from.
    pub(crate) fn templates(self) -> Vec<Reference> {
        let mut out = Vec::new();
        match self {
            ThrowKind::RToU => {
                for t in [0.0, 0.2, 0.4] {
                    out.push(Reference {
                        phi0: PI,
                        delta: -PI,
                        duration_s: t,
                        harmonics: [0.0; 3],
                    });
                }
            }
            ThrowKind::UrToR => {
                for t in [0.0, 0.3, 0.6, 1.0] {
                    out.push(Reference {
                        phi0: 0.0,
                        delta: PI,
                        duration_s: t,
                        harmonics: [0.0; 3],
                    });
                }
            }
            ThrowKind::RuToR => {
                for t in [0.4, 0.8, 1.2] {
                    for a in [0.3, 0.6, 1.0, 1.5] {
                        out.push(Reference {
                            phi0: PI,
                            delta: 0.0,
                            duration_s: t,
                            harmonics: [a, 0.0, 0.0],
                        });
                        out.push(Reference {
                            phi0: PI,
                            delta: 0.0,
                            duration_s: t,
                            harmonics: [a, -0.5 * a, 0.0],
                        });
                    }
                }
            }
        }
        out
    }
}
