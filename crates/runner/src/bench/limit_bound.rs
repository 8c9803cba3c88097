//! `bench limit`: for the random starts of `bench global`, the shortest time to the upright
//! catch set (`V_u ≤ c_u`) that the torque limit allows, against the controller's own swing-up
//! time from the same start.
//!
//! The bound comes from the project's own trajectory optimizer: the planner's iLQR
//! (`pendubot_planner::Planner`, inputs clamped at the limit) run at a fixed horizon `T` with a
//! terminal weight that dominates the effort, and a bisection on `T`. A horizon is feasible when
//! the plan ends in the catch set **and** a simulation confirms it: the plan tracked by its own
//! gains, clamped at the limit, integrated on the true plant at `T_s`. The bisection assumes
//! that a feasible horizon stays feasible when lengthened. An optimizer can miss a feasible
//! trajectory, never invent one, so the bound is an upper bound on the true minimum time, and a
//! ratio against it a lower bound on how far from the limit the controller is. A start from
//! which no horizon up to `t_max_s` is feasible is reported as such (the optimizer's failure),
//! not as a number.

use super::{Bench, Failure, Quantiles, par_map, random_failure, random_run, run_seed};
use pendubot_control::{HybridParams, Plan, PlannerSettings};
use pendubot_daq::DaqError;
use pendubot_daq::sim::Script;
use pendubot_model::{Equilibrium, State, Theta, delta, rk4_step};
use pendubot_planner::Planner;
use pendubot_planner::ilqr::Target;
use serde::Serialize;

/// The step of the scan for the first feasible horizon, s.
const SCAN_STEP_S: f64 = 0.05;

/// `bench limit`'s settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitOptions {
    /// Random starts (those of `bench global` with the same seed).
    pub runs: usize,
    /// The bench's seed; run i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
    /// Simulated duration of the controller's run from each start, s.
    pub duration_s: f64,
    /// The longest horizon tried, s.
    pub t_max_s: f64,
    /// The bisection stops when the feasible and infeasible horizons are this close, s.
    pub tolerance_s: f64,
    /// The optimizer's grid, s.
    pub dt_s: f64,
    /// iLQR iterations per horizon.
    pub iterations: usize,
}

impl Default for LimitOptions {
    fn default() -> Self {
        LimitOptions {
            runs: 200,
            seed: 1,
            duration_s: 10.0,
            t_max_s: 2.0,
            tolerance_s: 0.005,
            dt_s: 0.0025,
            iterations: 150,
        }
    }
}

/// One start: the bound, the controller's time and their ratio.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitRun {
    /// The run's seed (`pendubot sim --start random --seed SEED`).
    pub seed: u64,
    /// The start.
    pub x0: [f64; 4],
    /// The shortest feasible horizon found, s; None if none up to `t_max_s` was.
    pub bound_s: Option<f64>,
    /// When the controller's run was upright from (`upright_since_s`), s; None if it did not
    /// end upright.
    pub ours_s: Option<f64>,
    /// `ours_s / bound_s`.
    pub ratio: Option<f64>,
}

/// The report of `bench limit`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LimitReport {
    pub runs: usize,
    /// The torque limit of the bound, N·m.
    pub torque_limit_nm: f64,
    /// The bound over the starts where one was found, s.
    pub bound_s: Quantiles,
    /// The controller's time over the starts where it ended upright, s.
    pub ours_s: Quantiles,
    /// The ratio where both exist.
    pub ratio: Quantiles,
    /// The start with the largest ratio.
    pub worst: Option<LimitRun>,
    /// Starts from which the optimizer found no feasible horizon up to `t_max_s`.
    pub unreachable: Vec<u64>,
    /// Every start, in index order.
    pub results: Vec<LimitRun>,
    /// The starts whose controller run did not end upright.
    pub failures: Vec<Failure>,
}

/// The bound's problem: the true plant with its torque limit, the controller's catch set.
#[derive(Debug, Clone)]
pub struct LimitProblem {
    target: Target,
    settings: PlannerSettings,
    t_max_s: f64,
    tolerance_s: f64,
}

impl LimitProblem {
    /// The problem of `params`' catch set on the plant `plant` with the torque limit
    /// `u_max_nm`.
    pub fn new(params: &HybridParams, plant: Theta, u_max_nm: f64, opts: &LimitOptions) -> Self {
        let mut target = Target::of(params);
        target.theta = plant;
        target.u_max = u_max_nm;
        let base = params
            .planner
            .as_ref()
            .map_or_else(PlannerSettings::default, |p| p.settings);
        let settings = PlannerSettings {
            dt_s: opts.dt_s,
            horizon_s: opts.t_max_s,
            max_horizon_s: opts.t_max_s,
            min_horizon_s: opts.dt_s,
            iterations: opts.iterations,
            // Effort nearly free, the end dominant: the plan only has to get there.
            r: 1e-5,
            w_height: 1.0,
            w_terminal: 1e3,
            ..base
        };
        LimitProblem {
            target,
            settings,
            t_max_s: opts.t_max_s,
            tolerance_s: opts.tolerance_s,
        }
    }

