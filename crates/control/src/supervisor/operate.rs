//! What the daemon's commands do to the supervisor (issue 21, not in the paper): while the
//! daemon is disarmed or faulted only the observer runs ([`Hybrid::observe_elapsed`], zero
//! torque, no jump set evaluated, the loop time kept); a disarm takes the supervisor back to
//! recovery ([`Hybrid::idle`]); `hold` keeps it from starting a throw towards `A_u`
//! ([`Hybrid::set_hold`]: `S_r→u` and `S_plan` never hold); and the live parameters
//! (`planner.enabled`, `planner.max_misses`, `planner.backoff_s`, `throw.family_retries`) change
//! between two periods. Called by [`crate::operate::Operated`] at a period boundary.
//!
//! Real-time contract: nothing here allocates, does I/O or panics.

use super::{CATCH_HOLD_S, Hybrid, Jump, MAX_ELAPSED_PERIODS, Mode, Output, Reason};
use nalgebra::Vector2;

impl Hybrid {
    /// One period of the observer alone on the measured angles `y` after `periods` periods,
    /// with the input applied over the last period (zero unless [`Hybrid::applied`] said
    /// otherwise): the command is zero, no jump set is evaluated, the mode stays, the loop time
    /// advances. The first period starts the observer as [`Hybrid::step_elapsed`] does.
    pub fn observe_elapsed(&mut self, y: Vector2<f64>, periods: u32) -> Output {
        let n = periods.clamp(1, MAX_ELAPSED_PERIODS);
        let pending = self.pending.take();
        let (x_hat, start) = self.advance_observer(y, n, false);
        // The laws' velocity filter starts again when the laws next run.
        self.filter.reset();
        let jump = start.or(pending);
        self.u_prev = 0.0;
        let fault = !x_hat.iter().all(|v| v.is_finite());
        self.output(0.0, x_hat, jump, fault)
    }

    /// The input `u` another law applied over the period just observed (the excitation): the
    /// observer integrates it at the next period.
    pub fn applied(&mut self, u: f64) {
        self.u_prev = u;
    }

    /// Back to recovery after a disarm or a fault: τ = 0, no catch pending a verdict, no
    /// command held; the jump (reason [`Reason::Disarmed`]) is reported with the next output.
    /// The throw families keep what they learnt.
    pub fn idle(&mut self) {
        let from = self.mode;
        self.mode = Mode {
            p: from.p,
            ..Mode::START
        };
        self.tau = 0.0;
        self.u_prev = 0.0;
        self.landed_from = None;
        self.landed_from_plan = false;
        self.pending = Some(Jump {
            from,
            to: self.mode,
            reason: Reason::Disarmed,
        });
    }

    /// The observer starts again at the next measurement (after a non-finite estimate).
    pub fn restart_observer(&mut self) {
        self.started = false;
        self.u_prev = 0.0;
        self.filter.reset();
        self.delay_learnt = false;
    }

    /// Armed: the supervisor runs from the next period; the jump (reason [`Reason::Armed`])
    /// is reported with it.
    pub fn armed(&mut self) {
        self.pending = Some(Jump {
            from: self.mode,
            to: self.mode,
            reason: Reason::Armed,
        });
    }

    /// `hold`: no throw towards `A_u` is started (`S_r→u` and `S_plan` never hold); the
    /// catches and the throws towards `A_r` stay.
    pub fn set_hold(&mut self, hold: bool) {
        self.hold = hold;
    }

    /// Whether `hold` is on.
    pub fn holding(&self) -> bool {
        self.hold
    }

    /// Whether x̂ is at rest: finite and inside the catch set at `A_r`, `V_r(x̂) ≤ c_r`.
    pub fn at_rest(&self) -> bool {
        let x = self.observer.x_hat();
        x.iter().all(|v| v.is_finite()) && self.params.kappa_r.v(&x) <= self.params.sets.c_r
    }

