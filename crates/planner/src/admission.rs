//! The planner's admission rules, once, for both drivers ([`crate::drive::VirtualPlanner`] in
//! virtual time and the daemon's planner thread, [`crate::handoff`]): when a planning cycle is
//! due, where its plan starts (the lead), whether it lands (`V_u(x*_end) ≤ land_fraction ·
//! c_u`), and whether it still starts within half the funnel of the estimate when the loop
//! would first read it. The supervisor's own entry set `S_plan` (`pendubot_control::Hybrid`)
//! checks the plan again in the loop; these rules decide what reaches it.
//!
//! [`Planning`] is the planning half both drivers share: the iLQR [`Planner`], the rules, and
//! the plan the loop currently tracks (whose law the cycle holds over the lead).

use crate::budget::Budget;
use crate::ilqr::{Cycle, Hold, Planner, Target};
use pendubot_control::{Estimate, HybridParams, Plan, PlanRules};

/// The admission rules of a planner (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Admission {
    rules: PlanRules,
    land_level: f64,
    every_periods: u64,
    latency_periods: u64,
    ts: f64,
}

impl Admission {
    /// The rules of `params`' planner; None without one.
    pub fn of(params: &HybridParams) -> Option<Admission> {
        let cfg = params.planner?;
        Some(Admission {
            rules: cfg.rules,
            land_level: cfg.rules.land_fraction * params.sets.c_u,
            every_periods: u64::from(cfg.settings.every_periods.max(1)),
            latency_periods: u64::from(cfg.settings.latency_periods.max(1)),
            ts: params.ts,
        })
    }

    /// Whether a planning cycle is due after period `k` (one every `every_periods`).
    pub fn due(&self, k: u64) -> bool {
        k.is_multiple_of(self.every_periods)
    }

    /// Control periods between the estimate a cycle starts from and the first period that may
    /// read its plan (`planner.latency_periods`, at least 1).
    pub fn latency_periods(&self) -> u64 {
        self.latency_periods
    }

    /// Planning cycles are this many control periods apart.
    pub fn every_periods(&self) -> u64 {
        self.every_periods
    }

    /// The control period, s.
    pub fn ts(&self) -> f64 {
        self.ts
    }

    /// How far ahead of its estimate a plan starts, s: where the loop will be when it first
    /// reads it, one period's estimate before that period.
    pub fn lead_s(&self) -> f64 {
        (self.latency_periods - 1) as f64 * self.ts
    }

    /// Whether `plan` lands: its predicted end is in the upright catch set with margin.
    pub fn lands(&self, plan: &Plan) -> bool {
        plan.v_end <= self.land_level
    }

    /// Whether `plan` may be handed to the loop now, `now` being the latest estimate: it
    /// still starts within half the funnel of where the arm is (a plan that took longer than
    /// the lead, or whose prediction the loop's mode changed under, is dropped).
    pub fn admits(&self, plan: &Plan, now: &Estimate) -> bool {
        self.rules.in_funnel(&plan.error(&now.x_hat, now.t), 0.5)
    }

    /// Whether the estimate `now` has reached the start of `plan` (within half a period).
    pub fn reached(&self, plan: &Plan, now: &Estimate) -> bool {
        now.t >= plan.t0 - 0.5 * self.ts
    }
}

/// The planning both drivers share: the planner, its rules, and the plan the loop tracks.
#[derive(Debug, Clone)]
pub struct Planning {
    planner: Planner,
    /// The rules.
    pub admission: Admission,
    current: Plan,
}

impl Planning {
    /// The planning of `params`' planner; None without one. Allocates the planner's buffers
    /// and the current plan here.
    pub fn of(params: &HybridParams) -> Option<Planning> {
        let cfg = params.planner?;
        let admission = Admission::of(params)?;
        let planner = Planner::new(cfg.settings, Target::of(params));
        Some(Planning {
            current: planner.empty_plan(),
            planner,
            admission,
        })
    }

    /// An empty plan with this planner's capacity.
    pub fn empty_plan(&self) -> Plan {
        self.planner.empty_plan()
    }

    /// The plan last admitted (what the loop tracks in the planned throw); empty before one.
    pub fn current(&self) -> &Plan {
        &self.current
    }

    /// The supervisor wants no plan: the warm start is forgotten.
    pub fn forget(&mut self) {
        self.planner.reset();
    }

    /// One planning cycle from the estimate `e` into `out`, for the loop time
    /// [`Admission::lead_s`] ahead, holding the law of `e.q` (with the current plan in the
    /// planned throw) over the lead, within `budget`. Returns the cycle and whether its plan
    /// lands.
    pub fn plan(&mut self, e: &Estimate, out: &mut Plan, budget: &Budget<'_>) -> (Cycle, bool) {
        let hold = Hold::of(e.q, Some(&self.current));
        let lead = self.admission.lead_s();
        let c = self
            .planner
            .plan_ahead(&e.x_hat, e.t, hold, lead, out, budget);
        (c, self.admission.lands(out))
    }

    /// The budget of a cycle in virtual time (see [`crate::budget`]).
    pub fn virtual_budget(&self) -> Budget<'static> {
        Budget::virtual_time(self.planner.settings(), self.admission.ts())
    }

    /// Admits `candidate` against the latest estimate `now`: if it passes, it becomes the
    /// current plan and true is returned.
    pub fn admit(&mut self, candidate: &Plan, now: &Estimate) -> bool {
        let ok = self.admission.admits(candidate, now);
        if ok {
            self.current.assign(candidate);
        }
        ok
    }
}

/// Where the loop's plans come from: nothing, the planner in virtual time
/// ([`crate::VirtualPlanner`]) or the daemon's planner thread ([`crate::handoff::ThreadedPlanner`]).
/// The runtime (`pendubot_runner::Runtime`) calls it around every period.
///
/// Real-time contract: `before`, `after` and `lost` allocate nothing and never block on a real
/// clock (the lockstep mode of the threaded driver, for virtual-time runs, waits for the
/// planner thread by design).
pub trait PlanSource {
    /// The plan the loop sees before period `k` runs; `now` is the estimate after the last
    /// period (None before the first).
    fn before(&mut self, k: u64, now: Option<&Estimate>) -> Option<&Plan>;

    /// After period `k` ran, with the law's estimate `e`.
    fn after(&mut self, k: u64, e: &Estimate);

    /// True once, the first time it is asked after the planner died (its thread panicked or
    /// ended): from then on the source gives no plans and the controller keeps to the paper's
    /// path.
    fn lost(&mut self) -> bool {
        false
    }

    /// Planning cycles run so far (where the source knows).
    fn cycles(&self) -> u64 {
        0
    }
}

/// No planner: the paper's controller.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NoPlans;

impl PlanSource for NoPlans {
    fn before(&mut self, _: u64, _: Option<&Estimate>) -> Option<&Plan> {
        None
    }
    fn after(&mut self, _: u64, _: &Estimate) {}
}

impl<P: PlanSource> PlanSource for Option<P> {
    #[inline]
    fn before(&mut self, k: u64, now: Option<&Estimate>) -> Option<&Plan> {
        self.as_mut().and_then(|p| p.before(k, now))
    }
    #[inline]
    fn after(&mut self, k: u64, e: &Estimate) {
        if let Some(p) = self.as_mut() {
            p.after(k, e);
        }
    }
    fn lost(&mut self) -> bool {
        self.as_mut().is_some_and(PlanSource::lost)
    }
    fn cycles(&self) -> u64 {
        self.as_ref().map_or(0, PlanSource::cycles)
    }
}
