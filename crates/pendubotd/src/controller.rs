//! What the loop runs each period: the hybrid controller of the paper ([`HybridMode`], through
//! `pendubot_runner::ControlLoop`, the one control path) or the open-loop identification
//! excitation of section III-A ([`ExciteMode`]).
//!
//! Both read the board, estimate, decide, write and reload the watchdog in that order, and on any
//! failure drive the output to zero and disable the amplifier before returning the error.
//!
//! Excite mode is `pendubot_runner::excite::ExciteLoop`, the same period `pendubot sim --mode
//! excite` runs: the seeded excitation, a plain observer for the logged estimates, q = 0, p = 0
//! throughout, with a "start" and an "excitation done" mode record.
//!
//! Real-time contract: [`Controller::period`] does not allocate, block or panic while the board
//! is healthy; only building a fault's message allocates.

use pendubot_control::{Hybrid, Jump, Mode};
use pendubot_daq::{Angles, Board, BoardError};
use pendubot_model::State;
use pendubot_planner::handoff::LoopSide;
use pendubot_runner::excite::ExciteLoop;
use pendubot_runner::{ControlLoop, LoopFault, Period};

/// One period's measurement, estimate and decision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// The measured angles.
    pub y: Angles,
    /// The command written, N·m.
    pub u: f64,
    /// The estimate x̂ after this period's measurement.
    pub x_hat: State,
    /// The supervisor's mode after this period.
    pub mode: Mode,
    /// The supervisor's timer τ, s.
    pub tau: f64,
    /// The jump taken this period, if any.
    pub jump: Option<Jump>,
    /// V_u(x̂).
    pub v_u: f64,
    /// V_r(x̂).
    pub v_r: f64,
    /// W_r(x̂).
    pub w_r: f64,
}

/// Why a period failed; the output is already zero and the amplifier off.
#[derive(Debug, Clone, PartialEq)]
pub enum PeriodFault {
    /// The board failed.
    Board(String),
    /// The estimate became non-finite.
    Estimate,
}

impl std::fmt::Display for PeriodFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PeriodFault::Board(m) => write!(f, "board error: {m}"),
            PeriodFault::Estimate => f.write_str("the state estimate is not finite"),
        }
    }
}

/// A controller with its board, run once per period by the loop.
pub trait Controller {
    /// The board it drives.
    type Board: Board;

    /// One period: read, estimate, decide, write, heartbeat. `elapsed` is the number of
    /// periods since the last one (1 normally, n after n − 1 skipped deadlines), so the
    /// controller's time, timers and estimate advance by the time that really passed.
    fn period(&mut self, elapsed: u32) -> Result<Step, PeriodFault>;

    /// The board (for the loop's safe stop).
    fn board(&mut self) -> &mut Self::Board;

    /// The mode in force (for the status line before the first period).
    fn mode(&self) -> Mode;
}

/// The hybrid controller through `pendubot_runner::ControlLoop`.
#[derive(Debug)]
pub struct HybridMode<B: Board> {
    /// The wired control path.
    pub inner: ControlLoop<B>,
    /// The loop's end of the planner hand-off (issue 14), when the planner is on.
    planner: Option<LoopSide>,
}

impl<B: Board> HybridMode<B> {
    /// Wires `board` and `hybrid`.
    pub fn new(board: B, hybrid: Hybrid) -> Self {
        Self {
            inner: ControlLoop::new(board, hybrid),
            planner: None,
        }
    }

    /// Wires `board` and `hybrid` with the loop's end of a planner thread's hand-off: each
    /// period reads the latest plan and publishes the estimate, both wait-free.
    pub fn with_planner(board: B, hybrid: Hybrid, planner: LoopSide) -> Self {
        Self {
            inner: ControlLoop::new(board, hybrid),
            planner: Some(planner),
        }
    }
}

fn board_fault<E: BoardError>(e: &E) -> PeriodFault {
    PeriodFault::Board(e.to_string())
}

impl<B: Board> Controller for HybridMode<B> {
    type Board = B;

    #[inline]
    fn period(&mut self, elapsed: u32) -> Result<Step, PeriodFault> {
        let plan = self.planner.as_mut().and_then(LoopSide::plan);
        let result = self.inner.period_elapsed(elapsed, plan);
        if let (Some(side), Ok(_)) = (self.planner.as_mut(), &result) {
            side.publish(&self.inner.hybrid);
        }
        step(result)
    }

    fn board(&mut self) -> &mut B {
        &mut self.inner.board
    }

    fn mode(&self) -> Mode {
        self.inner.hybrid.mode()
    }
}

/// The mode logged in excite mode.
pub use pendubot_runner::excite::EXCITE_MODE;

/// Open-loop excitation with an observer for the logged estimates, through
/// `pendubot_runner::excite::ExciteLoop` (the same period `pendubot sim --mode excite` runs).
#[derive(Debug)]
pub struct ExciteMode<B: Board> {
    /// The wired excitation period.
    pub inner: ExciteLoop<B>,
}

impl<B: Board> ExciteMode<B> {
    /// The loop's controller for the excite period `inner`.
    pub fn new(inner: ExciteLoop<B>) -> Self {
        Self { inner }
    }
}

/// A period of the shared control path as the loop's [`Step`].
fn step<E: BoardError>(r: Result<Period, LoopFault<E>>) -> Result<Step, PeriodFault> {
    match r {
        Ok(p) => Ok(Step {
            y: p.y,
            u: p.out.u,
            x_hat: p.out.x_hat,
            mode: p.out.mode,
            tau: p.out.tau,
            jump: p.out.jump,
            v_u: p.out.v_u,
            v_r: p.out.v_r,
            w_r: p.out.w_r,
        }),
        Err(LoopFault::Board(e)) => Err(board_fault(&e)),
        Err(LoopFault::Estimate) => Err(PeriodFault::Estimate),
        // The daemon runs its monitor in the loop body (rtloop), not in the control path's.
        Err(LoopFault::Safety(f)) => Err(PeriodFault::Board(format!("safety monitor: {f}"))),
    }
}

impl<B: Board> Controller for ExciteMode<B> {
    type Board = B;

    #[inline]
    fn period(&mut self, elapsed: u32) -> Result<Step, PeriodFault> {
        step(self.inner.period(elapsed))
    }

    fn board(&mut self) -> &mut B {
        &mut self.inner.board
    }

    fn mode(&self) -> Mode {
        EXCITE_MODE
    }
}
