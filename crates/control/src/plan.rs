//! A planned throw (issue 14): a trajectory made online by the planner (`pendubot-planner`,
//! iLQR on the controller's model) from the estimate x̂ at time `t0` to the catch set of `A_u`,
//! and tracked by the loop with the same law as the recorded throws,
//! `u = sat(u*(τ) − K(τ) (x̂ − x*(τ)))`, angles wrapped.
//!
//! The planner works on a grid of `dt` (a multiple of `T_s`); the loop reads `x*` interpolated
//! linearly between knots and `u*`, `K` held over each knot interval, as the planner's rollout
//! holds `u`. A plan is preallocated at its capacity and overwritten in place
//! ([`Plan::assign`]), so handing plans to the loop (a triple buffer in the daemon, virtual time
//! in simulation) never allocates.
//!
//! Units: rad, rad/s, N·m, s; `t0` is on the loop's clock (time since the run started).

use nalgebra::RowVector4;
use pendubot_model::{State, delta, wrap_angle};

/// What the planner's plans minimize (`planner.objective`, issue 24).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Objective {
    /// The iLQR cost over the horizon of the cold start, kept by the shrinking horizon
    /// (issue 14's planner).
    #[default]
    Effort,
    /// The shortest horizon whose plan still lands: a bisection on the horizon, each horizon
    /// the same iLQR cost, the torque limit a box on `u`.
    Time,
}

impl Objective {
    /// The objective of a configuration name (`"effort"`, `"time"`).
    pub fn from_name(s: &str) -> Option<Objective> {
        match s {
            "effort" => Some(Objective::Effort),
            "time" => Some(Objective::Time),
            _ => None,
        }
    }
}

/// The settings of the planner's iLQR (`[planner]`; see `pendubot-planner`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerSettings {
    /// What the plans minimize.
    pub objective: Objective,
    /// The planning grid, s.
    pub dt_s: f64,
    /// The horizon of a cold start, s.
    pub horizon_s: f64,
    /// The longest horizon, s (the plans' capacity).
    pub max_horizon_s: f64,
    /// A shrinking horizon is not cut below this, s.
    pub min_horizon_s: f64,
    /// iLQR iterations per planning cycle.
    pub iterations: usize,
    /// `r`: input weight, 1/(N·m)² per s.
    pub r: f64,
    /// `w_h`: weight of the tip's height deficit, per s.
    pub w_height: f64,
    /// `w_T`: weight of `V_u(x_N) / c_u`.
    pub w_terminal: f64,
    /// A planning cycle every this many control periods (virtual time; the daemon's planner
    /// thread starts a cycle at the same rate).
    pub every_periods: u32,
    /// In virtual time, a plan becomes available this many periods after the estimate it was
    /// made from (the modelled planning latency).
    pub latency_periods: u32,
    /// `diag(Q)` of the plans' tracking gains, per control period (the configuration fills in
    /// κ_u's LQR weights, `gains.lqr.q`).
    pub q_track: [f64; 4],
    /// `R` of the tracking gains (`gains.lqr.r`).
    pub r_track: f64,
}

impl Default for PlannerSettings {
    fn default() -> PlannerSettings {
        PlannerSettings {
            objective: Objective::Effort,
            dt_s: 0.005,
            horizon_s: 0.6,
            max_horizon_s: 3.0,
            min_horizon_s: 0.2,
            iterations: 8,
            r: 0.01,
            w_height: 1.0,
            w_terminal: 10.0,
            every_periods: 40,
            latency_periods: 20,
            q_track: [13.0, 5.0, 5.0, 3.0],
            r_track: 1.0,
        }
    }
}

