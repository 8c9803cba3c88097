//! What a control period runs between the board's read and write: a [`Law`]. The one control
//! path (`pendubot_runner::ControlLoop`) is generic over it, with two laws: the paper's
//! [`Hybrid`] controller (section III) and the open-loop identification [`Excite`] of
//! section III-A (`crate::excite`).
//!
//! Real-time contract: [`Law::step`] allocates nothing, does no I/O and does not panic.

use crate::{Hybrid, Mode, Output, Plan, Q};
use nalgebra::Vector2;
use pendubot_model::State;

/// What a plan source needs of the law after a period: the estimate, its loop time and what
/// the supervisor wants (the planner's input, in the daemon and in virtual time alike).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The loop time of x̂, s (0 at the first period).
    pub t: f64,
    /// x̂.
    pub x_hat: State,
    /// Whether the supervisor wants a plan (recovery, rest, planned throw; not suspended).
    pub wants_plan: bool,
    /// The supervisor's q (the law it applies until a new plan arrives).
    pub q: Q,
}

impl Default for Estimate {
    /// The state at t = 0 before any period: zero, no plan wanted, κ0.
    fn default() -> Estimate {
        Estimate {
            t: 0.0,
            x_hat: State::zeros(),
            wants_plan: false,
            q: Q::Recovery,
        }
    }
}

/// A control law of the loop: from the measured angles to the command, the estimate and the
/// mode to log.
pub trait Law {
    /// One period on the measured angles `y` = (φ1, φ2), after `periods` control periods
    /// (1 normally, n after n − 1 skipped ones), with the planner's latest `plan` if there is
    /// one. A non-finite estimate sets [`Output::fault`] and a zero command.
    fn step(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output;

    /// The mode in force (before the first period: the mode it starts in).
    fn mode(&self) -> Mode;

    /// The estimate a plan source reads after each period; None for a law the planner does
    /// not serve (the excitation).
    fn estimate(&self) -> Option<Estimate> {
        None
    }

    /// A perturbation of the estimate's velocities for the next period, rad/s (the simulated
    /// board's velocity noise, `pendubot_daq::Board::velocity_perturbation`); ignored by a law
    /// without an estimate to perturb.
    fn perturb_velocity(&mut self, _dv: [f64; 2]) {}
}

impl Law for Hybrid {
    #[inline]
    fn step(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output {
        self.step_elapsed(y, periods, plan)
    }

    fn mode(&self) -> Mode {
        Hybrid::mode(self)
    }

    #[inline]
    fn perturb_velocity(&mut self, dv: [f64; 2]) {
        Hybrid::perturb_velocity(self, dv);
    }

    #[inline]
    fn estimate(&self) -> Option<Estimate> {
        Some(Estimate {
            t: self.time(),
            x_hat: self.x_hat(),
            wants_plan: self.wants_plan(),
            q: self.mode().q,
        })
    }
}
