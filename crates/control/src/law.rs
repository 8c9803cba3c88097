//! What a control period runs between the board's read and write: a [`Law`]. The one control
//! path (`pendubot_runner::ControlLoop`) is generic over it, with two laws: the paper's
//! [`Hybrid`] controller (section III) and the open-loop identification [`Excite`] of
//! section III-A (`crate::excite`).
//!
//! Real-time contract: [`Law::step`] allocates nothing, does no I/O and does not panic.

use crate::operate::{Goal, Param};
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

    /// One period while the daemon is disarmed or faulted (issue 21): the observer alone,
    /// a zero command, no jump set evaluated. Provided: [`Law::step`] with the command zeroed
    /// (a law the daemon never disarms).
    fn observe(&mut self, y: Vector2<f64>, periods: u32) -> Output {
        let mut out = self.step(y, periods, None);
        out.u = 0.0;
        out
    }

    /// Arms towards `goal` at the next period, or says why not. Provided: refuses (a law that
    /// takes no commands: `pendubot sim`, the daemon's `--mode excite`).
    fn start_goal(&mut self, goal: Goal) -> Result<(), &'static str> {
        let _ = goal;
        Err("this run's controller takes no commands")
    }

    /// The goal in force while armed; None for a law without goals.
    fn goal(&self) -> Option<Goal> {
        None
    }

    /// Whether the goal has ended by itself (the excitation is done): the daemon disarms.
    fn goal_done(&self) -> bool {
        false
    }

    /// Whether the estimate is at rest (what `reset` needs).
    fn at_rest(&self) -> bool {
        false
    }

    /// The observer starts again at the next measurement (after a non-finite estimate).
    fn restart_observer(&mut self) {}

    /// Sets a live parameter (already validated) at a period boundary, or says why not.
    fn set_param(&mut self, p: Param) -> Result<(), &'static str> {
        let _ = p;
        Err("this run's controller has no live parameters")
    }

    /// The value of the live parameter `key` in force (booleans as 0 or 1); None where the
    /// law has no such parameter.
    fn param(&self, key: &str) -> Option<f64> {
        let _ = key;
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
