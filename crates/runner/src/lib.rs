//! The control path, once: [`ControlLoop::period`] reads the board, runs a law (the paper's
//! hybrid controller, or the identification excitation: `pendubot_control::Law`), checks the
//! safety monitor, and writes the command — the same code in the daemon's real-time loop (real
//! clock) and in `pendubot sim`, the design tools and the tests (virtual time, through
//! [`simulate`](sim::simulate)). Only the clock and the board differ, never this path. The log
//! records of a period are built once too ([`log_records`]).
//!
//! Safety: any board error, a non-finite estimate or a safety trip drives the output to zero
//! and disables the amplifier before the error is returned; a trip does so before the period's
//! command is written.
//!
//! Real-time contract: `period` allocates nothing, does no I/O besides the board, and does not
//! panic.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod bench;
pub mod grid;
pub mod runtime;
pub mod sim;
pub mod stepper;

use nalgebra::Vector2;
use pendubot_control::safety::SafetyMonitor;
use pendubot_control::{Hybrid, Law, Output, Plan};
use pendubot_daq::{Angles, Board, ErrorKind};

pub use runtime::{Fault, RunResult, Runtime, Shared, Stop};

/// Why a period could not complete.
#[derive(Debug, thiserror::Error)]
pub enum LoopFault<E: std::error::Error + 'static> {
    /// The board failed; the output was zeroed.
    #[error("board error: {0}")]
    Board(#[source] E),
    /// The estimate became non-finite; the output was zeroed.
    #[error("the state estimate is not finite")]
    Estimate,
    /// The safety monitor tripped (before the command was written); the output was zeroed.
    #[error("safety monitor tripped: {0}")]
    Safety(pendubot_control::safety::Fault),
}

impl<E: pendubot_daq::BoardError> LoopFault<E> {
    /// The kind of the fault, for deciding what to do.
    pub fn kind(&self) -> ErrorKind {
        match self {
            LoopFault::Board(e) => e.kind(),
            LoopFault::Estimate | LoopFault::Safety(_) => ErrorKind::Fault,
        }
    }
}

/// What one period measured and decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Period {
    /// The period's index from the start.
    pub k: u64,
    /// The measured angles.
    pub y: Angles,
    /// The controller's output.
    pub out: Output,
}

/// The board and the law, wired: the hybrid controller by default, or the excitation
/// (`ControlLoop<B, pendubot_control::Excite>`).
#[derive(Debug)]
pub struct ControlLoop<B: Board, L: Law = Hybrid> {
    /// The board.
    pub board: B,
    /// The law.
    pub law: L,
    /// The optional safety monitor (`[safety]`), checked every period before the write.
    pub safety: Option<SafetyMonitor>,
    k: u64,
    active: bool,
}

impl<B: Board, L: Law> ControlLoop<B, L> {
    /// Wires a board and a law.
    pub fn new(board: B, law: L) -> ControlLoop<B, L> {
        ControlLoop {
            board,
            law,
            safety: None,
            k: 0,
            active: false,
        }
    }

    /// With the safety monitor `monitor`: a period whose measurement or estimate trips it
    /// stops safely before writing its command.
    pub fn with_safety(mut self, monitor: SafetyMonitor) -> ControlLoop<B, L> {
        self.safety = Some(monitor);
        self
    }

    /// Periods completed so far.
    pub fn periods(&self) -> u64 {
        self.k
    }

    /// One control period without a plan: read, estimate, decide, write, heartbeat (the
    /// control path's own tests and benchmark; every run steps it through [`Runtime`]).
    #[inline]
    pub fn period(&mut self) -> Result<Period, LoopFault<B::Error>> {
        self.period_elapsed(1, None)
    }

