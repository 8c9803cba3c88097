//! Driving the planner next to a loop: [`VirtualPlanner`] in virtual time (`pendubot sim`, the
//! benches, the tests), deterministic for a seed.
//!
//! A planning cycle starts every `every_periods` periods while the supervisor wants a plan
//! (recovery, rest or the planned throw), from the estimate of the period just run; its plan
//! becomes visible to the loop `latency_periods` later, as if it had taken that long to
//! compute. A cycle whose plan does not land (`V_u(x*_end) > land_fraction · c_u`) publishes
//! nothing, so the loop keeps the previous plan until it goes stale. When the supervisor no
//! longer wants a plan (caught upright, or in a recorded throw) the planner forgets its warm
//! start.

use crate::ilqr::{Cycle, Hold, Planner, Target};
use pendubot_control::{Hybrid, HybridParams, Plan, PlannerConfig};

/// The planner in virtual time, with the plan the loop sees.
#[derive(Debug, Clone)]
pub struct VirtualPlanner {
    planner: Planner,
    cfg: PlannerConfig,
    land_level: f64,
    current: Plan,
    pending: Plan,
    release_at: Option<u64>,
    /// Cycles run and plans published.
    pub cycles: u64,
    /// Plans published.
    pub published: u64,
}

impl VirtualPlanner {
    /// The planner of `params`, if it has one.
    pub fn of(params: &HybridParams) -> Option<VirtualPlanner> {
        let cfg = params.planner?;
        let planner = Planner::new(cfg.settings, Target::of(params));
        Some(VirtualPlanner {
            current: planner.empty_plan(),
            pending: planner.empty_plan(),
            planner,
            land_level: cfg.rules.land_fraction * params.sets.c_u,
            cfg,
            release_at: None,
            cycles: 0,
            published: 0,
        })
    }

    /// The plan the loop sees before period `k` runs on `hybrid` (a pending plan due by then
    /// is released first, if it still starts within half the funnel of the estimate); None
    /// before the first.
    pub fn before(&mut self, k: u64, hybrid: &Hybrid) -> Option<&Plan> {
        if self.release_at.is_some_and(|at| at <= k) {
            self.release_at = None;
            let e = self.pending.error(&hybrid.x_hat(), hybrid.time());
            if self.cfg.rules.in_funnel(&e, 0.5) {
                self.current.assign(&self.pending);
                self.published += 1;
            }
        }
        (!self.current.is_empty()).then_some(&self.current)
    }

    /// After period `k` ran on `hybrid`: start a cycle if one is due. Returns it, if one ran.
    pub fn after(&mut self, k: u64, hybrid: &Hybrid) -> Option<Cycle> {
        if !hybrid.wants_plan() {
            self.planner.reset();
            return None;
        }
        let s = &self.cfg.settings;
        if !k.is_multiple_of(u64::from(s.every_periods)) || self.release_at.is_some() {
            return None;
        }
        self.cycles += 1;
        let latency = u64::from(s.latency_periods.max(1));
        // The plan starts where the loop will be when it reads it: at period k + latency, one
        // period's estimate after this one's.
        let lead = (latency - 1) as f64 * hybrid.params().ts;
        let hold = Hold::of(hybrid.mode().q.value(), Some(&self.current));
        let c = self.planner.plan_ahead(
            &hybrid.x_hat(),
            hybrid.time(),
            hold,
            lead,
            &mut self.pending,
        );
        if self.pending.v_end <= self.land_level {
            self.release_at = Some(k + latency);
        }
        Some(c)
    }
}