/// The supervisor's rules for the planned throw (q = 3): its entry and leaving sets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanRules {
    /// Entry: the plan's predicted end has `V_u ≤ land_fraction · c_u`.
    pub land_fraction: f64,
    /// A plan whose estimate is older than this is stale, s.
    pub max_age_s: f64,
    /// The funnel: the tracking error's angles stay within this, rad …
    pub funnel_angle_rad: f64,
    /// … and its velocities within this, rad/s. Entry needs half the funnel.
    pub funnel_rate_rad_s: f64,
    /// τ_plan: time-out of the planned throw, s.
    pub tau_plan_s: f64,
    /// Planned throws missed in a row (left for recovery, or a catch lost within
    /// `CATCH_HOLD_S`) before the planner is suspended.
    pub max_misses: u32,
    /// How long the planner is suspended after `max_misses`, s: the paper's path runs alone.
    pub backoff_s: f64,
    /// The recorded throws (`S_r→u`, `S_ur→r`, `S_ru→r`) start only once the mode has lasted
    /// this long, s, while the planner may throw: its first plan can be entered first, and
    /// the recorded throw remains the safety net (issue 24).
    pub wait_s: f64,
}

impl Default for PlanRules {
    fn default() -> PlanRules {
        PlanRules {
            land_fraction: 0.5,
            max_age_s: 0.1,
            funnel_angle_rad: 0.3,
            funnel_rate_rad_s: 3.0,
            tau_plan_s: 4.0,
            max_misses: 3,
            backoff_s: 6.0,
            wait_s: 0.0,
        }
    }
}

impl PlanRules {
    /// Whether the tracking error `e` is inside `fraction` of the funnel.
    #[inline]
    pub fn in_funnel(&self, e: &State, fraction: f64) -> bool {
        e[0].abs().max(e[2].abs()) <= fraction * self.funnel_angle_rad
            && e[1].abs().max(e[3].abs()) <= fraction * self.funnel_rate_rad_s
    }
}

/// The planner of a hybrid controller: its iLQR settings and the supervisor's rules.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlannerConfig {
    /// The iLQR.
    pub settings: PlannerSettings,
    /// Entry and leaving.
    pub rules: PlanRules,
}

/// A trajectory from `x0` at time `t0` to the upright catch set, with its tracking gains.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Sequence number of the planning cycle that made it; 0: no plan yet.
    pub id: u64,
    /// The loop time of the estimate it was made from, s.
    pub t0: f64,
    /// The estimate it was made from.
    pub x0: State,
    /// The planning grid, s.
    pub dt: f64,
    /// `x*` at the knots, `len + 1` of them (capacity fixed at construction).
    pub x: Vec<State>,
    /// `u*` over each knot interval, `len` of them.
    pub u: Vec<f64>,
    /// `K` of each knot interval, `len` of them.
    pub k: Vec<RowVector4<f64>>,
    /// `V_u` of the predicted end `x*(len·dt)` (the planner's model).
    pub v_end: f64,
}

impl Plan {
    /// An empty plan (id 0) with room for `capacity` knot intervals.
    pub fn with_capacity(capacity: usize, dt: f64) -> Plan {
        Plan {
            id: 0,
            t0: 0.0,
            x0: State::zeros(),
            dt,
            x: Vec::with_capacity(capacity + 1),
            u: Vec::with_capacity(capacity),
            k: Vec::with_capacity(capacity),
            v_end: f64::INFINITY,
        }
    }

    /// Whether it holds a trajectory.
    pub fn is_empty(&self) -> bool {
        self.id == 0 || self.u.is_empty() || self.x.len() != self.u.len() + 1
    }

    /// Knot intervals.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// The planned duration, s.
    pub fn duration(&self) -> f64 {
        self.u.len() as f64 * self.dt
    }

    /// Copies `other` into this plan without allocating while `other` fits the capacity
    /// (`Vec::clone_from` reuses the buffers).
    pub fn assign(&mut self, other: &Plan) {
        self.id = other.id;
        self.t0 = other.t0;
        self.x0 = other.x0;
        self.dt = other.dt;
        self.x.clone_from(&other.x);
        self.u.clone_from(&other.u);
        self.k.clone_from(&other.k);
        self.v_end = other.v_end;
    }

