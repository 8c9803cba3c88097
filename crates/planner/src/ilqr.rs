//! Clamped iLQR on the controller's model (issue 14, item 1): from the estimate `x0` to the
//! catch set of `A_u`, with the torque limit as a box on `u`.
//!
//! The cost over a horizon of `N` knots of `dt` is
//!
//! ```text
//! J = Σ_k dt · (r u_k² + w_h h(x_k)) + w_T · V_u(x_N) / c_u,
//! h(x) = (1 − cos φ1) + (1 − cos(φ1 + φ2))      (the tip below the upright, 0 … 4)
//! ```
//!
//! with `V_u(x) = (x − A_u)ᵀ P_u (x − A_u)` of κ_u (angles wrapped). The dynamics are RK4 steps
//! of eq. (2) with `u` held over each knot; their linearization is the ZOH (fifth-order series)
//! of the continuous Jacobian at each knot. The backward pass is the usual Gauss–Newton one
//! (the running cost contributes its gradient, the terminal cost its exact Hessian), with a
//! Levenberg–Marquardt term μ on `Q_uu`; a knot whose new input would leave `±u_max` is
//! clamped and its feedback dropped (the scalar case of box-DDP). The forward pass is a line
//! search over `α ∈ {1, ½, ¼, …}`.
//!
//! After the iterations a second backward pass along the final trajectory gives the tracking
//! gains `K_k`: the time-varying LQR with κ_u's weights (`Q`, `R` scaled to `dt`) and terminal
//! cost `P_u`, so the loop tracks the plan as stiffly as κ_u holds the upright. (The iLQR gains
//! of the cost above are near zero far from the end, where only the terminal cost curves `J`.)
//!
//! Warm starts: a cycle starts from the previous plan shifted to the new start time, keeping
//! its end time (a shrinking horizon), or — without one — from the best of a few short
//! torque pulses, each given a few iterations.

mod shortest;

use crate::budget::{BACKWARD_WORK, Budget, LINEARIZE_WORK, Spent};
use nalgebra::{RowVector4, Vector4};
use pendubot_control::{
    Bootstrap, HybridParams, Objective, Plan, PlannerSettings as Settings, Q, Stabilizer,
};
use pendubot_model::{
    Equilibrium, InputVector, Matrix4, State, Theta, delta, jacobian, rk4_step, sin_cos, zoh_series,
};

/// What the controller's design gives the planner.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    /// The model θ.
    pub theta: Theta,
    /// `P_u` of κ_u.
    pub p_u: Matrix4,
    /// `c_u`: the upright catch level.
    pub c_u: f64,
    /// A plan lands when its end has `V_u ≤ land_fraction · c_u` (`planner.land_fraction`;
    /// the time objective's feasibility test).
    pub land_fraction: f64,
    /// The torque limit, N·m.
    pub u_max: f64,
    /// The control period the tracking weights are per, s.
    pub ts: f64,
    /// κ0 and κ_r, to predict the loop over the planning latency.
    pub kappa0: Bootstrap,
    /// κ_r.
    pub kappa_r: Stabilizer,
}

/// The law the loop applies until the plan being made becomes available.
#[derive(Debug, Clone, Copy)]
pub enum Hold<'a> {
    /// κ0 (recovery).
    Kappa0,
    /// κ_r (caught at rest).
    KappaR,
    /// The plan the loop tracks now (the planned throw).
    Plan(&'a Plan),
}

