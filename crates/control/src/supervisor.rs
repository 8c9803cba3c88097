//! The hybrid supervisor of section III-F: the closed-loop state `ξ = (x̂, q, p, τ)`, the jump
//! sets `D_t`, `D_c`, `D_r` with their update laws, and the output `κ_c(ξ)` of eq. (9).
//!
//! * `q ∈ {−3, −2, 0, 1, 2, 3}`: catch at `A_u` (−3) or `A_r` (−2), recovery (0), throw from
//!   node 1 of path p (`α_ur→r` for p = 1, `α_ru→r` for p = 2) or from node 2 (`α_r→u`), and —
//!   not in the paper — the planned throw α_plan (3) of issue 14, which tracks the online
//!   planner's latest plan (see [`crate::plan`]).
//! * `p ∈ {1, 2}`: the path, `A_ur → A_r → A_u` (1) or `A_ru → A_r → A_u` (2).
//! * τ: the timer, reset to zero at every jump, flowing at rate 1.
//!
//! # Jump rules and their priorities
//!
//! At most one jump is taken per period, evaluated on the estimate x̂ in this order:
//!
//! | q | first set that holds | jump to |
//! | --- | --- | --- |
//! | −3 (κ_u) | `D_3^r`: V_u ≥ ĉ_u | q = 0 |
//! | −2 (κ_r) | `D_2^r`: V_r ≥ ĉ_r; then `S_r→u`: W_r ≤ c_r→u | q = 0; q = 2 |
//! | 2 (α_r→u) | `D_3^c`: V_u ≤ c_u; then τ ≥ τ_r→u | q = −3; q = 0 |
//! | 1 (α_ur→r, α_ru→r) | `D_2^c`: V_r ≤ c_r; then τ ≥ τ_1,p | q = −2; q = 0 |
//! | 0 (κ0) | `D_3^c`, then `S_plan`, then `D_2^c`, then `S_ur→r` (p = 1), then `S_ru→r` (p = 2) | −3, 3, −2, (1, 1), (1, 2) |
//! | −2 (κ_r), planner on | `D_2^r`, then `S_plan`, then `S_r→u` | 0; 3; 2 |
//! | 3 (α_plan) | `D_3^c`: V_u ≤ c_u; then the plan stale; then the tracking error out of the funnel; then τ ≥ τ_plan | −3; 0; 0; 0 |
//!
//! `S_plan` holds when a plan exists that is fresh (made from an estimate at most
//! `max_age_s` old, and after the last planned throw was left), whose predicted end has
//! `V_u ≤ land_fraction · c_u`, and whose trajectory at the present time is within half the
//! funnel of x̂. Without a planner (or with `planner.enabled = false`) it never holds and the
//! controller is exactly the paper's.
//!
//! After a throw misses — it times out, or the catch it landed in is lost within
//! [`CATCH_HOLD_S`] — the next throw of the same kind uses the next member of its family
//! ([`Schedules`]), cyclically, so a systematic miss is not repeated for ever. A member that has
//! already landed on this plant (member 0, designed on the model, counts as such from the
//! start) is retried once first, since a single miss may have been a knock.
//!
//! A catch is preferred to a time-out in the same period (the throw did land), and the upright
//! catch to the resting one. The hysteresis is in the thresholds: a catch needs `V ≤ c`, leaving
//! needs `V ≥ ĉ > c`. While in a throw only the catch set of the *next* node counts, since the
//! throw starts inside the catch set of the node it leaves. The throw sets near the saddles
//! `A_ur`, `A_ru` are `|W| ≤ c` intersected with a box of half-width ρ on the wrapped angles
//! (see `docs/conventions.md`).
//!
//! # Real-time contract
//!
//! [`Hybrid::step`] allocates nothing, does no I/O, and does not panic; a non-finite estimate
//! gives zero torque and [`Output::fault`].

use crate::laws::{Bootstrap, Stabilizer};
use crate::observer::{Observer, ObserverGain};
use crate::plan::{Plan, PlannerConfig};
use crate::schedule::{Schedule, Tracking};
use nalgebra::Vector2;
use pendubot_model::{Equilibrium, State, Theta, delta, saturate};

/// A catch that a throw landed in and that is lost (D_r) sooner than this, s, counts as a miss
/// of that throw's family member.
pub const CATCH_HOLD_S: f64 = 1.0;

/// The most periods [`Hybrid::step_elapsed`] integrates over (0.1 s at 2 kHz; the daemon
/// faults on a gap longer than `rt.max_gap_ms` long before this).
pub const MAX_ELAPSED_PERIODS: u32 = 200;

/// The constants of the jump sets (section III-B, III-C; values of the paper in
/// `config/sets.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sets {
    /// ĉ_u: leave κ_u when `V_u ≥ ĉ_u`.
    pub c_hat_u: f64,
    /// c_u: catch at `A_u` when `V_u ≤ c_u`.
    pub c_u: f64,
    /// ĉ_r: leave κ_r when `V_r ≥ ĉ_r`.
    pub c_hat_r: f64,
    /// c_r: catch at `A_r` when `V_r ≤ c_r`.
    pub c_r: f64,
    /// c_r→u: `S_r→u = {W_r ≤ c_r→u}`.
    pub c_r_to_u: f64,
    /// c_ur→r: `S_ur→r = {|W_ur| ≤ c_ur→r} ∩ box(A_ur, ρ_ur)`.
    pub c_ur_to_r: f64,
    /// c_ru→r: `S_ru→r = {|W_ru| ≤ c_ru→r} ∩ box(A_ru, ρ_ru)`.
    pub c_ru_to_r: f64,
    /// ρ_ur: half-width of the angle box around `A_ur`, rad.
    pub rho_ur: f64,
    /// ρ_ru: half-width of the angle box around `A_ru`, rad.
    pub rho_ru: f64,
    /// τ_r→u: time-out of α_r→u, s.
    pub tau_r_to_u: f64,
    /// τ_ur→r: time-out of α_ur→r, s.
    pub tau_ur_to_r: f64,
    /// τ_ru→r: time-out of α_ru→r, s.
    pub tau_ru_to_r: f64,
}

/// `x ∈ S_r→u = {W_r ≤ c}` (section III-C): the throw set of α_r→u. The one definition, used by
/// the supervisor and by the throw design's start sampling.
#[inline]
pub fn in_s_r_to_u(theta: &Theta, c: f64, x: &State) -> bool {
    theta.w_r(x) <= c
}