    fn v_u(&self, x: &State) -> f64 {
        let d = delta(x, &Equilibrium::Upright.state());
        d.dot(&(self.target.p_u * d))
    }

    /// Whether the optimizer reaches the catch set from `x0` in `t_s`, confirmed by simulation.
    pub fn feasible(&self, x0: &State, t_s: f64) -> bool {
        let settings = PlannerSettings {
            horizon_s: t_s,
            min_horizon_s: t_s,
            ..self.settings
        };
        let mut planner = Planner::new(settings, self.target.clone());
        let mut plan = Plan::with_capacity(
            (self.t_max_s / self.settings.dt_s).ceil() as usize + 1,
            self.settings.dt_s,
        );
        let cycle = planner.plan(x0, 0.0, &mut plan);
        if plan.is_empty() || cycle.v_end > self.target.c_u {
            return false;
        }
        // The check by simulation: the plan tracked by its gains on the true plant at T_s.
        let ts = self.target.ts;
        let steps = (plan.duration() / ts).round() as usize;
        let lim = self.target.u_max;
        let mut x = *x0;
        for i in 0..steps {
            let u = plan.law(&x, i as f64 * ts).clamp(-lim, lim);
            x = rk4_step(&self.target.theta, &x, u, nalgebra::Vector2::zeros(), ts);
        }
        self.v_u(&x) <= self.target.c_u
    }

    /// The shortest feasible horizon from `x0`, s (0 in the catch set already); None if not
    /// even `t_max_s` is.
    pub fn min_time(&self, x0: &State) -> Option<f64> {
        if self.v_u(x0) <= self.target.c_u {
            return Some(0.0);
        }
        // Scan up from short horizons (the optimizer's cold starts find the short, saturated
        // throws; over a long horizon it can settle in a local minimum short of the set), then
        // bisect between the last infeasible and the first feasible one.
        let mut lo = 0.0;
        let mut hi = None;
        let mut t = SCAN_STEP_S;
        while t <= self.t_max_s + 1e-12 {
            if self.feasible(x0, t) {
                hi = Some(t);
                break;
            }
            lo = t;
            t += SCAN_STEP_S;
        }
        let mut hi = hi?;
        while hi - lo > self.tolerance_s {
            let mid = 0.5 * (lo + hi);
            if self.feasible(x0, mid) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        Some(hi)
    }
}

/// `bench limit`.
pub fn limit(
    bench: &Bench,
    opts: &LimitOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<LimitReport, DaqError> {
    let problem = LimitProblem::new(
        &bench.params,
        bench.sim.plant,
        bench.sim.torque_limit_nm,
        opts,
    );
    let outcomes = par_map(opts.runs, bench.jobs, done, |i| {
        let seed = run_seed(opts.seed, i);
        let (settings, run) = random_run(&bench.sim, seed, opts.duration_s);
        let bound_s = problem.min_time(&run.x0);
        let summary = bench.simulate(settings, &run, &Script::default(), |_, _| {})?;
        let ours_s = if summary.upright {
            summary.upright_since_s
        } else {
            None
        };
        let ratio = match (ours_s, bound_s) {
            (Some(o), Some(b)) if b > 0.0 => Some(o / b),
            _ => None,
        };
        let run = LimitRun {
            seed,
            x0: run.x0.into(),
            bound_s,
            ours_s,
            ratio,
        };
        Ok((run, summary.upright, summary.final_state))
    })
    .into_iter()
    .collect::<Result<Vec<_>, DaqError>>()?;
    let failures = outcomes
        .iter()
        .filter(|(_, upright, _)| !upright)
        .map(|(r, _, end)| random_failure(bench, r.seed, opts.duration_s, *end))
        .collect();
    let results: Vec<LimitRun> = outcomes.into_iter().map(|(r, _, _)| r).collect();
    let of = |f: &dyn Fn(&LimitRun) -> Option<f64>| {
        Quantiles::of(&results.iter().filter_map(f).collect::<Vec<_>>())
    };
    let worst = results
        .iter()
        .filter(|r| r.ratio.is_some())
        .max_by(|a, b| a.ratio.unwrap_or(0.0).total_cmp(&b.ratio.unwrap_or(0.0)))
        .cloned();
    Ok(LimitReport {
        runs: opts.runs,
        torque_limit_nm: bench.sim.torque_limit_nm,
        bound_s: of(&|r| r.bound_s),
        ours_s: of(&|r| r.ours_s),
        ratio: of(&|r| r.ratio),
        worst,
        unreachable: results
            .iter()
            .filter(|r| r.bound_s.is_none())
            .map(|r| r.seed)
            .collect(),
        results,
        failures,
    })
}