impl<'a> Hold<'a> {
    /// The law of the loop's mode `q`, with the plan it tracks (κ0 for any other mode).
    pub fn of(q: Q, plan: Option<&'a Plan>) -> Hold<'a> {
        match (q, plan) {
            (Q::CatchRest, _) => Hold::KappaR,
            (Q::Planned, Some(p)) if !p.is_empty() => Hold::Plan(p),
            _ => Hold::Kappa0,
        }
    }
}

impl Target {
    /// The target of a hybrid controller's parameters.
    pub fn of(params: &HybridParams) -> Target {
        Target {
            theta: params.theta,
            p_u: params.kappa_u.p,
            c_u: params.sets.c_u,
            land_fraction: params.planner.map_or(1.0, |c| c.rules.land_fraction),
            u_max: params.torque_limit_nm,
            ts: params.ts,
            kappa0: params.kappa0,
            kappa_r: params.kappa_r.clone(),
        }
    }
}

/// What one planning cycle did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    /// iLQR iterations run.
    pub iterations: usize,
    /// The final cost.
    pub cost: f64,
    /// `V_u` at the predicted end.
    pub v_end: f64,
    /// Whether it started from the previous plan.
    pub warm: bool,
    /// Work done (units of [`crate::budget`]).
    pub work: u64,
    /// Whether the budget ended the iterations early.
    pub over_budget: bool,
    /// Whether a stop cancelled the cycle (its plan is empty and does not land).
    pub cancelled: bool,
}

/// The planner: settings, target, and every buffer a cycle needs, allocated once.
#[derive(Debug, Clone)]
pub struct Planner {
    s: Settings,
    target: Target,
    a_u: State,
    cap: usize,
    n: usize,
    xs: Vec<State>,
    us: Vec<f64>,
    xs_new: Vec<State>,
    us_new: Vec<f64>,
    a: Vec<Matrix4>,
    b: Vec<InputVector>,
    kff: Vec<f64>,
    kfb: Vec<RowVector4<f64>>,
    gains: Vec<RowVector4<f64>>,
    best_x: Vec<State>,
    best_u: Vec<f64>,
    /// Knots of the trajectory in `best_x`, `best_u` (the time objective's bisection).
    best_n: usize,
    mu: f64,
    /// The previous cycle's start time and horizon end (for the warm start).
    prev: Option<(f64, f64)>,
    cycles: u64,
    /// Work done in the current cycle, and what the last check of its budget said.
    work: u64,
    spent: Spent,
}

const MU_MIN: f64 = 1e-6;
const MU_MAX: f64 = 1e8;
/// Rollouts of one line search at most (α = 1, ½, …, 1/128).
const LINE_SEARCH_TRIES: usize = 8;
/// Relative cost reduction below which the iterations stop.
const CONVERGED: f64 = 1e-5;

impl Planner {
    /// A planner; its plans have room for `max_horizon_s / dt` knots.
    pub fn new(settings: Settings, target: Target) -> Planner {
        let cap = (settings.max_horizon_s / settings.dt_s).ceil().max(1.0) as usize;
        Planner {
            s: settings,
            target,
            a_u: Equilibrium::Upright.state(),
            cap,
            n: 0,
            xs: vec![State::zeros(); cap + 1],
            us: vec![0.0; cap],
            xs_new: vec![State::zeros(); cap + 1],
            us_new: vec![0.0; cap],
            a: vec![Matrix4::zeros(); cap],
            b: vec![InputVector::zeros(); cap],
            kff: vec![0.0; cap],
            kfb: vec![RowVector4::zeros(); cap],
            gains: vec![RowVector4::zeros(); cap],
            best_x: vec![State::zeros(); cap + 1],
            best_u: vec![0.0; cap],
            best_n: 0,
            mu: MU_MIN,
            prev: None,
            cycles: 0,
            work: 0,
            spent: Spent::Within,
        }
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.s
    }

    /// An empty plan with this planner's capacity (for the hand-off buffers).
    pub fn empty_plan(&self) -> Plan {
        Plan::with_capacity(self.cap, self.s.dt_s)
    }

    /// Forget the previous plan: the next cycle starts cold.
    pub fn reset(&mut self) {
        self.prev = None;
        self.mu = MU_MIN;
    }

    /// Whether the current trajectory ends in the catch set (`V_u ≤ c_u`; false if NaN).
    fn lands(&self) -> bool {
        self.v_u(&self.xs[self.n]) <= self.target.c_u
    }

    fn v_u(&self, x: &State) -> f64 {
        let d = delta(x, &self.a_u);
        d.dot(&(self.target.p_u * d))
    }