/// `x ∈ S = {|W| ≤ c} ∩ box(A, ρ)` at a saddle `A` (`A_ur`: `S_ur→r` with `W_ur`; `A_ru`:
/// `S_ru→r` with `W_ru`; see `docs/conventions.md`). The one definition, used by the supervisor
/// and by the throw design. Any other node: false.
#[inline]
pub fn in_saddle_set(theta: &Theta, at: Equilibrium, c: f64, rho: f64, x: &State) -> bool {
    let w = match at {
        Equilibrium::UpRest => theta.w_ur(x),
        Equilibrium::RestUp => theta.w_ru(x),
        _ => return false,
    };
    let d = delta(x, &at.state());
    w.abs() <= c && d[0].abs() <= rho && d[2].abs() <= rho
}

/// The three throws, each a non-empty family of recorded schedules. A family has one member
/// where one throw covers the design's uncertainty box; after a time-out the supervisor moves on
/// to the next member instead of repeating the miss (see [`Hybrid`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Schedules {
    /// α_r→u.
    pub r_to_u: Vec<Schedule>,
    /// α_ur→r.
    pub ur_to_r: Vec<Schedule>,
    /// α_ru→r.
    pub ru_to_r: Vec<Schedule>,
}

impl Schedules {
    /// One schedule per throw.
    pub fn single(r_to_u: Schedule, ur_to_r: Schedule, ru_to_r: Schedule) -> Schedules {
        Schedules {
            r_to_u: vec![r_to_u],
            ur_to_r: vec![ur_to_r],
            ru_to_r: vec![ru_to_r],
        }
    }

    /// The family of throw `i` (0: r→u, 1: ur→r, 2: ru→r).
    fn family(&self, i: usize) -> &[Schedule] {
        match i {
            0 => &self.r_to_u,
            1 => &self.ur_to_r,
            _ => &self.ru_to_r,
        }
    }
}

/// Everything the hybrid controller is built from.
#[derive(Debug, Clone, PartialEq)]
pub struct HybridParams {
    /// The controller's model θ (observer, energies).
    pub theta: Theta,
    /// The control period `T_s`, s.
    pub ts: f64,
    /// The output saturation, N·m (the board's torque limit).
    pub torque_limit_nm: f64,
    /// κ_u.
    pub kappa_u: Stabilizer,
    /// κ_r.
    pub kappa_r: Stabilizer,
    /// κ0.
    pub kappa0: Bootstrap,
    /// The observer gain `L`.
    pub l: ObserverGain,
    /// The observer gain while a throw runs; None: `l` throughout. A throw accelerates
    /// the links hard, so a model error shows as a large acceleration error that a slow
    /// observer turns into a velocity error; a faster gain during the throw keeps the
    /// tracking law's x̂ true, while the catches keep the quieter `l` (docs/deviations.md).
    pub l_throw: Option<ObserverGain>,
    /// The jump-set constants.
    pub sets: Sets,
    /// α_r→u, α_ur→r, α_ru→r.
    pub schedules: Schedules,
    /// How the throw modes use their schedules (`throw.tracking`).
    pub tracking: Tracking,
    /// The online planner and the planned throw (`[planner]`); None: the paper's controller.
    pub planner: Option<PlannerConfig>,
}

/// The logic variable q of section III-F (and q = 3, the planned throw of issue 14), with the
/// paper's values ([`Q::value`]; the logs and summaries carry the number).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i8)]
pub enum Q {
    /// −3: caught at `A_u` by κ_u.
    CatchUpright = -3,
    /// −2: caught at `A_r` by κ_r.
    CatchRest = -2,
    /// 0: recovery by κ0.
    Recovery = 0,
    /// 1: a throw from node 1 of path p (α_ur→r for p = 1, α_ru→r for p = 2).
    ThrowFromSaddle = 1,
    /// 2: the throw α_r→u from node 2.
    ThrowRToU = 2,
    /// 3: the planned throw α_plan (not in the paper).
    Planned = 3,
}

impl Q {
    /// The paper's number.
    pub const fn value(self) -> i8 {
        self as i8
    }

    /// The q of a number; None for a value the supervisor does not have.
    pub const fn from_value(q: i8) -> Option<Q> {
        match q {
            -3 => Some(Q::CatchUpright),
            -2 => Some(Q::CatchRest),
            0 => Some(Q::Recovery),
            1 => Some(Q::ThrowFromSaddle),
            2 => Some(Q::ThrowRToU),
            3 => Some(Q::Planned),
            _ => None,
        }
    }
}

impl From<Q> for i8 {
    fn from(q: Q) -> i8 {
        q.value()
    }
}

impl PartialEq<i8> for Q {
    fn eq(&self, other: &i8) -> bool {
        self.value() == *other
    }
}

impl PartialOrd<i8> for Q {
    fn partial_cmp(&self, other: &i8) -> Option<std::cmp::Ordering> {
        self.value().partial_cmp(other)
    }
}

impl std::fmt::Display for Q {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.value())
    }
}

/// The discrete part of ξ: the logic variables q and p.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Mode {
    /// q ∈ {−3, −2, 0, 1, 2, 3}.
    pub q: Q,
    /// p ∈ {1, 2}.
    pub p: u8,
}

impl Mode {
    /// Recovery on path 1: the initial mode.
    pub const START: Mode = Mode {
        q: Q::Recovery,
        p: 1,
    };

    /// A human name for the mode: "catch upright", "throw r->u", …
    pub fn name(self) -> &'static str {
        match (self.q, self.p) {
            (Q::CatchUpright, _) => "catch upright (kappa_u)",
            (Q::CatchRest, _) => "catch rest (kappa_r)",
            (Q::Recovery, _) => "recovery (kappa_0)",
            (Q::ThrowFromSaddle, 1) => "throw ur->r",
            (Q::ThrowFromSaddle, _) => "throw ru->r",
            (Q::ThrowRToU, _) => "throw r->u",
            (Q::Planned, _) => "planned throw (alpha_plan)",
        }
    }
}