    /// The knot interval and the fraction into it at loop time `t` (clamped to the plan).
    #[inline]
    fn locate(&self, t: f64) -> (usize, f64) {
        let s = ((t - self.t0) / self.dt).max(0.0);
        let n = self.u.len();
        if !s.is_finite() || s >= n as f64 {
            return (n.saturating_sub(1), 1.0);
        }
        let i = s.floor() as usize;
        (i.min(n - 1), s - i as f64)
    }

    /// `x*(t)`: linear between knots (angles along the shorter way), the end after it.
    #[inline]
    pub fn x_at(&self, t: f64) -> State {
        if self.is_empty() {
            return self.x0;
        }
        let (i, f) = self.locate(t);
        let a = self.x[i];
        let d = delta(&self.x[i + 1], &a);
        State::new(
            wrap_angle(a[0] + f * d[0]),
            a[1] + f * d[1],
            wrap_angle(a[2] + f * d[2]),
            a[3] + f * d[3],
        )
    }

    /// The tracking error `x̂ − x*(t)`, angles wrapped.
    #[inline]
    pub fn error(&self, x_hat: &State, t: f64) -> State {
        delta(x_hat, &self.x_at(t))
    }

    /// `u*(t) − K(t) (x̂ − x*(t))`, before saturation; 0 for an empty plan.
    #[inline]
    pub fn law(&self, x_hat: &State, t: f64) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let (i, _) = self.locate(t);
        let e = self.error(x_hat, t);
        self.u[i] - (self.k[i] * e)[0]
    }

    /// The time the plan ends, on the loop's clock, s.
    pub fn t_end(&self) -> f64 {
        self.t0 + self.duration()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> Plan {
        let mut p = Plan::with_capacity(4, 0.01);
        p.id = 1;
        p.t0 = 2.0;
        p.x = (0..3)
            .map(|i| State::new(3.1 + 0.02 * f64::from(i), 1.0, 0.0, 0.0))
            .collect();
        p.u = vec![1.0, 2.0];
        p.k = vec![RowVector4::new(10.0, 0.0, 0.0, 0.0); 2];
        p.v_end = 5.0;
        p
    }

    #[test]
    fn interpolates_across_the_wrap_and_holds_the_end() {
        let p = plan();
        // Half-way through the second interval: 3.12 + 0.01 = 3.13 (below π, no wrap yet).
        assert!((p.x_at(2.015)[0] - 3.13).abs() < 1e-12);
        // x*[2] = 3.14 < π; the error of a state just across the wrap is small.
        let across = State::new(3.145 - std::f64::consts::TAU, 1.0, 0.0, 0.0);
        let e = p.error(&across, 2.02);
        assert!(e[0].abs() < 0.01, "{e}");
        // After the end: the last knot and the last input.
        assert_eq!(p.x_at(10.0), p.x[2]);
        assert_eq!(p.law(&p.x[2], 10.0), 2.0);
        // Before the start: the first interval.
        assert_eq!(p.law(&p.x[0], 1.0), 1.0);
    }

    #[test]
    fn the_law_feeds_back_the_error() {
        let p = plan();
        let x = p.x_at(2.005) + State::new(0.01, 0.0, 0.0, 0.0);
        assert!((p.law(&x, 2.005) - (1.0 - 0.1)).abs() < 1e-9);
        assert_eq!(Plan::with_capacity(3, 0.01).law(&x, 0.0), 0.0);
    }

    #[test]
    fn assign_reuses_the_buffers() {
        let p = plan();
        let mut q = Plan::with_capacity(4, 0.01);
        let ptr = q.u.as_ptr();
        q.assign(&p);
        assert_eq!(q, p);
        assert_eq!(q.u.as_ptr(), ptr, "no reallocation within the capacity");
    }
}