    #[inline]
    fn running(&self, x: &State, u: f64) -> f64 {
        let (s1, c1) = sin_cos(x[0]);
        let (s2, c2) = sin_cos(x[2]);
        let h = (1.0 - c1) + (1.0 - (c1 * c2 - s1 * s2));
        self.s.dt_s * (self.s.r * u * u + self.s.w_height * h)
    }

    fn terminal(&self, x: &State) -> f64 {
        self.s.w_terminal * self.v_u(x) / self.target.c_u
    }

    /// Rolls `us_new` out from `x0` into `xs_new` (inputs clamped) and returns the cost; with
    /// `feedback`, the inputs are `us + α kff + K (x − xs)` first.
    fn rollout(&mut self, x0: &State, feedback: Option<f64>) -> f64 {
        let th = self.target.theta;
        let lim = self.target.u_max;
        let mut x = *x0;
        let mut cost = 0.0;
        self.work += self.n as u64;
        self.xs_new[0] = x;
        for k in 0..self.n {
            let u = match feedback {
                Some(alpha) => {
                    let dx = delta(&x, &self.xs[k]);
                    self.us[k] + alpha * self.kff[k] + (self.kfb[k] * dx)[0]
                }
                None => self.us_new[k],
            }
            .clamp(-lim, lim);
            self.us_new[k] = u;
            cost += self.running(&x, u);
            x = rk4_step(&th, &x, u, nalgebra::Vector2::zeros(), self.s.dt_s);
            self.xs_new[k + 1] = x;
        }
        if !x.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        cost + self.terminal(&x)
    }

    fn accept(&mut self) {
        let n = self.n;
        self.xs[..=n].copy_from_slice(&self.xs_new[..=n]);
        self.us[..n].copy_from_slice(&self.us_new[..n]);
    }

    fn linearize(&mut self) {
        self.work += self.n as u64 * LINEARIZE_WORK;
        let th = self.target.theta;
        for k in 0..self.n {
            let (f, g) = jacobian(&th, &self.xs[k], self.us[k]);
            let (a, b) = zoh_series(&f, &g, self.s.dt_s);
            self.a[k] = a;
            self.b[k] = b;
        }
    }

    /// The backward pass: the reduction of the cost its step promises at `α = 1` (the
    /// quadratic model's `−Σ (k Q_u + ½ k² Q_uu)`), or `None` if `Q_uu` was not positive (μ is
    /// then raised).
    #[allow(non_snake_case)]
    fn backward(&mut self) -> Option<f64> {
        let n = self.n;
        let lim = self.target.u_max;
        let dt = self.s.dt_s;
        let scale = self.s.w_terminal / self.target.c_u;
        let d_n = delta(&self.xs[n], &self.a_u);
        let mut Vx: Vector4<f64> = self.target.p_u * d_n * (2.0 * scale);
        let mut Vxx: Matrix4 = self.target.p_u * (2.0 * scale);
        let mut promised = 0.0;
        self.work += n as u64 * BACKWARD_WORK;
        for k in (0..n).rev() {
            let x = &self.xs[k];
            let u = self.us[k];
            let (s1, c1) = sin_cos(x[0]);
            let (s2, c2) = sin_cos(x[2]);
            let s12 = s1 * c2 + c1 * s2;
            let lx = Vector4::new(s1 + s12, 0.0, s12, 0.0) * (dt * self.s.w_height);
            let lu = 2.0 * dt * self.s.r * u;
            let luu = 2.0 * dt * self.s.r;
            let A = &self.a[k];
            let B = &self.b[k];
            let Qx = lx + A.transpose() * Vx;
            let Qu = lu + B.dot(&Vx);
            let VxxA = Vxx * A;
            let Qxx = A.transpose() * VxxA;
            let VxxB = Vxx * B;
            let Quu = luu + B.dot(&VxxB);
            let Qux: RowVector4<f64> = VxxB.transpose() * A;
            let Quu_reg = Quu + self.mu;
            if Quu_reg.is_nan() || Quu_reg <= 0.0 {
                return None;
            }
            let mut kff = -Qu / Quu_reg;
            let mut K = -Qux / Quu_reg;
            let u_new = u + kff;
            if u_new > lim || u_new < -lim {
                kff = u_new.clamp(-lim, lim) - u;
                K = RowVector4::zeros();
            }
            Vx = Qx + K.transpose() * (Quu * kff + Qu) + Qux.transpose() * kff;
            let m = Qxx + K.transpose() * (K * Quu) + K.transpose() * Qux + Qux.transpose() * K;
            Vxx = (m + m.transpose()) * 0.5;
            promised -= kff * Qu + 0.5 * kff * kff * Quu;
            self.kff[k] = kff;
            self.kfb[k] = K;
        }
        Some(promised)
    }