/// Which set fired: a jump's reason as a value, printed in the paper's notation
/// ([`Reason::as_str`]; the logs and the JSON summaries carry that text).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    /// The first period: the observer starts at the measured angles.
    Start,
    /// `D_3^r`: V_u ≥ ĉ_u, κ_u is left.
    LeaveUpright,
    /// `D_2^r`: V_r ≥ ĉ_r, κ_r is left.
    LeaveRest,
    /// `S_r→u`: W_r ≤ c_r→u, α_r→u starts.
    ThrowFromRest,
    /// `D_3^c`: V_u ≤ c_u, caught by κ_u.
    CatchUpright,
    /// `D_2^c`: V_r ≤ c_r, caught by κ_r.
    CatchRest,
    /// τ ≥ τ_r→u: α_r→u timed out.
    TimeOutRToU,
    /// τ ≥ τ_ur→r: α_ur→r timed out.
    TimeOutUrToR,
    /// τ ≥ τ_ru→r: α_ru→r timed out.
    TimeOutRuToR,
    /// `S_ur→r`: α_ur→r starts.
    ThrowFromUr,
    /// `S_ru→r`: α_ru→r starts.
    ThrowFromRu,
    /// `S_plan`: the planned throw starts (issue 14).
    PlanEntry,
    /// The planned throw's plan went stale.
    PlanStale,
    /// The planned throw's tracking error left the funnel.
    PlanFunnel,
    /// τ ≥ τ_plan: the planned throw timed out.
    PlanTimeOut,
    /// The excitation of section III-A started (excite mode, no supervisor).
    ExcitationStart,
    /// The excitation ended; the output is zero from here on.
    ExcitationDone,
}

impl Reason {
    /// The reason in the paper's notation, e.g. `"D_c: V_u <= c_u"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Reason::Start => "start",
            Reason::LeaveUpright => "D_r: V_u >= c^_u",
            Reason::LeaveRest => "D_r: V_r >= c^_r",
            Reason::ThrowFromRest => "D_t: W_r <= c_r->u",
            Reason::CatchUpright => "D_c: V_u <= c_u",
            Reason::CatchRest => "D_c: V_r <= c_r",
            Reason::TimeOutRToU => "D_r: tau >= tau_r->u",
            Reason::TimeOutUrToR => "D_r: tau >= tau_ur->r",
            Reason::TimeOutRuToR => "D_r: tau >= tau_ru->r",
            Reason::ThrowFromUr => "D_t: x in S_ur->r",
            Reason::ThrowFromRu => "D_t: x in S_ru->r",
            Reason::PlanEntry => "D_t: x in S_plan",
            Reason::PlanStale => "D_r: plan stale",
            Reason::PlanFunnel => "D_r: tracking error out of the funnel",
            Reason::PlanTimeOut => "D_r: tau >= tau_plan",
            Reason::ExcitationStart => "start: excitation",
            Reason::ExcitationDone => "excitation done: zero torque",
        }
    }

    /// Whether it is a throw's time-out (a recorded throw's or the planned throw's τ).
    pub const fn is_time_out(self) -> bool {
        matches!(
            self,
            Reason::TimeOutRToU | Reason::TimeOutUrToR | Reason::TimeOutRuToR | Reason::PlanTimeOut
        )
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A jump of the supervisor, with the set that fired.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// The mode before.
    pub from: Mode,
    /// The mode after.
    pub to: Mode,
    /// Which jump set fired.
    pub reason: Reason,
}

/// What one period produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// The torque command `κ_c(ξ)`, saturated, N·m.
    pub u: f64,
    /// The estimate x̂ the decision was made on.
    pub x_hat: State,
    /// The mode after this period's jump, if any.
    pub mode: Mode,
    /// τ after this period, s.
    pub tau: f64,
    /// The jump taken in this period.
    pub jump: Option<Jump>,
    /// V_u(x̂), V_r(x̂) and W_r(x̂), for logging.
    pub v_u: f64,
    /// V_r(x̂).
    pub v_r: f64,
    /// W_r(x̂).
    pub w_r: f64,
    /// The estimate was not finite: the output is zero and the caller must stop safely.
    pub fault: bool,
}

/// The hybrid controller: observer, supervisor and laws.
#[derive(Debug, Clone)]
pub struct Hybrid {
    params: HybridParams,
    observer: Observer,
    l_catch: ObserverGain,
    l_throw: ObserverGain,
    mode: Mode,
    tau: f64,
    u_prev: f64,
    started: bool,
    /// The member of each throw family in use (r→u, ur→r, ru→r).
    member: [usize; 3],
    /// The throw whose landing started the current catch mode, if any.
    landed_from: Option<usize>,
    /// Per throw: the member that last landed and held on this plant (member 0, designed on
    /// the model, is trusted from the start).
    proven: [Option<usize>; 3],
    /// Per throw: misses in a row of the member in use.
    streak: [u8; 3],
    /// Periods since the first: the loop time of x̂ is `k · T_s`.
    k: u64,
    /// The loop time the last planned throw was left; plans made before it are not entered.
    plan_left_at: f64,
    /// Planned throws missed in a row (left for recovery, or a catch lost within
    /// [`CATCH_HOLD_S`]).
    plan_misses: u32,
    /// The present upright catch was landed by a planned throw.
    landed_from_plan: bool,
    /// No planned throw is entered before this loop time, s (the back-off after misses).
    plan_suspended_until: f64,
    /// Back-offs since a planned throw last landed and held: each doubles the next one.
    plan_backoffs: u32,
}

impl Hybrid {
    /// A controller in recovery mode whose observer starts at the first measurement.
    pub fn new(params: HybridParams) -> Hybrid {
        let observer = Observer::new(params.theta, params.l, State::zeros());
        let l_catch = observer.l;
        let l_throw = params.l_throw.unwrap_or(l_catch);
        Hybrid {
            params,
            observer,
            l_catch,
            l_throw,
            mode: Mode::START,
            tau: 0.0,
            u_prev: 0.0,
            started: false,
            member: [0; 3],
            landed_from: None,
            proven: [Some(0); 3],
            streak: [0; 3],
            k: 0,
            plan_left_at: f64::NEG_INFINITY,
            plan_misses: 0,
            landed_from_plan: false,
            plan_suspended_until: f64::NEG_INFINITY,
            plan_backoffs: 0,
        }
    }

    /// The parameters it runs on.
    pub fn params(&self) -> &HybridParams {
        &self.params
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The current estimate.
    pub fn x_hat(&self) -> State {
        self.observer.x_hat
    }

    /// The loop time of the current estimate, s (0 at the first period): the clock plans
    /// carry in `Plan::t0`.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.params.ts
    }

    /// Whether the planner has work: the planner is on and the mode is recovery, rest or the
    /// planned throw (where a plan can be entered or refreshed).
    pub fn wants_plan(&self) -> bool {
        self.params.planner.is_some()
            && matches!(self.mode.q, Q::Recovery | Q::CatchRest | Q::Planned)
            && self.time() >= self.plan_suspended_until
    }

    /// Whether planned throws are suspended (after `max_misses` misses in a row) at `t`.
    pub fn plan_suspended(&self, t: f64) -> bool {
        t < self.plan_suspended_until
    }

