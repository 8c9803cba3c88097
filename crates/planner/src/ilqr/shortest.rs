//! The time objective (`planner.objective = "time"`, issue 24): plans to the catch set over
//! the shortest horizon the planner can make land, found in two ways.
//!
//! - **A cold start** ([`Planner::ladder`]) tries the pulses of [`Planner::cold`] over
//!   horizons from `min_horizon_s` up, each [`LADDER_RATIO`] times the last, to `horizon_s`,
//!   and stops at the first that lands.
//! - **Every cycle with a landing plan** ([`Planner::shorten`]) first cuts it at its first
//!   knot in the landing level (from `min_horizon_s` on), then tries shorter horizons: the
//!   plan's inputs compressed in time onto the shorter grid and improved by a cycle's iLQR
//!   iterations. A sixteenth of the horizon less first, the step halved on a failure down to
//!   [`TOLERANCE_KNOTS`], at most [`SHORTEN_TRIALS`] trials. The receding horizon repeats
//!   this at every cycle, so the plan's end moves earlier while the arm follows it.
//!
//! "Lands" is the admission's own test, `V_u ≤ land_fraction · c_u` at the plan's end. Inputs
//! stay clamped at the torque limit, so short horizons drive the plan towards the saturated,
//! bang-bang throw the motor allows. The iLQR is local and the search is greedy, so a plan may
//! be longer than the plant's minimum time, never shorter. Every trial reuses the planner's
//! buffers (no allocation) and checks the cycle's budget.

use super::{MU_MIN, Planner};
use crate::budget::Budget;
use pendubot_model::State;

/// The search stops when a horizon this many knots shorter than the shortest landing one
/// fails.
pub const TOLERANCE_KNOTS: usize = 2;
/// The first step of the search is the landing horizon over this.
const SHRINK_DIVISOR: usize = 16;
/// Shorter horizons tried per cycle at most: the receding horizon goes on shortening the
/// plan at every cycle (measured in docs/results.md: two trials give most of the gain of an
/// unbounded search, at two thirds of its cost).
const SHORTEN_TRIALS: usize = 2;

/// The horizons of a cold start grow by this ratio.
const LADDER_RATIO: f64 = 1.4;

impl Planner {
    /// Whether the current trajectory lands for the admission (`V_u ≤ land_fraction · c_u`).
    pub(super) fn lands_for_entry(&self) -> bool {
        self.v_u(&self.xs[self.n]) <= self.target.land_fraction * self.target.c_u
    }

    fn keep_best(&mut self) {
        let n = self.n;
        self.best_x[..=n].copy_from_slice(&self.xs[..=n]);
        self.best_u[..n].copy_from_slice(&self.us[..n]);
        self.best_n = n;
    }

    fn restore_best(&mut self) {
        let n = self.best_n;
        self.n = n;
        self.xs[..=n].copy_from_slice(&self.best_x[..=n]);
        self.us[..n].copy_from_slice(&self.best_u[..n]);
    }

    /// The best trajectory's inputs compressed onto `n` knots, rolled out from `x0` and
    /// improved by a cycle's iterations; returns (iterations, cost, whether it lands).
    fn try_horizon(&mut self, x0: &State, n: usize, budget: &Budget<'_>) -> (usize, f64, bool) {
        let m = self.best_n;
        for k in 0..n {
            self.us_new[k] = self.best_u[(k * m) / n];
        }
        self.n = n;
        self.mu = MU_MIN;
        let c0 = self.rollout(x0, None);
        self.accept();
        let (it, c) = self.iterate(x0, self.s.iterations, c0, budget);
        (it, c, c.is_finite() && self.lands_for_entry())
    }

    /// The time objective's cold start: the pulses of [`Planner::cold`] over horizons from
    /// `floor` knots up, each [`LADDER_RATIO`] times the last, to `top`, until one lands or
    /// the budget is spent, each competing with the trajectory so far (of cost `incumbent`
    /// first). Returns (iterations, cost, whether a cold start won).
    pub(super) fn ladder(
        &mut self,
        x0: &State,
        floor: usize,
        top: usize,
        incumbent: f64,
        budget: &Budget<'_>,
    ) -> (usize, f64, bool) {
        let mut n = floor.clamp(1, top);
        let (mut iterations, mut cost, mut took) = (0, incumbent, false);
        loop {
            let (it, c, t) = self.cold(x0, n, cost, budget);
            iterations += it;
            cost = c;
            took |= t;
            if self.lands_for_entry() || n >= top || !self.within(budget) {
                return (iterations, cost, took);
            }
            n = ((n as f64 * LADDER_RATIO).ceil() as usize).min(top);
        }
    }

    /// From a landing trajectory of `self.n` knots with cost `cost`: shorter landing ones,
    /// down to `floor` knots (see the module docs). Returns the iterations run and the cost
    /// of the trajectory kept.
    pub(super) fn shorten(
        &mut self,
        x0: &State,
        floor: usize,
        cost: f64,
        budget: &Budget<'_>,
    ) -> (usize, f64) {
        let mut best_cost = cost;
        let level = self.target.land_fraction * self.target.c_u;
        if let Some(k) = (floor.max(1)..self.n).find(|&k| self.v_u(&self.xs[k]) <= level) {
            // The plan lands before its end already: cut it there (what the catch would do).
            self.us_new[..k].copy_from_slice(&self.us[..k]);
            self.n = k;
            best_cost = self.rollout(x0, None);
            self.accept();
        }
        self.keep_best();
        let mut step = (self.n / SHRINK_DIVISOR).max(TOLERANCE_KNOTS);
        let mut iterations = 0;
        for _ in 0..SHORTEN_TRIALS {
            if !self.within(budget) {
                break;
            }
            let n = self.best_n;
            if n <= floor {
                break;
            }
            let next = n.saturating_sub(step).max(floor);
            let (it, c, lands) = self.try_horizon(x0, next, budget);
            iterations += it;
            if lands {
                best_cost = c;
                self.keep_best();
            } else if step > TOLERANCE_KNOTS {
                step = (step / 2).max(TOLERANCE_KNOTS);
            } else {
                break;
            }
        }
        self.restore_best();
        (iterations, best_cost)
    }
}