    /// Time-varying LQR gains along the current trajectory (κ_u's weights, terminal `P_u`).
    #[allow(non_snake_case)]
    fn tracking_gains(&mut self) {
        let per = self.s.dt_s / self.target.ts;
        let Q = Matrix4::from_diagonal(&Vector4::from(self.s.q_track)) * per;
        let R = self.s.r_track * per;
        let mut P = self.target.p_u;
        self.work += self.n as u64 * BACKWARD_WORK;
        for k in (0..self.n).rev() {
            let A = &self.a[k];
            let B = &self.b[k];
            let pb = P * B;
            let s = R + B.dot(&pb);
            let K: RowVector4<f64> = (pb.transpose() * A) / s;
            let next = Q + A.transpose() * P * (A - B * K);
            P = (next + next.transpose()) * 0.5;
            self.gains[k] = if K.iter().all(|v| v.is_finite()) {
                K
            } else {
                RowVector4::zeros()
            };
        }
    }

    /// Whether the cycle may go on: checks `budget` (and remembers what it said).
    fn within(&mut self, budget: &Budget<'_>) -> bool {
        if self.spent == Spent::Within {
            self.spent = budget.check(self.work);
        }
        self.spent == Spent::Within
    }

    /// Up to `iterations` iLQR iterations on the current guess, while `budget` lasts; returns
    /// (iterations, cost).
    fn iterate(
        &mut self,
        x0: &State,
        iterations: usize,
        mut cost: f64,
        budget: &Budget<'_>,
    ) -> (usize, f64) {
        let mut done = 0;
        let mut alpha0: f64 = 1.0;
        while done < iterations && self.within(budget) {
            done += 1;
            self.linearize();
            let Some(promised) = self.backward() else {
                self.mu = (self.mu * 10.0).min(MU_MAX);
                continue;
            };
            if promised < CONVERGED * cost.abs().max(1e-12) {
                // Converged: the step promises less than a successful one that ends the
                // iterations would bring (no line search spent on it, issue 24).
                break;
            }
            let mut improved = false;
            let mut alpha = alpha0;
            for _ in 0..LINE_SEARCH_TRIES {
                if !self.within(budget) {
                    break;
                }
                let c = self.rollout(x0, Some(alpha));
                if c < cost {
                    let gain = (cost - c) / cost.abs().max(1e-12);
                    cost = c;
                    self.accept();
                    improved = true;
                    alpha0 = (2.0 * alpha).min(1.0);
                    if gain < CONVERGED {
                        done = iterations; // converged
                    }
                    break;
                }
                alpha *= 0.5;
            }
            if improved {
                self.mu = (self.mu * 0.3).max(MU_MIN);
            } else {
                self.mu = (self.mu * 10.0).min(MU_MAX);
                if self.mu >= MU_MAX {
                    break;
                }
            }
        }
        (done, cost)
    }

