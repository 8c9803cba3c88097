//! The planned throw q = 3 (issue 14, not in the paper): the entry set `S_plan` (a fresh plan
//! whose end lands in `V_u ≤ land_fraction · c_u` and whose trajectory is within half the
//! funnel of x̂), its leaving sets (stale, out of the funnel, τ ≥ τ_plan), and the back-off
//! after `max_misses` planned misses in a row (doubled per back-off, at most 32×). Times are the
//! loop time of [`Hybrid::time`], s. Without a planner none of this holds and the controller is
//! the paper's. Called by the jump table ([`super::sets`]) and [`Hybrid::step_elapsed`].

use super::Hybrid;
use super::mode::{Q, Reason};
use crate::plan::Plan;
use pendubot_model::State;

impl Hybrid {
    /// Whether the planner has work: the planner is on and the mode is recovery, rest or the
    /// planned throw (where a plan can be entered or refreshed).
    pub fn wants_plan(&self) -> bool {
        self.params.planner.is_some()
            && !self.hold
            && matches!(self.mode.q, Q::Recovery | Q::CatchRest | Q::Planned)
            && self.time() >= self.plan_suspended_until
    }

    /// Whether the recorded throws still wait for a plan at loop time `t`, the mode's timer
    /// being `tau`: the planner may throw (on, not held, not suspended) and the mode has not
    /// lasted `planner.wait_s` yet.
    pub(super) fn waits_for_plan(&self, t: f64, tau: f64) -> bool {
        self.params
            .planner
            .is_some_and(|cfg| tau < cfg.rules.wait_s)
            && !self.hold
            && t >= self.plan_suspended_until
    }

    /// Whether planned throws are suspended (after `max_misses` misses in a row) at `t`.
    pub fn plan_suspended(&self, t: f64) -> bool {
        t < self.plan_suspended_until
    }

    /// A planned throw missed: after `max_misses` in a row the planner is suspended for
    /// `backoff_s`, doubled for each back-off since a planned throw last landed and held (at
    /// most 32×), and the paper's path has the arm to itself.
    pub(super) fn plan_missed(&mut self, t: f64) {
        self.plan_misses += 1;
        if let Some(cfg) = self.params.planner
            && self.plan_misses >= cfg.rules.max_misses
        {
            self.plan_misses = 0;
            let factor = f64::from(1u32 << self.plan_backoffs.min(5));
            self.plan_suspended_until = t + cfg.rules.backoff_s * factor;
            self.plan_backoffs = self.plan_backoffs.saturating_add(1);
        }
    }

    /// `x ∈ S_plan` at loop time `t` with `plan` (see the module documentation).
    pub fn in_s_plan(&self, x: &State, t: f64, plan: Option<&Plan>) -> bool {
        let (Some(cfg), Some(plan)) = (self.params.planner, plan) else {
            return false;
        };
        let r = &cfg.rules;
        !plan.is_empty()
            && t >= self.plan_suspended_until
            && plan.t0 > self.plan_left_at
            && t - plan.t0 <= r.max_age_s
            && t < plan.t_end()
            && plan.v_end <= r.land_fraction * self.params.sets.c_u
            && r.in_funnel(&plan.error(x, t), 0.5)
    }

    /// The planned throw's leaving sets at loop time `t`: the reason, if one holds.
    pub(super) fn plan_lost(
        &self,
        x: &State,
        t: f64,
        tau: f64,
        plan: Option<&Plan>,
    ) -> Option<Reason> {
        let cfg = self.params.planner?;
        let r = &cfg.rules;
        let plan = match plan {
            Some(p) if !p.is_empty() && t - p.t0 <= r.max_age_s => p,
            _ => return Some(Reason::PlanStale),
        };
        if !r.in_funnel(&plan.error(x, t), 1.0) {
            return Some(Reason::PlanFunnel);
        }
        (tau >= r.tau_plan_s).then_some(Reason::PlanTimeOut)
    }
}
