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
//! While the planner may throw (on, not held, not backed off), the recorded throws `S_r→u`,
//! `S_ur→r` and `S_ru→r` hold only once τ ≥ `planner.wait_s` (issue 24): the planner's first
//! plan, which comes `planner.latency_periods` after the mode starts, is entered first, and
//! the recorded throw stays the safety net when none lands.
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

//!
//! # Modules
//!
//! The supervisor's step is here; its concepts each have a module:
//!
//! * [`mode`]: the logic variables q and p ([`Q`], [`Mode`]), their names, and the jump
//!   reasons ([`Reason`], [`Jump`]).
//! * [`sets`]: the jump sets of the paper (the constants [`Sets`], `S_r→u`, `S_ur→r`, `S_ru→r`,
//!   `D_c`, `D_r`) and the jump table above ([`Hybrid::jump_with_plan`]).
//! * [`families`]: the throw families ([`Schedules`]) and the retry and move-on after a miss.
//! * [`planned`]: the planned throw q = 3: `S_plan`, its leaving sets and the back-off.
//! * [`operate`]: what the daemon's commands do to it (issue 21): the observer alone while
//!   disarmed, `hold`, and the live parameters.

pub mod families;
pub mod mode;
pub mod operate;
pub mod planned;
pub mod sets;

pub use families::Schedules;
pub use mode::{Jump, Mode, Q, Reason};
pub use sets::{Sets, in_s_r_to_u, in_saddle_set};

use crate::laws::{Bootstrap, Stabilizer};
use crate::observer::ObserverGain;
use crate::plan::{Plan, PlannerConfig};
use crate::predictor::DelayBank;
use crate::schedule::Tracking;
use crate::velocity_filter::VelocityFilter;
use nalgebra::Vector2;
use pendubot_model::{State, Theta, saturate};

/// A catch that a throw landed in and that is lost (D_r) sooner than this, s, counts as a miss
/// of that throw's family member.
pub const CATCH_HOLD_S: f64 = 1.0;

/// The most periods [`Hybrid::step_elapsed`] integrates over (0.1 s at 2 kHz; the daemon
/// faults on a gap longer than `rt.max_gap_ms` long before this).
pub const MAX_ELAPSED_PERIODS: u32 = 200;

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
    /// The loop delays the observer bank assumes, in periods (`observer.delay_max_ms` and
    /// `observer.delay_step_ms`); `[0]` or empty: the paper's single observer
    /// (see [`crate::predictor`]).
    pub delays: Vec<u32>,
    /// The time constant of the laws' velocity low-pass, s (`observer.velocity_filter_ms`);
    /// 0: none (see [`crate::velocity_filter`]).
    pub velocity_filter_s: f64,
    /// The jump-set constants.
    pub sets: Sets,
    /// α_r→u, α_ur→r, α_ru→r.
    pub schedules: Schedules,
    /// How the throw modes use their schedules (`throw.tracking`).
    pub tracking: Tracking,
    /// The online planner and the planned throw (`[planner]`); None: the paper's controller.
    pub planner: Option<PlannerConfig>,
    /// Misses in a row of a family member that has landed on this plant before the family
    /// moves on (`throw.family_retries`, 1 by default: retried once).
    pub family_retries: u8,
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
    observer: DelayBank,
    filter: VelocityFilter,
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
    /// The daemon's `hold` (issue 21): no throw towards `A_u` is started.
    hold: bool,
    /// The planner switched off while running (`planner.enabled = false`), kept to switch it
    /// back on.
    planner_parked: Option<PlannerConfig>,
    /// A jump of the daemon's (armed, disarmed) reported with the next period's output.
    pending: Option<Jump>,
    /// The perturbation of the estimate's velocities for the next period, rad/s
    /// ([`Hybrid::perturb_velocity`]).
    dv: [f64; 2],
    /// The estimate the last period acted on: x̂ with `dv` added.
    x_read: State,
    /// The observer bank's delay is learnt: an upright catch has held [`CATCH_HOLD_S`]; the
    /// bank learns no more until the observer restarts (a rig's delay does not change, and a
    /// reset or a knock the model does not know would only mislead it).
    delay_learnt: bool,
}

impl Hybrid {
    /// A controller in recovery mode whose observer starts at the first measurement.
    pub fn new(params: HybridParams) -> Hybrid {
        let observer = DelayBank::new(params.theta, params.l, &params.delays);
        let filter = VelocityFilter::new(params.velocity_filter_s);
        let l_catch = params.l;
        let l_throw = params.l_throw.unwrap_or(l_catch);
        Hybrid {
            params,
            observer,
            filter,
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
            hold: false,
            planner_parked: None,
            pending: None,
            dv: [0.0; 2],
            x_read: State::zeros(),
            delay_learnt: false,
        }
    }

    /// Adds `dv` to the velocities of the estimate that the next period's supervisor, law and
    /// planner read — not to the observer's own state, which goes on from its unperturbed
    /// estimate. The simulated board's velocity noise (the benchmark's noise on the measured
    /// velocities) comes in here; it stays until the next call.
    pub fn perturb_velocity(&mut self, dv: [f64; 2]) {
        self.dv = dv;
    }