    /// `us + K (x − xs)` of the previous plan (shifted by `shift` knots, zero input after its
    /// end) rolled out from `x0` over `n` knots into `xs_new`, `us_new`; returns the cost.
    fn rollout_policy(&mut self, x0: &State, shift: usize, n: usize) -> f64 {
        let th = self.target.theta;
        let lim = self.target.u_max;
        let old_n = self.n;
        let mut x = *x0;
        let mut cost = 0.0;
        self.work += n as u64;
        self.xs_new[0] = x;
        for k in 0..n {
            let j = k + shift;
            let u = if j < old_n {
                let dx = delta(&x, &self.xs[j]);
                (self.us[j] - (self.gains[j] * dx)[0]).clamp(-lim, lim)
            } else {
                0.0
            };
            self.us_new[k] = u;
            cost += self.running(&x, u);
            x = rk4_step(&th, &x, u, nalgebra::Vector2::zeros(), self.s.dt_s);
            self.xs_new[k + 1] = x;
        }
        if !x.iter().all(|v| v.is_finite()) {
            return f64::INFINITY;
        }
        cost + self.terminal(&x)
    }

    /// Cold starts over `n` knots: a few torque pulses (none, ±u_max/2 for 0.1 s or 0.25 s),
    /// each improved by half a cycle's iterations; the best replaces the current trajectory if
    /// it beats `incumbent`. Returns (iterations, cost, whether a cold start won).
    fn cold(
        &mut self,
        x0: &State,
        n: usize,
        incumbent: f64,
        budget: &Budget<'_>,
    ) -> (usize, f64, bool) {
        let dt = self.s.dt_s;
        let keep_n = self.n;
        if incumbent.is_finite() {
            self.best_x[..=keep_n].copy_from_slice(&self.xs[..=keep_n]);
            self.best_u[..keep_n].copy_from_slice(&self.us[..keep_n]);
        }
        let mut best = (incumbent, keep_n, false);
        let few = (self.s.iterations / 2).max(1);
        let mut iterations = 0;
        for (amp, len) in [
            (0.0, 0.0),
            (0.5, 0.1),
            (-0.5, 0.1),
            (0.5, 0.25),
            (-0.5, 0.25),
        ] {
            // (The first candidate runs whatever the budget when there is nothing to keep.)
            if best.0.is_finite() && !self.within(budget) {
                break;
            }
            self.n = n;
            let pulse = (len / dt).round() as usize;
            for k in 0..n {
                self.us_new[k] = if k < pulse {
                    amp * self.target.u_max
                } else {
                    0.0
                };
            }
            let mu = self.mu;
            self.mu = MU_MIN;
            let c0 = self.rollout(x0, None);
            self.accept();
            let (it, c) = self.iterate(x0, few, c0, budget);
            iterations += it;
            if c < best.0 {
                best = (c, n, true);
                self.best_x[..=n].copy_from_slice(&self.xs[..=n]);
                self.best_u[..n].copy_from_slice(&self.us[..n]);
            } else {
                self.mu = mu;
            }
        }
        let (cost, bn, took) = best;
        self.n = bn;
        self.xs[..=bn].copy_from_slice(&self.best_x[..=bn]);
        self.us[..bn].copy_from_slice(&self.best_u[..bn]);
        (iterations, cost, took)
    }

    /// One planning cycle for a plan that becomes available `lead_s` after the estimate
    /// `x_hat` of loop time `t`: the loop is predicted over the lead on the model, with `hold`
    /// at `T_s`, and the plan starts from the prediction (so it begins where the arm will be
    /// when the loop first reads it). See [`Planner::plan`].
    pub fn plan_ahead(
        &mut self,
        x_hat: &State,
        t: f64,
        hold: Hold<'_>,
        lead_s: f64,
        out: &mut Plan,
        budget: &Budget<'_>,
    ) -> Cycle {
        let ts = self.target.ts;
        let steps = (lead_s / ts).round().max(0.0) as u64;
        let th = self.target.theta;
        let mut x = *x_hat;
        for i in 0..steps {
            let ti = t + i as f64 * ts;
            let u = match hold {
                Hold::Kappa0 => self.target.kappa0.u(&th, &x),
                Hold::KappaR => self.target.kappa_r.u(&x),
                Hold::Plan(p) => p.law(&x, ti),
            }
            .clamp(-self.target.u_max, self.target.u_max);
            x = rk4_step(&th, &x, u, nalgebra::Vector2::zeros(), ts);
        }
        self.plan_within(&x, t + steps as f64 * ts, out, budget)
    }

