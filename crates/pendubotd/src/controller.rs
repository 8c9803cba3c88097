//! What the loop runs each period: the hybrid controller of the paper ([`HybridMode`], through
//! `pendubot_runner::ControlLoop`, the one control path) or the open-loop identification
//! excitation of section III-A ([`ExciteMode`]).
//!
//! Both read the board, estimate, decide, write and reload the watchdog in that order, and on any
//! failure drive the output to zero and disable the amplifier before returning the error.
//!
//! In excite mode the command is the seeded `pendubot_control::excitation::Excitation` (saturated at the
//! board's torque limit, so the log records what the board applies), and a plain
//! `pendubot_control::Observer` runs on the same measurements and inputs as in hybrid mode, so
//! the logged `x̂`, V_u, V_r and W_r mean the same thing in both modes. The supervisor does not
//! run: q = 0, p = 0 throughout, with a "start" and an "excitation done" mode record.
//!
//! Real-time contract: [`Controller::period`] does not allocate, block or panic while the board
//! is healthy; only building a fault's message allocates.

use nalgebra::Vector2;
use pendubot_control::excitation::Excitation;
use pendubot_control::{Hybrid, Jump, Mode, Observer, Reason, Stabilizer};
use pendubot_daq::{Angles, Board, BoardError};
use pendubot_model::{State, Theta, saturate};
use pendubot_planner::handoff::LoopSide;
use pendubot_runner::{ControlLoop, LoopFault};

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

    /// One period: read, estimate, decide, write, heartbeat.
    fn period(&mut self) -> Result<Step, PeriodFault>;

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
    fn period(&mut self) -> Result<Step, PeriodFault> {
        let plan = self.planner.as_mut().and_then(LoopSide::plan);
        let result = self.inner.period_with_plan(plan);
        if let (Some(side), Ok(_)) = (self.planner.as_mut(), &result) {
            side.publish(&self.inner.hybrid);
        }
        match result {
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
        }
    }

    fn board(&mut self) -> &mut B {
        &mut self.inner.board
    }

    fn mode(&self) -> Mode {
        self.inner.hybrid.mode()
    }
}

/// The mode logged in excite mode.
pub const EXCITE_MODE: Mode = Mode { q: 0, p: 0 };

/// Open-loop excitation with an observer for the logged estimates.
#[derive(Debug)]
pub struct ExciteMode<B: Board> {
    board: B,
    observer: Observer,
    excitation: Excitation,
    theta: Theta,
    kappa_u: Stabilizer,
    kappa_r: Stabilizer,
    ts: f64,
    u_prev: f64,
    started: bool,
    done_reported: bool,
}

impl<B: Board> ExciteMode<B> {
    /// Excitation `excitation` on `board`; the observer runs on `theta` with gain `l`, and
    /// `kappa_u`, `kappa_r` give the logged V_u, V_r.
    pub fn new(
        board: B,
        excitation: Excitation,
        theta: Theta,
        l: [[f64; 2]; 4],
        kappa_u: Stabilizer,
        kappa_r: Stabilizer,
        ts: f64,
    ) -> Self {
        Self {
            board,
            observer: Observer::new(theta, l, State::zeros()),
            excitation,
            theta,
            kappa_u,
            kappa_r,
            ts,
            u_prev: 0.0,
            started: false,
            done_reported: false,
        }
    }

    fn fail(&mut self, f: PeriodFault) -> PeriodFault {
        let _ = self.board.safe_stop();
        f
    }
}

impl<B: Board> Controller for ExciteMode<B> {
    type Board = B;

    #[inline]
    fn period(&mut self) -> Result<Step, PeriodFault> {
        let y = match self.board.read_angles() {
            Ok(y) => y,
            Err(e) => return Err(self.fail(board_fault(&e))),
        };
        let yv = Vector2::new(y.phi1, y.phi2);
        let mut jump = None;
        let x_hat = if self.started {
            self.observer.step(yv, self.u_prev, self.ts)
        } else {
            self.started = true;
            self.observer.reset(yv);
            jump = Some(Jump {
                from: EXCITE_MODE,
                to: EXCITE_MODE,
                reason: Reason::ExcitationStart,
            });
            self.observer.x_hat
        };
        if !x_hat.iter().all(|v| v.is_finite()) {
            return Err(self.fail(PeriodFault::Estimate));
        }
        let u = saturate(self.excitation.sample(), self.board.torque_limit_nm());
        if self.excitation.is_finished() && !self.done_reported {
            self.done_reported = true;
            jump = Some(Jump {
                from: EXCITE_MODE,
                to: EXCITE_MODE,
                reason: Reason::ExcitationDone,
            });
        }
        if let Err(e) = self.board.write_torque(u) {
            return Err(self.fail(board_fault(&e)));
        }
        if let Err(e) = self.board.heartbeat() {
            return Err(self.fail(board_fault(&e)));
        }
        self.u_prev = u;
        Ok(Step {
            y,
            u,
            x_hat,
            mode: EXCITE_MODE,
            tau: 0.0,
            jump,
            v_u: self.kappa_u.v(&x_hat),
            v_r: self.kappa_r.v(&x_hat),
            w_r: self.theta.w_r(&x_hat),
        })
    }

    fn board(&mut self) -> &mut B {
        &mut self.board
    }

    fn mode(&self) -> Mode {
        EXCITE_MODE
    }
}
