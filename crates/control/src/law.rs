//! What a control period runs between the board's read and write: a [`Law`]. The one control
//! path (`pendubot_runner::ControlLoop`) is generic over it, with two laws: the paper's
//! [`Hybrid`] controller (section III) and the open-loop identification [`Excite`] of
//! section III-A (`crate::excite`).
//!
//! Real-time contract: [`Law::step`] allocates nothing, does no I/O and does not panic.

use crate::{Hybrid, Mode, Output, Plan};
use nalgebra::Vector2;

/// A control law of the loop: from the measured angles to the command, the estimate and the
/// mode to log.
pub trait Law {
    /// One period on the measured angles `y` = (φ1, φ2), after `periods` control periods
    /// (1 normally, n after n − 1 skipped ones), with the planner's latest `plan` if there is
    /// one. A non-finite estimate sets [`Output::fault`] and a zero command.
    fn step(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output;

    /// The mode in force (before the first period: the mode it starts in).
    fn mode(&self) -> Mode;

    /// The hybrid controller behind this law, which the planner's hand-off reads; None for a
    /// law the planner does not serve.
    fn hybrid(&self) -> Option<&Hybrid> {
        None
    }
}

impl Law for Hybrid {
    #[inline]
    fn step(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output {
        self.step_elapsed(y, periods, plan)
    }

    fn mode(&self) -> Mode {
        Hybrid::mode(self)
    }

    fn hybrid(&self) -> Option<&Hybrid> {
        Some(self)
    }
}