    /// `planner.enabled` while running: off parks the planner's rules (the controller is the
    /// paper's from the next period); on needs a planner that was configured at the start.
    pub fn set_planner_enabled(&mut self, on: bool) -> Result<(), &'static str> {
        match (on, self.params.planner, self.planner_parked) {
            (true, Some(_), _) | (false, None, _) => Ok(()),
            (true, None, Some(p)) => {
                self.params.planner = Some(p);
                self.planner_parked = None;
                Ok(())
            }
            (true, None, None) => Err(
                "the planner was not started (planner.enabled = false at the start): it needs a restart",
            ),
            (false, Some(p), _) => {
                self.planner_parked = Some(p);
                self.params.planner = None;
                // A planned throw in progress is left for recovery at the next period.
                if self.mode.q.is_planned() {
                    self.plan_left_at = self.time();
                }
                Ok(())
            }
        }
    }

    /// Whether the planner is on.
    pub fn planner_enabled(&self) -> bool {
        self.params.planner.is_some()
    }

    /// The planned throw's retry rules while running: `planner.max_misses` and
    /// `planner.backoff_s` (already validated), in force at the next miss.
    pub fn set_plan_retry(&mut self, max_misses: Option<u32>, backoff_s: Option<f64>) {
        for cfg in [&mut self.params.planner, &mut self.planner_parked]
            .into_iter()
            .flatten()
        {
            if let Some(m) = max_misses {
                cfg.rules.max_misses = m;
            }
            if let Some(b) = backoff_s {
                cfg.rules.backoff_s = b;
            }
        }
    }

    /// The planned throw's rules, whether the planner is on or parked.
    pub fn plan_rules(&self) -> Option<crate::PlanRules> {
        self.params.planner.or(self.planner_parked).map(|p| p.rules)
    }

    /// `throw.family_retries` while running (already validated), in force at the next miss.
    pub fn set_family_retries(&mut self, n: u8) {
        self.params.family_retries = n;
    }

    /// Whether a catch landed by a throw is still being judged ([`CATCH_HOLD_S`]).
    pub fn catch_pending(&self) -> bool {
        (self.landed_from.is_some() || self.landed_from_plan) && self.tau < CATCH_HOLD_S
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::paper_params;
    use super::*;
    use pendubot_model::Equilibrium;

    fn rest_y() -> Vector2<f64> {
        let r = Equilibrium::Rest.state();
        Vector2::new(r[0], r[2])
    }

    #[test]
    fn observing_gives_zero_torque_keeps_the_mode_and_advances_the_loop_time() {
        let mut h = Hybrid::new(paper_params());
        let first = h.observe_elapsed(rest_y(), 1);
        assert_eq!(first.jump.map(|j| j.reason), Some(Reason::Start));
        for _ in 0..2000 {
            let o = h.observe_elapsed(rest_y(), 1);
            assert_eq!(o.u, 0.0);
            assert!(o.jump.is_none());
            assert_eq!(o.mode, Mode::START);
        }
        assert!((h.time() - 2000.0 * paper_params().ts).abs() < 1e-9);
        assert!(h.at_rest());
    }

    #[test]
    fn hold_starts_no_throw_from_rest_and_swing_up_does() {
        let mut held = Hybrid::new(paper_params());
        held.set_hold(true);
        let mut free = Hybrid::new(paper_params());
        let (mut held_q, mut free_q) = (Vec::new(), Vec::new());
        for _ in 0..400 {
            held_q.push(held.step(rest_y()).mode.q);
            free_q.push(free.step(rest_y()).mode.q);
        }
        assert!(free_q.iter().any(|q| q.is_throw()), "{free_q:?}");
        assert!(!held_q.iter().any(|q| q.is_throw()), "{held_q:?}");
        assert!(held_q.iter().any(|q| q.is_catch()), "{held_q:?}");
    }

    #[test]
    fn idle_returns_to_recovery_and_reports_the_jump_once() {
        let mut h = Hybrid::new(paper_params());
        for _ in 0..400 {
            h.step(rest_y());
        }
        assert_ne!(h.mode(), Mode::START);
        h.idle();
        let o = h.observe_elapsed(rest_y(), 1);
        let j = o.jump.unwrap();
        assert_eq!((j.to, j.reason), (Mode::START, Reason::Disarmed));
        assert!(h.observe_elapsed(rest_y(), 1).jump.is_none());
        h.armed();
        assert_eq!(h.step(rest_y()).jump.map(|j| j.reason), Some(Reason::Armed));
    }

    #[test]
    fn the_planner_can_be_parked_but_not_started_late() {
        let mut h = Hybrid::new(paper_params());
        assert!(h.set_planner_enabled(false).is_ok());
        assert!(h.set_planner_enabled(true).is_err());
        let mut p = paper_params();
        p.planner = Some(crate::PlannerConfig::default());
        let mut h = Hybrid::new(p);
        h.set_planner_enabled(false).unwrap();
        assert!(!h.planner_enabled());
        h.set_plan_retry(Some(7), Some(2.5));
        h.set_planner_enabled(true).unwrap();
        let r = h.plan_rules().unwrap();
        assert_eq!((r.max_misses, r.backoff_s), (7, 2.5));
    }
}
