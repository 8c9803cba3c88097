//! The open-loop identification excitation of section III-A as a [`Law`]: the daemon's
//! `--mode excite` and `pendubot sim --mode excite` both run it through the one control path
//! (`pendubot_runner::ControlLoop`).
//!
//! Each period runs a plain observer on the measurements and the inputs applied (so the logged
//! x̂, V_u, V_r and W_r mean what they mean in hybrid mode) and commands the seeded excitation,
//! saturated at the board's limit so that the log records what the board applies. The
//! supervisor does not run: the mode is [`EXCITE_MODE`] (q = 4, p = 0, τ = 0; logs written
//! before issue 20 carry q = 0, p = 0) throughout, with a "start: excitation" and an
//! "excitation done: zero torque" jump. After skipped periods the
//! draws they would have made are passed over, so the schedule keeps to the clock.
//!
//! Real-time contract: [`Law::step`] allocates nothing and does not panic.

use crate::excitation::Excitation;
use crate::observer::ObserverGain;
use crate::{Jump, Law, Mode, Observer, Output, Plan, Reason, Stabilizer};
use nalgebra::Vector2;
use pendubot_model::{State, Theta, saturate};

/// The mode logged in excite mode: [`Mode::EXCITE`] (q = 4, p = 0).
pub const EXCITE_MODE: Mode = Mode::EXCITE;

/// The excitation and its observer.
#[derive(Debug, Clone)]
pub struct Excite {
    observer: Observer,
    excitation: Excitation,
    theta: Theta,
    kappa_u: Stabilizer,
    kappa_r: Stabilizer,
    ts: f64,
    torque_limit_nm: f64,
    u_prev: f64,
    started: bool,
    done_reported: bool,
}

impl Excite {
    /// `excitation` at period `ts`, saturated at `torque_limit_nm` (the board's); the observer
    /// runs on `theta` with gain `l`, and `kappa_u`, `kappa_r` give the logged V_u, V_r.
    pub fn new(
        excitation: Excitation,
        theta: Theta,
        l: ObserverGain,
        kappa_u: Stabilizer,
        kappa_r: Stabilizer,
        ts: f64,
        torque_limit_nm: f64,
    ) -> Excite {
        Excite {
            observer: Observer::new(theta, l, State::zeros()),
            excitation,
            theta,
            kappa_u,
            kappa_r,
            ts,
            torque_limit_nm,
            u_prev: 0.0,
            started: false,
            done_reported: false,
        }
    }

    /// Whether the excitation has ended (the output is zero from then on).
    pub fn is_finished(&self) -> bool {
        self.excitation.is_finished()
    }
}

impl Law for Excite {
    #[inline]
    fn step(&mut self, y: Vector2<f64>, periods: u32, _plan: Option<&Plan>) -> Output {
        let mut jump = None;
        let x_hat = if self.started {
            for _ in 1..periods {
                self.excitation.sample();
            }
            self.observer
                .step_periods(y, self.u_prev, self.ts, periods.max(1))
        } else {
            self.started = true;
            self.observer.reset(y);
            jump = Some(Jump {
                from: EXCITE_MODE,
                to: EXCITE_MODE,
                reason: Reason::ExcitationStart,
            });
            self.observer.x_hat
        };
        let fault = !x_hat.iter().all(|v| v.is_finite());
        let u = if fault {
            0.0
        } else {
            saturate(self.excitation.sample(), self.torque_limit_nm)
        };
        if self.excitation.is_finished() && !self.done_reported {
            self.done_reported = true;
            jump = Some(Jump {
                from: EXCITE_MODE,
                to: EXCITE_MODE,
                reason: Reason::ExcitationDone,
            });
        }
        self.u_prev = u;
        Output {
            u,
            x_hat,
            mode: EXCITE_MODE,
            tau: 0.0,
            jump,
            v_u: self.kappa_u.v(&x_hat),
            v_r: self.kappa_r.v(&x_hat),
            w_r: self.theta.w_r(&x_hat),
            fault,
        }
    }

    fn mode(&self) -> Mode {
        EXCITE_MODE
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::excitation::ExcitationConfig;
    use pendubot_model::{Equilibrium, Matrix4};

    fn law(limit: f64) -> Excite {
        law_of(2.0, 1.0, limit)
    }

    /// An excitation law at T_s = 0.5 ms, u uniform in ±`u_max` held 10 ms for `duration_s`,
    /// saturated at `limit`, with zero observer gain and unit stabilizers (seed 3).
    pub(crate) fn law_of(u_max: f64, duration_s: f64, limit: f64) -> Excite {
        let ec = ExcitationConfig {
            u_min: -u_max,
            u_max,
            hold_s: 0.01,
            duration_s,
            ts: 0.0005,
        };
        Excite::new(
            Excitation::new(&ec, 3).unwrap(),
            Theta::PAPER,
            ObserverGain::zeros(),
            Stabilizer::new(Equilibrium::Upright, [0.0; 4], Matrix4::identity()),
            Stabilizer::new(Equilibrium::Rest, [0.0; 4], Matrix4::identity()),
            0.0005,
            limit,
        )
    }

    #[test]
    fn skipped_periods_pass_their_draws_over_and_the_command_is_saturated() {
        let rest = Equilibrium::Rest.state();
        let y = Vector2::new(rest[0], rest[2]);
        // One law steps period by period; the other skips periods 2..=40 (one step of 40).
        let (mut every, mut skipping) = (law(0.5), law(0.5));
        let mut u_every = Vec::new();
        for _ in 0..41 {
            u_every.push(every.step(y, 1, None).u);
        }
        skipping.step(y, 1, None);
        let u_after_skip = skipping.step(y, 40, None).u;
        assert_eq!(u_after_skip, u_every[40]);
        assert!(u_every.iter().all(|u| u.abs() <= 0.5));
        assert!(u_every.iter().any(|u| u.abs() == 0.5), "{u_every:?}");
    }

    #[test]
    fn a_non_finite_estimate_is_a_fault_with_zero_command() {
        let mut l = law(1.0);
        let out = l.step(Vector2::new(f64::NAN, 0.0), 1, None);
        assert!(out.fault);
        assert_eq!(out.u, 0.0);
    }
}