    /// A planned throw missed: after `max_misses` in a row the planner is suspended for
    /// `backoff_s`, doubled for each back-off since a planned throw last landed and held (at
    /// most 32×), and the paper's path has the arm to itself.
    fn plan_missed(&mut self, t: f64) {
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
    fn plan_lost(&self, x: &State, t: f64, tau: f64, plan: Option<&Plan>) -> Option<Reason> {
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

    /// `x ∈ S_ur→r`.
    pub fn in_s_ur_to_r(&self, x: &State) -> bool {
        let s = &self.params.sets;
        in_saddle_set(
            &self.params.theta,
            Equilibrium::UpRest,
            s.c_ur_to_r,
            s.rho_ur,
            x,
        )
    }

    /// `x ∈ S_ru→r`.
    pub fn in_s_ru_to_r(&self, x: &State) -> bool {
        let s = &self.params.sets;
        in_saddle_set(
            &self.params.theta,
            Equilibrium::RestUp,
            s.c_ru_to_r,
            s.rho_ru,
            x,
        )
    }

    /// `x ∈ S_r→u`.
    pub fn in_s_r_to_u(&self, x: &State) -> bool {
        in_s_r_to_u(&self.params.theta, self.params.sets.c_r_to_u, x)
    }

    /// The jump (if any) from `mode` at `x̂` with timer `tau`: the sets D_t, D_c, D_r in the
    /// priority order of the module documentation.
    pub fn jump_from(&self, mode: Mode, x: &State, tau: f64) -> Option<(Mode, Reason)> {
        self.jump_with_plan(mode, x, tau, self.time(), None)
    }

    /// [`Hybrid::jump_from`] with the planner's latest plan at loop time `t`.
    pub fn jump_with_plan(
        &self,
        mode: Mode,
        x: &State,
        tau: f64,
        t: f64,
        plan: Option<&Plan>,
    ) -> Option<(Mode, Reason)> {
        let s = &self.params.sets;
        let v_u = self.params.kappa_u.v(x);
        let v_r = self.params.kappa_r.v(x);
        let p = mode.p;
        let planned = |x: &State| self.in_s_plan(x, t, plan);
        match mode.q {
            Q::CatchUpright if v_u >= s.c_hat_u => {
                Some((Mode { q: Q::Recovery, p }, Reason::LeaveUpright))
            }
            Q::CatchRest if v_r >= s.c_hat_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::LeaveRest))
            }
            Q::Recovery if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::CatchRest | Q::Recovery if planned(x) => {
                Some((Mode { q: Q::Planned, p }, Reason::PlanEntry))
            }
            Q::Planned if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::Planned => self
                .plan_lost(x, t, tau, plan)
                .map(|why| (Mode { q: Q::Recovery, p }, why)),
            Q::CatchRest if self.in_s_r_to_u(x) => {
                Some((Mode { q: Q::ThrowRToU, p }, Reason::ThrowFromRest))
            }
            Q::ThrowRToU if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::ThrowRToU if tau >= s.tau_r_to_u => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutRToU))
            }
            Q::ThrowFromSaddle if v_r <= s.c_r => {
                Some((Mode { q: Q::CatchRest, p }, Reason::CatchRest))
            }
            Q::ThrowFromSaddle if p == 1 && tau >= s.tau_ur_to_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutUrToR))
            }
            Q::ThrowFromSaddle if p == 2 && tau >= s.tau_ru_to_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutRuToR))
            }
            Q::Recovery if v_r <= s.c_r => Some((Mode { q: Q::CatchRest, p }, Reason::CatchRest)),
            Q::Recovery if self.in_s_ur_to_r(x) => Some((
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 1,
                },
                Reason::ThrowFromUr,
            )),
            Q::Recovery if self.in_s_ru_to_r(x) => Some((
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 2,
                },
                Reason::ThrowFromRu,
            )),
            _ => None,
        }
    }

    /// The throw family index of a throw mode (0: r→u, 1: ur→r, 2: ru→r).
    fn throw_index(mode: Mode) -> Option<usize> {
        match (mode.q, mode.p) {
            (Q::ThrowRToU, _) => Some(0),
            (Q::ThrowFromSaddle, 1) => Some(1),
            (Q::ThrowFromSaddle, _) => Some(2),
            _ => None,
        }
    }

    /// The member of each throw family the next throw of that kind uses.
    pub fn members(&self) -> [usize; 3] {
        self.member
    }

    /// A miss of the member in use of throw `i`. A member that has landed on this plant
    /// before is retried once (the miss may have been a knock); otherwise, or after a second
    /// miss in a row, the family moves on to its next member.
    fn missed(&mut self, i: usize) {
        self.streak[i] = self.streak[i].saturating_add(1);
        if self.proven[i] == Some(self.member[i]) && self.streak[i] < 2 {
            return;
        }
        let n = self.params.schedules.family(i).len().max(1);
        self.member[i] = (self.member[i] + 1) % n;
        self.streak[i] = 0;
    }

    /// The member in use of throw `i` landed and its catch held.
    fn proven(&mut self, i: usize) {
        self.proven[i] = Some(self.member[i]);
        self.streak[i] = 0;
    }

    /// `κ_c(ξ)` of eq. (9), before saturation. In a throw mode, the schedule of the family
    /// member in use, tracked or replayed as `throw.tracking` says.
    pub fn law(&self, mode: Mode, x: &State, tau: f64) -> f64 {
        self.law_with_plan(mode, x, tau, self.time(), None)
    }

    /// [`Hybrid::law`] with the planner's latest plan at loop time `t`: in the planned throw,
    /// `u*(t) − K(t) (x̂ − x*(t))` of the plan (κ0 without one).
    pub fn law_with_plan(
        &self,
        mode: Mode,
        x: &State,
        tau: f64,
        t: f64,
        plan: Option<&Plan>,
    ) -> f64 {
        let p = &self.params;
        match (mode.q, Self::throw_index(mode)) {
            (Q::CatchUpright, _) => p.kappa_u.u(x),
            (Q::Planned, _) => match plan {
                Some(plan) if !plan.is_empty() => plan.law(x, t),
                _ => p.kappa0.u(&p.theta, x),
            },
            (Q::CatchRest, _) => p.kappa_r.u(x),
            (_, Some(i)) => {
                let family = p.schedules.family(i);
                family
                    .get(self.member[i])
                    .or_else(|| family.first())
                    .map_or(0.0, |s| s.law(x, tau, p.tracking))
            }
            _ => p.kappa0.u(&p.theta, x),
        }
    }

    /// One period: update the observer with the measured angles `y = [φ1, φ2]` (rad) and the
    /// input applied over the last period, take at most one jump, and return the new command.
    pub fn step(&mut self, y: Vector2<f64>) -> Output {
        self.step_with_plan(y, None)
    }

    /// [`Hybrid::step`] with the planner's latest plan (None: no plan this period). Reading
    /// the plan is all the loop does with it: no copy, no allocation.
    pub fn step_with_plan(&mut self, y: Vector2<f64>, plan: Option<&Plan>) -> Output {
        self.step_elapsed(y, 1, plan)
    }

    /// [`Hybrid::step_with_plan`] after `periods` control periods (1 normally, n after n − 1
    /// skipped ones, at most [`MAX_ELAPSED_PERIODS`]): τ, the loop time (and with them the
    /// schedule and plan indices) and the observer advance by the time that really passed,
    /// with the last command held over it, as the board held it.
    pub fn step_elapsed(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output {
        let ts = self.params.ts;
        let n = periods.clamp(1, MAX_ELAPSED_PERIODS);
        let mut jump = None;
        let x_hat = if self.started {
            self.tau += ts * f64::from(n);
            self.k += u64::from(n);
            // The fast gain in the throws, and — with the planner on — in recovery too, where the
            // planner plans from x̂ and a planned throw may start at any period.
            let fast = Self::throw_index(self.mode).is_some()
                || self.mode.q == 3
                || (self.mode.q == 0 && self.params.planner.is_some());
            self.observer.l = if fast { self.l_throw } else { self.l_catch };
            self.observer.step_periods(y, self.u_prev, ts, n)
        } else {
            // The first period starts the observer at the measured angles and reports the
            // start; the jump sets are evaluated from the next period on.
            self.started = true;
            self.observer.reset(y);
            jump = Some(Jump {
                from: self.mode,
                to: self.mode,
                reason: Reason::Start,
            });
            self.observer.x_hat
        };
        let first = jump.is_some();
        if !x_hat.iter().all(|v| v.is_finite()) {
            self.u_prev = 0.0;
            return Output {
                u: 0.0,
                x_hat,
                mode: self.mode,
                tau: self.tau,
                jump,
                v_u: f64::NAN,
                v_r: f64::NAN,
                w_r: f64::NAN,
                fault: true,
            };
        }
        let t = self.time();
        if let Some((to, reason)) = self
            .jump_with_plan(self.mode, &x_hat, self.tau, t, plan)
            .filter(|_| !first)
        {
            if self.mode.q == 3 {
                self.plan_left_at = t;
                if to.q == 0 {
                    self.plan_missed(t);
                }
            } else if self.landed_from_plan && to.q == 0 && self.tau < CATCH_HOLD_S {
                self.plan_missed(t);
            }
            self.landed_from_plan = self.mode.q == 3 && to.q == -3;
            jump = Some(Jump {
                from: self.mode,
                to,
                reason,
            });
            // A throw that missed is not repeated: the next throw of its kind uses the family's
            // next member. A miss is a time-out, or a catch it landed in that is lost (D_r)
            // within CATCH_HOLD_S.
            let missed = match (Self::throw_index(self.mode), self.landed_from) {
                (Some(i), _) if to.q == 0 => Some(i),
                (None, Some(i)) if to.q == 0 && self.tau < CATCH_HOLD_S => Some(i),
                _ => None,
            };
            if let Some(i) = missed {
                self.missed(i);
            } else if let Some(i) = self.landed_from
                && to.q > 0
            {
                // The catch the throw landed in was left for the next throw: it worked.
                self.proven(i);
            }
            self.landed_from = match Self::throw_index(self.mode) {
                Some(i) if to.q < 0 => Some(i),
                _ => None,
            };
            self.mode = to;
            self.tau = 0.0;
        }
        if self.landed_from_plan && self.tau >= CATCH_HOLD_S {
            self.landed_from_plan = false;
            self.plan_misses = 0;
            self.plan_backoffs = 0;
        }
        if let Some(i) = self.landed_from
            && self.tau >= CATCH_HOLD_S
        {
            self.proven(i);
            self.landed_from = None;
        }
        let u = saturate(
            self.law_with_plan(self.mode, &x_hat, self.tau, t, plan),
            self.params.torque_limit_nm,
        );
        self.u_prev = u;
        Output {
            u,
            x_hat,
            mode: self.mode,
            tau: self.tau,
            jump,
            v_u: self.params.kappa_u.v(&x_hat),
            v_r: self.params.kappa_r.v(&x_hat),
            w_r: self.params.theta.w_r(&x_hat),
            fault: false,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::observer::{L_PAPER, gain_from_rows};
    use nalgebra::Matrix4;

    /// The DARE solutions of the paper's design (docs/paper-notes: P_u, P_r).
    #[rustfmt::skip]
    pub(crate) fn paper_params() -> HybridParams {
        let p_u = Matrix4::new(
            1446590.0, 249952.0, 1299749.0, 140735.0,
            249952.0, 43934.0, 226931.0, 24714.0,
            1299749.0, 226931.0, 1191330.0, 127912.0,
            140735.0, 24714.0, 127912.0, 13954.0,
        );
        let p_r = Matrix4::new(
            100810.0, -762.2, 81924.0, -263.0,
            -762.2, 3403.8, -3089.4, 1838.2,
            81924.0, -3089.4, 90700.0, -1487.9,
            -263.0, 1838.2, -1487.9, 1043.4,
        );
        let sched = |v: f64| Schedule::open_loop(vec![v; 10], 0.0005);
        HybridParams {
            theta: Theta::PAPER,
            ts: 0.0005,
            torque_limit_nm: 10.0,
            kappa_u: Stabilizer::new(Equilibrium::Upright, [-91.75, -15.22, -89.15, -10.63], p_u),
            kappa_r: Stabilizer::new(Equilibrium::Rest, [-6.683, 1.950, -9.300, -0.9662], p_r),
            kappa0: Bootstrap { lambda: 0.2 },
            l: gain_from_rows(&L_PAPER),
            l_throw: None,
            sets: Sets {
                c_hat_u: 15000.0, c_u: 14250.0, c_hat_r: 1000.0, c_r: 950.0,
                c_r_to_u: 1e-4, c_ur_to_r: 0.1, c_ru_to_r: 0.1, rho_ur: 0.3, rho_ru: 0.3,
                tau_r_to_u: 1.5, tau_ur_to_r: 2.0, tau_ru_to_r: 2.0,
            },
            schedules: Schedules::single(sched(1.0), sched(2.0), sched(3.0)),
            tracking: Tracking::OpenLoop,
            planner: None,
        }
    }

    const Q_U: Mode = Mode {
        q: Q::CatchUpright,
        p: 1,
    };
    const Q_R: Mode = Mode {
        q: Q::CatchRest,
        p: 1,
    };
    const REC: Mode = Mode {
        q: Q::Recovery,
        p: 1,
    };
    const THROW_RU: Mode = Mode {
        q: Q::ThrowRToU,
        p: 1,
    };

    fn x(a: f64, b: f64, c: f64, d: f64) -> State {
        State::new(a, b, c, d)
    }

    /// A state on the ray from `A` in direction `dir` with `V = level` under `k`.
    fn at_level(k: &Stabilizer, dir: State, level: f64) -> State {
        let a = k.at.state();
        let v1 = dir.dot(&(k.p * dir));
        a + dir * (level / v1).sqrt()
    }

    #[test]
    fn every_reason_prints_its_own_text() {
        use Reason::*;
        let all = [
            Start,
            LeaveUpright,
            LeaveRest,
            ThrowFromRest,
            CatchUpright,
            CatchRest,
            TimeOutRToU,
            TimeOutUrToR,
            TimeOutRuToR,
            ThrowFromUr,
            ThrowFromRu,
            PlanEntry,
            PlanStale,
            PlanFunnel,
            PlanTimeOut,
            ExcitationStart,
            ExcitationDone,
        ];
        let texts: std::collections::HashSet<&str> = all.iter().map(|r| r.as_str()).collect();
        assert_eq!(texts.len(), all.len(), "two reasons print alike");
        assert_eq!(CatchUpright.to_string(), "D_c: V_u <= c_u");
        let timeouts: Vec<_> = all.iter().filter(|r| r.is_time_out()).collect();
        assert_eq!(
            timeouts,
            [&TimeOutRToU, &TimeOutUrToR, &TimeOutRuToR, &PlanTimeOut]
        );
    }

    #[test]
    fn recovery_catches_upright_before_rest_and_rest_before_throws() {
        let h = Hybrid::new(paper_params());
        let pi = std::f64::consts::PI;
        assert_eq!(
            h.jump_from(REC, &x(0.01, 0.0, 0.0, 0.0), 0.0).unwrap().0.q,
            -3
        );
        // A_r lies in S_r→u and in D_2^c; from recovery the catch comes first.
        let (to, why) = h.jump_from(REC, &x(pi, 0.0, 0.0, 0.0), 0.0).unwrap();
        assert_eq!((to.q, why), (Q::CatchRest, Reason::CatchRest));
        assert_eq!(
            h.jump_from(REC, &x(0.0, 0.0, pi, 0.0), 0.0).unwrap().0,
            Mode {
                q: Q::ThrowFromSaddle,
                p: 1
            }
        );
        assert_eq!(
            h.jump_from(REC, &x(pi, 0.0, pi, 0.0), 0.0).unwrap().0,
            Mode {
                q: Q::ThrowFromSaddle,
                p: 2
            }
        );
        // Far from everything: stay in recovery.
        assert_eq!(h.jump_from(REC, &x(1.5, 3.0, -1.0, 2.0), 0.0), None);
    }

    #[test]
    fn saddle_sets_are_local_to_their_node() {
        let h = Hybrid::new(paper_params());
        let pi = std::f64::consts::PI;
        // |W_ur| ≤ 0.1 alone holds at many points far from A_ur; the box keeps them out.
        let far = x(1.2, 0.0, pi - 1.2 + 0.6, 0.0);
        let w = h.params().theta.w_ur(&far);
        assert!(!h.in_s_ur_to_r(&far), "W_ur = {w}");
        assert!(h.in_s_ur_to_r(&x(0.05, 0.0, pi - 0.05, 0.0)));
        assert!(!h.in_s_ur_to_r(&x(0.05, 5.0, pi - 0.05, 0.0)), "too fast");
        assert!(h.in_s_ru_to_r(&x(-pi + 0.02, 0.0, pi, 0.0)));
        assert!(
            !h.in_s_ru_to_r(&x(pi, 0.0, 0.0, 0.0)),
            "A_r is not near A_ru"
        );
    }

    #[test]
    fn catch_at_rest_throws_from_s_r_to_u_and_leaves_above_c_hat_r() {
        let h = Hybrid::new(paper_params());
        let k = &h.params().kappa_r;
        let a_r = Equilibrium::Rest.state();
        assert_eq!(
            h.jump_from(Q_R, &a_r, 0.0).unwrap(),
            (THROW_RU, Reason::ThrowFromRest)
        );
        let dir = x(0.1, 0.3, -0.05, 0.2);
        // Hysteresis: between c_r and ĉ_r nothing happens from either side.
        let mid = at_level(k, dir, 975.0);
        assert_eq!(h.jump_from(Q_R, &mid, 0.0), None);
        assert_eq!(h.jump_from(REC, &mid, 0.0), None);
        let out = at_level(k, dir, 1000.5);
        assert_eq!(h.jump_from(Q_R, &out, 0.0).unwrap().0, REC);
        let inside = at_level(k, dir, 949.0);
        assert_eq!(h.jump_from(REC, &inside, 0.0).unwrap().0, Q_R);
    }

    #[test]
    fn upright_hysteresis() {
        let h = Hybrid::new(paper_params());
        let k = &h.params().kappa_u;
        let dir = x(0.01, -0.2, 0.02, 0.5);
        let mid = at_level(k, dir, 14_600.0);
        assert_eq!(h.jump_from(Q_U, &mid, 0.0), None, "stays caught below ĉ_u");
        assert_eq!(h.jump_from(REC, &mid, 0.0), None, "no catch above c_u");
        assert_eq!(
            h.jump_from(Q_U, &at_level(k, dir, 15_001.0), 0.0).unwrap(),
            (REC, Reason::LeaveUpright)
        );
        assert_eq!(
            h.jump_from(REC, &at_level(k, dir, 14_200.0), 0.0)
                .unwrap()
                .0,
            Q_U
        );
    }

    #[test]
    fn throw_time_outs_and_catch_priority() {
        let h = Hybrid::new(paper_params());
        let away = x(2.0, 1.0, 0.5, 0.0);
        assert_eq!(h.jump_from(THROW_RU, &away, 1.49), None);
        assert_eq!(
            h.jump_from(THROW_RU, &away, 1.5).unwrap(),
            (REC, Reason::TimeOutRToU)
        );
        // Landed at the time-out: the catch wins.
        let landed = x(0.01, 0.0, 0.0, 0.0);
        assert_eq!(h.jump_from(THROW_RU, &landed, 1.6).unwrap().0, Q_U);
        // A throw from A_r starts inside D_2^c: it must not be caught back at rest.
        assert_eq!(h.jump_from(THROW_RU, &Equilibrium::Rest.state(), 0.0), None);
        let ur = Mode {
            q: Q::ThrowFromSaddle,
            p: 1,
        };
        let ru = Mode {
            q: Q::ThrowFromSaddle,
            p: 2,
        };
        assert_eq!(h.jump_from(ur, &away, 1.9), None);
        assert_eq!(
            h.jump_from(ur, &away, 2.0).unwrap(),
            (REC, Reason::TimeOutUrToR)
        );
        assert_eq!(
            h.jump_from(ru, &away, 2.0).unwrap(),
            (
                Mode {
                    q: Q::Recovery,
                    p: 2
                },
                Reason::TimeOutRuToR
            )
        );
        assert_eq!(
            h.jump_from(ru, &Equilibrium::Rest.state(), 0.3).unwrap().0,
            Mode {
                q: Q::CatchRest,
                p: 2
            }
        );
    }

    #[test]
    fn output_follows_eq_9() {
        let h = Hybrid::new(paper_params());
        let x0 = x(0.02, 0.1, -0.01, 0.0);
        assert_eq!(h.law(Q_U, &x0, 0.0), h.params().kappa_u.u(&x0));
        assert_eq!(h.law(THROW_RU, &x0, 0.0), 1.0);
        assert_eq!(
            h.law(
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 1
                },
                &x0,
                0.0
            ),
            2.0
        );
        assert_eq!(
            h.law(
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 2
                },
                &x0,
                0.0
            ),
            3.0
        );
        assert_eq!(h.law(THROW_RU, &x0, 1.0), 0.0, "after the recording ends");
        assert!((h.law(REC, &x0, 0.0) + 0.2 * 0.1).abs() < 1e-12);
    }

    #[test]
    fn step_reports_start_then_jumps_with_reasons_and_resets_tau() {
        let mut h = Hybrid::new(paper_params());
        let y = Vector2::new(std::f64::consts::PI, 0.0);
        let start = h.step(y);
        assert_eq!(start.jump.unwrap().reason, Reason::Start);
        assert_eq!(start.mode, REC);
        let first = h.step(y);
        assert_eq!(first.jump.unwrap().reason, Reason::CatchRest);
        assert_eq!(first.jump.unwrap().from, REC);
        assert_eq!(first.mode, Q_R);
        assert_eq!(first.tau, 0.0);
        let second = h.step(y);
        assert_eq!(second.mode, THROW_RU);
        assert_eq!(second.u, 1.0);
        let third = h.step(y);
        assert!(third.jump.is_none());
        assert!((third.tau - 0.0005).abs() < 1e-15);
    }

    #[test]
    fn after_skipped_periods_tau_and_the_schedule_index_are_the_time_that_passed() {
        // A throw whose u* is the sample index: after skips, the played sample must be the one
        // of the time that really passed.
        let mut p = paper_params();
        p.schedules.r_to_u = vec![Schedule::open_loop(
            (0..100).map(f64::from).collect(),
            0.0005,
        )];
        p.torque_limit_nm = 1000.0;
        let mut h = Hybrid::new(p.clone());
        let mut skipping = Hybrid::new(p);
        let y = Vector2::new(std::f64::consts::PI, 0.0);
        for hy in [&mut h, &mut skipping] {
            hy.step(y);
            hy.step(y); // catch at rest
            assert_eq!(hy.step(y).mode.q, 2, "throwing");
        }
        // 12 periods one by one, against 1 + 3 + 1 + 7 with two stalls.
        let mut last = None;
        for _ in 0..12 {
            last = Some(h.step(y));
        }
        let mut out = None;
        for n in [1, 3, 1, 7] {
            out = Some(skipping.step_elapsed(y, n, None));
        }
        let (a, b) = (last.unwrap(), out.unwrap());
        assert!(
            (a.tau - b.tau).abs() < 1e-12,
            "τ {} against {}",
            a.tau,
            b.tau
        );
        assert_eq!(a.u, b.u, "the schedule sample");
        assert_eq!(a.u, 12.0);
        assert!((h.time() - skipping.time()).abs() < 1e-12);
    }

    #[test]
    fn a_timed_out_throw_moves_on_to_the_next_family_member() {
        let mut p = paper_params();
        p.schedules.r_to_u = vec![
            Schedule::open_loop(vec![1.0; 10], 0.0005),
            Schedule::open_loop(vec![-1.0; 10], 0.0005),
        ];
        p.sets.tau_r_to_u = 0.002;
        let mut h = Hybrid::new(p);
        let y = Vector2::new(std::f64::consts::PI, 0.0);
        h.step(y);
        h.step(y); // catch at rest
        assert_eq!(h.step(y).u, 1.0, "first member");
        assert_eq!(h.members(), [0, 0, 0]);
        // The plant does not move (y stays at A_r): every throw times out. Record the member
        // each throw starts with.
        let mut firsts = Vec::new();
        let mut timeouts = 0;
        for _ in 0..200 {
            let o = h.step(y);
            if let Some(j) = o.jump {
                if j.reason == Reason::TimeOutRToU {
                    timeouts += 1;
                }
                if j.to.q == 2 {
                    firsts.push(o.u);
                }
            }
        }
        assert!(timeouts >= 4, "{timeouts} time-outs");
        // The first throw (member 0, above) missed; member 0 is trusted, so it is retried once
        // (1.0); then member 1 (−1.0), which has never landed, is left after its first miss;
        // then member 0 again, with its one retry.
        assert_eq!(&firsts[..4], &[1.0, -1.0, 1.0, 1.0], "{firsts:?}");
    }

    #[test]
    fn a_catch_lost_soon_after_a_throw_also_moves_the_family_on() {
        let mut p = paper_params();
        p.schedules.r_to_u = vec![
            Schedule::open_loop(vec![1.0; 10], 0.0005),
            Schedule::open_loop(vec![-1.0; 10], 0.0005),
        ];
        let mut h = Hybrid::new(p);
        let rest = Vector2::new(std::f64::consts::PI, 0.0);
        h.step(rest);
        h.step(rest);
        assert_eq!(h.step(rest).mode.q, 2);
        // The throw "lands" (the arm is measured upright), then the catch is lost at once.
        let landed = (0..2000).any(|_| h.step(Vector2::new(0.0, 0.0)).mode.q == -3);
        assert!(landed);
        assert_eq!(h.members()[0], 0);
        let far = Vector2::new(1.0, 1.0);
        let mut lost = false;
        for _ in 0..50 {
            if h.step(far)
                .jump
                .is_some_and(|j| j.reason == Reason::LeaveUpright)
            {
                lost = true;
                break;
            }
        }
        assert!(lost);
        // A lost catch is a miss; member 0 is trusted, so it is kept for one retry.
        assert_eq!(h.members()[0], 0);
        assert_eq!(h.streak[0], 1, "the lost catch counts as a miss");
    }

    /// A plan of `n` knots of 10 ms that sits at `x` from loop time `t0`, ending with V_u = v_end.
    fn still_plan(x: State, t0: f64, v_end: f64, n: usize) -> Plan {
        let mut p = Plan::with_capacity(n, 0.01);
        p.id = 1;
        p.t0 = t0;
        p.x0 = x;
        p.x = vec![x; n + 1];
        p.u = vec![0.5; n];
        p.k = vec![nalgebra::RowVector4::new(1.0, 0.0, 0.0, 0.0); n];
        p.v_end = v_end;
        p
    }

    fn with_planner() -> HybridParams {
        let mut p = paper_params();
        p.planner = Some(PlannerConfig::default());
        p
    }

    const PLANNED: Mode = Mode {
        q: Q::Planned,
        p: 1,
    };

    #[test]
    fn a_fresh_landing_plan_near_the_estimate_is_entered_from_recovery_and_rest() {
        let h = Hybrid::new(with_planner());
        let x0 = x(2.0, 0.5, -1.0, 0.0);
        let plan = still_plan(x0, 1.0, 10.0, 100);
        let entry = Some((PLANNED, Reason::PlanEntry));
        assert_eq!(h.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&plan)), entry);
        let rest_mode = Mode {
            q: Q::CatchRest,
            p: 1,
        };
        let near_rest = x(std::f64::consts::PI + 0.01, 0.0, 0.0, 0.0);
        let at_rest = still_plan(near_rest, 1.0, 10.0, 100);
        assert_eq!(
            h.jump_with_plan(rest_mode, &near_rest, 0.0, 1.02, Some(&at_rest)),
            entry
        );
        // Each condition of S_plan on its own.
        assert_eq!(h.jump_with_plan(REC, &x0, 0.0, 1.02, None), None, "no plan");
        assert_eq!(
            h.jump_with_plan(REC, &x0, 0.0, 1.2, Some(&plan)),
            None,
            "stale (older than max_age_s = 0.1 s)"
        );
        let far = still_plan(x0, 1.0, 0.6 * 14250.0, 100);
        assert_eq!(
            h.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&far)),
            None,
            "its end is above land_fraction · c_u"
        );
        let off = x(2.0, 0.5 + 1.6, -1.0, 0.0);
        assert_eq!(
            h.jump_with_plan(REC, &off, 0.0, 1.02, Some(&plan)),
            None,
            "x̂ is more than half the funnel (1.5 rad/s) from x*"
        );
        // The planner off: the paper's controller, whatever plan is offered.
        let paper = Hybrid::new(paper_params());
        assert_eq!(paper.jump_with_plan(REC, &x0, 0.0, 1.02, Some(&plan)), None);
        assert!(!paper.in_s_plan(&x0, 1.02, Some(&plan)));
    }

    #[test]
    fn the_planned_throw_catches_or_leaves_with_a_reason() {
        let h = Hybrid::new(with_planner());
        let x0 = x(2.0, 0.5, -1.0, 0.0);
        let plan = still_plan(x0, 1.0, 10.0, 100);
        assert_eq!(h.jump_with_plan(PLANNED, &x0, 0.5, 1.05, Some(&plan)), None);
        assert_eq!(
            h.jump_with_plan(PLANNED, &x0, 0.5, 1.2, Some(&plan))
                .unwrap(),
            (REC, Reason::PlanStale)
        );
        assert_eq!(
            h.jump_with_plan(PLANNED, &x0, 0.5, 1.05, None).unwrap(),
            (REC, Reason::PlanStale)
        );
        let off = x(2.0 + 0.31, 0.5, -1.0, 0.0);
        assert_eq!(
            h.jump_with_plan(PLANNED, &off, 0.5, 1.05, Some(&plan))
                .unwrap(),
            (REC, Reason::PlanFunnel)
        );
        assert_eq!(
            h.jump_with_plan(PLANNED, &x0, 4.0, 1.05, Some(&plan))
                .unwrap(),
            (REC, Reason::PlanTimeOut)
        );
        let up = x(0.001, 0.0, 0.0, 0.0);
        let landed = still_plan(up, 1.0, 10.0, 100);
        assert_eq!(
            h.jump_with_plan(PLANNED, &up, 0.5, 1.05, Some(&landed))
                .unwrap(),
            (Q_U, Reason::CatchUpright)
        );
        // The law tracks the plan: u* − K (x̂ − x*).
        let u = h.law_with_plan(
            PLANNED,
            &(x0 + x(0.1, 0.0, 0.0, 0.0)),
            0.5,
            1.05,
            Some(&plan),
        );
        assert!((u - (0.5 - 0.1)).abs() < 1e-12, "{u}");
    }

    #[test]
    fn planned_misses_in_a_row_suspend_the_planner_for_the_back_off() {
        let mut h = Hybrid::new(with_planner());
        let x0 = x(2.0, 0.5, -1.0, 0.0);
        let rules = PlannerConfig::default().rules;
        let plan = still_plan(x0, 1.5, 10.0, 100);
        for _ in 1..rules.max_misses {
            h.plan_missed(1.0);
            assert!(!h.plan_suspended(1.0));
            assert!(h.in_s_plan(&x0, 1.52, Some(&plan)));
        }
        h.plan_missed(2.0);
        assert!(h.plan_suspended(2.0 + rules.backoff_s - 0.01));
        assert!(!h.plan_suspended(2.0 + rules.backoff_s));
        assert!(!h.in_s_plan(&x0, 1.52, Some(&plan)), "suspended");
        // The next back-off, with no planned catch held in between, is twice as long.
        for _ in 0..rules.max_misses {
            h.plan_missed(10.0);
        }
        assert!(h.plan_suspended(10.0 + 2.0 * rules.backoff_s - 0.01));
        assert!(!h.plan_suspended(10.0 + 2.0 * rules.backoff_s));
    }

    #[test]
    fn output_is_saturated_and_a_bad_estimate_faults_to_zero() {
        let mut p = paper_params();
        p.schedules.r_to_u = vec![Schedule::open_loop(vec![50.0; 10], 0.0005)];
        let mut h = Hybrid::new(p);
        let y = Vector2::new(std::f64::consts::PI, 0.0);
        h.step(y);
        h.step(y);
        assert_eq!(h.step(y).u, 10.0);
        let bad = h.step(Vector2::new(f64::NAN, 0.0));
        assert!(bad.fault);
        assert_eq!(bad.u, 0.0);
    }
}