    /// One control period after `periods` control periods (n after n − 1 skipped ones), with
    /// the planner's latest `plan` read in place: the controller integrates the time that
    /// passed (`Hybrid::step_elapsed`). The runtime's one call of the control path.
    #[inline]
    pub fn period_elapsed(
        &mut self,
        periods: u32,
        plan: Option<&Plan>,
    ) -> Result<Period, LoopFault<B::Error>> {
        let y = match self.board.read_angles() {
            Ok(y) => y,
            Err(e) => return Err(self.fail(LoopFault::Board(e))),
        };
        // The board lifecycle: live only after a good read (amplifier on, watchdog armed).
        if !self.active {
            if let Err(e) = self.board.activate() {
                return Err(self.fail(LoopFault::Board(e)));
            }
            self.active = true;
        }
        if let Some(dv) = self.board.velocity_perturbation() {
            self.law.perturb_velocity(dv);
        }
        let out = self.law.step(Vector2::new(y.phi1, y.phi2), periods, plan);
        if out.fault {
            return Err(self.fail(LoopFault::Estimate));
        }
        if let Some(mon) = self.safety.as_mut()
            && let Err(f) = mon.check(y.into(), &out.x_hat)
        {
            let f = f.clone();
            return Err(self.fail(LoopFault::Safety(f)));
        }
        if let Err(e) = self.board.write_torque(out.u) {
            return Err(self.fail(LoopFault::Board(e)));
        }
        if let Err(e) = self.board.heartbeat() {
            return Err(self.fail(LoopFault::Board(e)));
        }
        let k = self.k;
        self.k += 1;
        Ok(Period { k, y, out })
    }

    /// One period with the motor not driven (the daemon disarmed or faulted, issue 21): read;
    /// a live board is deactivated first (zero, then the amplifier off); the law's observer
    /// alone ([`Law::observe`]); nothing written, no heartbeat (the watchdog stopped with the
    /// amplifier). The safety monitor forgets its last measurement, so arming compares nothing
    /// stale.
    #[inline]
    pub fn observe_elapsed(&mut self, periods: u32) -> Result<Period, LoopFault<B::Error>> {
        let y = match self.board.read_angles() {
            Ok(y) => y,
            Err(e) => return Err(self.fail(LoopFault::Board(e))),
        };
        if self.active
            && let Err(e) = self.deactivate()
        {
            return Err(self.fail(LoopFault::Board(e)));
        }
        if let Some(mon) = self.safety.as_mut() {
            mon.forget();
        }
        let out = self.law.observe(Vector2::new(y.phi1, y.phi2), periods);
        if out.fault {
            return Err(LoopFault::Estimate);
        }
        let k = self.k;
        self.k += 1;
        Ok(Period { k, y, out })
    }

    /// Whether the board is live (activated by a period, not deactivated since).
    pub fn is_active(&self) -> bool {
        self.active
    }

    /// The board made safe: zero torque, then the amplifier off ([`Board::deactivate`]),
    /// whether or not it was live; the next period activates it again.
    pub fn deactivate(&mut self) -> Result<(), B::Error> {
        self.active = false;
        self.board.deactivate()
    }

    /// Zero torque and amplifier off first, then hand the fault back.
    fn fail(&mut self, f: LoopFault<B::Error>) -> LoopFault<B::Error> {
        let _ = self.deactivate();
        f
    }
}

/// The log records of one period: its `/pendubot/state` sample and, on a jump, its
/// `/pendubot/mode` change. `t` is the period's time from the run start, s.
#[inline]
pub fn log_records(
    t: f64,
    p: &Period,
) -> (pendubot_log::StateSample, Option<pendubot_log::ModeChange>) {
    let o = &p.out;
    let state = pendubot_log::StateSample {
        t,
        x_hat: [o.x_hat[0], o.x_hat[1], o.x_hat[2], o.x_hat[3]],
        phi_meas: [p.y.phi1, p.y.phi2],
        u: o.u,
        q: o.mode.q.value(),
        p: o.mode.p,
        tau: o.tau,
        v_u: o.v_u,
        v_r: o.v_r,
        w_r: o.w_r,
    };
    let mode = o.jump.map(|j| pendubot_log::ModeChange {
        t,
        from_q: j.from.q.value(),
        to_q: j.to.q.value(),
        p: j.to.p,
        reason: j.reason.as_str(),
    });
    (state, mode)
}
