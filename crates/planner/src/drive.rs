//! The planner in virtual time: [`VirtualPlanner`], the plan source of `pendubot sim`, the
//! benches and the tests, deterministic for a seed.
//!
//! It models the daemon's planner thread ([`crate::handoff`]) with the same rules
//! ([`crate::admission`]): a planning cycle starts every `every_periods` periods while the
//! supervisor wants a plan (recovery, rest or the planned throw), from the estimate of the
//! period just run; its plan becomes visible to the loop `latency_periods` later, as if the
//! thread had taken that long to compute, and only if it lands and still starts within half
//! the funnel of the estimate then. Otherwise the loop keeps the previous plan until it goes
//! stale. When the supervisor no longer wants a plan (caught upright, or in a recorded throw)
//! the planner forgets its warm start.

use crate::admission::{PlanSource, Planning};
use crate::ilqr::Cycle;
use pendubot_control::{Estimate, HybridParams, Plan};

/// The planner in virtual time, with the plan the loop sees.
#[derive(Debug, Clone)]
pub struct VirtualPlanner {
    planning: Planning,
    pending: Plan,
    release_at: Option<u64>,
    /// Cycles run.
    pub cycles: u64,
    /// Plans published.
    pub published: u64,
    /// The last cycle run.
    pub last: Option<Cycle>,
}

impl VirtualPlanner {
    /// The planner of `params`, if it has one.
    pub fn of(params: &HybridParams) -> Option<VirtualPlanner> {
        let planning = Planning::of(params)?;
        Some(VirtualPlanner {
            pending: planning.empty_plan(),
            planning,
            release_at: None,
            cycles: 0,
            published: 0,
            last: None,
        })
    }
}

impl PlanSource for VirtualPlanner {
    /// A pending plan due by period `k` is released first, if the rules admit it at `now`.
    fn before(&mut self, k: u64, now: Option<&Estimate>) -> Option<&Plan> {
        if self.release_at.is_some_and(|at| at <= k) {
            self.release_at = None;
            if let Some(now) = now
                && self.planning.admit(&self.pending, now)
            {
                self.published += 1;
            }
        }
        let current = self.planning.current();
        (!current.is_empty()).then_some(current)
    }

    fn after(&mut self, k: u64, e: &Estimate) {
        if !e.wants_plan {
            self.planning.forget();
            return;
        }
        if !self.planning.admission.due(k) || self.release_at.is_some() {
            return;
        }
        self.cycles += 1;
        let budget = self.planning.virtual_budget();
        let (c, lands) = self.planning.plan(e, &mut self.pending, &budget);
        if lands {
            self.release_at = Some(k + self.planning.admission.latency_periods());
        }
        self.last = Some(c);
    }

    fn cycles(&self) -> u64 {
        self.cycles
    }
}