    /// The parameters it runs on.
    pub fn params(&self) -> &HybridParams {
        &self.params
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The current estimate, as the last period read it (with [`Hybrid::perturb_velocity`]'s
    /// perturbation).
    pub fn x_hat(&self) -> State {
        self.x_read
    }

    /// The loop time of the current estimate, s (0 at the first period): the clock plans
    /// carry in `Plan::t0`.
    pub fn time(&self) -> f64 {
        self.k as f64 * self.params.ts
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

    /// The observer over `n` periods on `y` with the fast (throw) or the catch gain, the loop
    /// time advanced; or, at the first period, started at the measured angles, with the start
    /// reported (the jump sets are evaluated from the next period on).
    pub(super) fn advance_observer(
        &mut self,
        y: Vector2<f64>,
        n: u32,
        fast: bool,
    ) -> (State, Option<Jump>) {
        if self.started {
            self.k += u64::from(n);
            let l = if fast { self.l_throw } else { self.l_catch };
            // The bank learns the loop delay in the recorded throws only (crate::predictor),
            // until an upright catch has held.
            let learn = self.mode.q.is_recorded_throw() && !self.delay_learnt;
            let x = self
                .observer
                .step(y, self.u_prev, self.params.ts, n, l, learn);
            return (x, None);
        }
        self.started = true;
        self.observer.reset(y);
        self.filter.reset();
        let start = Jump {
            from: self.mode,
            to: self.mode,
            reason: Reason::Start,
        };
        (self.observer.x_hat(), Some(start))
    }

    /// [`Hybrid::step_with_plan`] after `periods` control periods (1 normally, n after n − 1
    /// skipped ones, at most [`MAX_ELAPSED_PERIODS`]): τ, the loop time (and with them the
    /// schedule and plan indices) and the observer advance by the time that really passed,
    /// with the last command held over it, as the board held it.
    pub fn step_elapsed(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output {
        let ts = self.params.ts;
        let n = periods.clamp(1, MAX_ELAPSED_PERIODS);
        if self.started {
            self.tau += ts * f64::from(n);
        }
        // The fast gain in the throws, and — with the planner on — in recovery too, where the
        // planner plans from x̂ and a planned throw may start at any period.
        let fast = Self::throw_index(self.mode).is_some()
            || self.mode.q.is_planned()
            || (self.mode.q.is_recovery() && self.params.planner.is_some());
        let (x_hat, mut jump) = self.advance_observer(y, n, fast);
        // A jump of the daemon's (armed) is this period's; the jump sets are evaluated from the
        // next period on, as after the start.
        if jump.is_none() {
            jump = self.pending.take();
        }
        let x_hat = x_hat + State::new(0.0, self.dv[0], 0.0, self.dv[1]);
        let x_hat = self
            .filter
            .step(&self.params.theta, &x_hat, self.u_prev, ts * f64::from(n));
        self.x_read = x_hat;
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
            if self.mode.q.is_planned() {
                self.plan_left_at = t;
                if to.q.is_recovery() {
                    self.plan_missed(t);
                }
            } else if self.landed_from_plan && to.q.is_recovery() && self.tau < CATCH_HOLD_S {
                self.plan_missed(t);
            }
            self.landed_from_plan = self.mode.q.is_planned() && to.q.is_upright();
            jump = Some(Jump {
                from: self.mode,
                to,
                reason,
            });
            // A throw that missed is not repeated: the next throw of its kind uses the family's
            // next member. A miss is a time-out, or a catch it landed in that is lost (D_r)
            // within CATCH_HOLD_S.
            let missed = match (Self::throw_index(self.mode), self.landed_from) {
                (Some(i), _) if to.q.is_recovery() => Some(i),
                (None, Some(i)) if to.q.is_recovery() && self.tau < CATCH_HOLD_S => Some(i),
                _ => None,
            };
            if let Some(i) = missed {
                self.missed(i);
            } else if let Some(i) = self.landed_from
                && to.q.is_throw()
            {
                // The catch the throw landed in was left for the next throw: it worked.
                self.proven(i);
            }
            self.landed_from = match Self::throw_index(self.mode) {
                Some(i) if to.q.is_catch() => Some(i),
                _ => None,
            };
            self.mode = to;
            self.tau = 0.0;
        }
        if self.mode.q.is_upright() && self.tau >= CATCH_HOLD_S {
            self.delay_learnt = true;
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
        self.output(u, x_hat, jump, false)
    }

    /// The period's output: `u`, x̂ with its Lyapunov values, the mode and τ in force.
    pub(super) fn output(&self, u: f64, x_hat: State, jump: Option<Jump>, fault: bool) -> Output {
        Output {
            u,
            x_hat,
            mode: self.mode,
            tau: self.tau,
            jump,
            v_u: self.params.kappa_u.v(&x_hat),
            v_r: self.params.kappa_r.v(&x_hat),
            w_r: self.params.theta.w_r(&x_hat),
            fault,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;
