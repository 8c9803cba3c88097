//! The open-loop identification excitation of section III-A as a control period, once: the
//! daemon's `--mode excite` and `pendubot sim --mode excite` both run [`ExciteLoop::period`].
//!
//! Each period reads the board, runs a plain observer on the measurements and the inputs
//! applied (so the logged x̂, V_u, V_r and W_r mean what they mean in hybrid mode), writes the
//! seeded excitation (saturated at the board's limit, so the log records what the board
//! applies), and reloads the watchdog — in that order; on any failure it drives the output to
//! zero and disables the amplifier before returning the error. The supervisor does not run:
//! the mode is [`EXCITE_MODE`] (q = 0, p = 0, τ = 0) throughout, with a "start: excitation" and
//! an "excitation done: zero torque" jump.
//!
//! Real-time contract: `period` allocates nothing, does no I/O besides the board, and does
//! not panic.

use crate::{LoopFault, Period};
use nalgebra::Vector2;
use pendubot_control::excitation::Excitation;
use pendubot_control::{Jump, Mode, Observer, Output, Q, Reason, Stabilizer};
use pendubot_daq::Board;
use pendubot_model::{State, Theta, saturate};

/// The mode logged in excite mode.
pub const EXCITE_MODE: Mode = Mode {
    q: Q::Recovery,
    p: 0,
};

/// The excitation, its observer and the board.
#[derive(Debug)]
pub struct ExciteLoop<B: Board> {
    /// The board.
    pub board: B,
    observer: Observer,
    excitation: Excitation,
    theta: Theta,
    kappa_u: Stabilizer,
    kappa_r: Stabilizer,
    ts: f64,
    u_prev: f64,
    started: bool,
    done_reported: bool,
    k: u64,
}

impl<B: Board> ExciteLoop<B> {
    /// `excitation` on `board`; the observer runs on `theta` with gain `l`, and `kappa_u`,
    /// `kappa_r` give the logged V_u, V_r.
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
            k: 0,
        }
    }

    /// Whether the excitation has ended (the output is zero from then on).
    pub fn is_finished(&self) -> bool {
        self.excitation.is_finished()
    }

    fn fail(&mut self, f: LoopFault<B::Error>) -> LoopFault<B::Error> {
        let _ = self.board.safe_stop();
        f
    }

    /// One period after `elapsed` periods (1 normally; the draws of skipped periods are passed
    /// over, so the schedule keeps to the clock, and the observer integrates the time).
    #[inline]
    pub fn period(&mut self, elapsed: u32) -> Result<Period, LoopFault<B::Error>> {
        let y = match self.board.read_angles() {
            Ok(y) => y,
            Err(e) => return Err(self.fail(LoopFault::Board(e))),
        };
        let yv = Vector2::new(y.phi1, y.phi2);
        let mut jump = None;
        let x_hat = if self.started {
            for _ in 1..elapsed {
                self.excitation.sample();
            }
            self.observer
                .step_periods(yv, self.u_prev, self.ts, elapsed.max(1))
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
            return Err(self.fail(LoopFault::Estimate));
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
            return Err(self.fail(LoopFault::Board(e)));
        }
        if let Err(e) = self.board.heartbeat() {
            return Err(self.fail(LoopFault::Board(e)));
        }
        self.u_prev = u;
        let k = self.k;
        self.k += 1;
        Ok(Period {
            k,
            y,
            out: Output {
                u,
                x_hat,
                mode: EXCITE_MODE,
                tau: 0.0,
                jump,
                v_u: self.kappa_u.v(&x_hat),
                v_r: self.kappa_r.v(&x_hat),
                w_r: self.theta.w_r(&x_hat),
                fault: false,
            },
        })
    }
}