    /// One planning cycle from the estimate `x0` at loop time `t0`: writes the plan into `out`
    /// (its buffers are reused) and returns what the cycle did.
    pub fn plan(&mut self, x0: &State, t0: f64, out: &mut Plan) -> Cycle {
        self.plan_within(x0, t0, out, &Budget::Unlimited)
    }

    /// [`Planner::plan`] within `budget`: the iterations end when it is spent (the plan is
    /// the best trajectory so far), and a cancelled cycle leaves `out` empty, not landing.
    pub fn plan_within(
        &mut self,
        x0: &State,
        t0: f64,
        out: &mut Plan,
        budget: &Budget<'_>,
    ) -> Cycle {
        let dt = self.s.dt_s;
        self.cycles += 1;
        self.work = 0;
        self.spent = Spent::Within;
        let min_n = ((self.s.min_horizon_s / dt).round() as usize).clamp(1, self.cap);
        let cold_n = ((self.s.horizon_s / dt).round() as usize).clamp(min_n, self.cap);
        let mut cost = f64::INFINITY;
        let mut iterations = 0;
        let mut warm = false;
        if let Some((t_prev, t_end)) = self.prev
            && t0 >= t_prev
            && self.n > 0
        {
            // The previous plan's closed-loop policy from the new start, to the same end time,
            // or with the cold horizon again if it did not land.
            let shift = ((t0 - t_prev) / dt).round() as usize;
            let lands = self.lands();
            let remaining = ((t_end - t0) / dt).round().max(0.0) as usize;
            let n = if lands {
                remaining
            } else {
                remaining.max(cold_n)
            }
            .clamp(min_n, self.cap);
            cost = self.rollout_policy(x0, shift, n);
            self.n = n;
            self.accept();
            warm = true;
            if !self.lands() {
                // Stuck: let the cold starts compete with it.
                let (it, c) = self.iterate(x0, self.s.iterations, cost, budget);
                iterations += it;
                cost = c;
            }
        }
        if !warm || !self.lands() {
            let (it, c, took) = match self.s.objective {
                Objective::Effort => self.cold(x0, cold_n, cost, budget),
                Objective::Time => self.ladder(x0, min_n, cold_n, cost, budget),
            };
            iterations += it;
            cost = c;
            warm &= !took;
        }
        let (it, c) = self.iterate(x0, self.s.iterations, cost, budget);
        iterations += it;
        cost = c;
        if self.s.objective == Objective::Time {
            // The shortest horizon that still lands, from the one just found.
            if self.lands_for_entry() {
                let (it, c) = self.shorten(x0, min_n, cost, budget);
                iterations += it;
                cost = c;
            }
        }
        if self.spent == Spent::Cancelled {
            // A stop: nothing is handed on, and the next cycle starts cold.
            self.prev = None;
            out.id = self.cycles;
            out.x.clear();
            out.u.clear();
            out.k.clear();
            out.v_end = f64::INFINITY;
            return Cycle {
                iterations,
                cost,
                v_end: f64::INFINITY,
                warm,
                work: self.work,
                over_budget: false,
                cancelled: true,
            };
        }
        self.linearize();
        self.tracking_gains();
        self.prev = Some((t0, t0 + self.n as f64 * dt));
        let n = self.n;
        out.id = self.cycles;
        out.t0 = t0;
        out.x0 = *x0;
        out.dt = dt;
        out.x.clear();
        out.x.extend_from_slice(&self.xs[..=n]);
        out.u.clear();
        out.u.extend_from_slice(&self.us[..n]);
        out.k.clear();
        out.k.extend_from_slice(&self.gains[..n]);
        out.v_end = self.v_u(&self.xs[n]);
        Cycle {
            iterations,
            cost,
            v_end: out.v_end,
            warm,
            work: self.work,
            over_budget: self.spent == Spent::Over,
            cancelled: false,
        }
    }
}
