//! What bounds one planning cycle (issue 23, rows 1 and 2): a budget the planner checks
//! between iterations, from the replanning period it plans for (`planner.every_periods` control
//! periods), and the load-time check that the budget can be honoured.
//!
//! - On the real clock (the daemon's planner thread), the budget is a deadline one replanning
//!   period after the cycle began, and the thread's stop flag **cancels** a cycle: a stop is
//!   seen within one iteration, so the thread ends whatever the settings.
//! - In virtual time (`pendubot sim`, the benches, the threaded driver in lockstep), the clock
//!   does not move while the planner computes, so the budget is counted in *work*: one unit is
//!   one knot of a rollout (an RK4 step of eq. 2 and its running cost), a linearization or a
//!   backward step counts [`LINEARIZE_WORK`] or [`BACKWARD_WORK`] units per knot, and the
//!   replanning period holds `period / NS_PER_WORK` units. Deterministic for a seed, and the
//!   same in both virtual-time drivers.
//!
//! The budget is checked between iterations, between the rollouts of a line search and between
//! the cold-start candidates, so a cycle can overrun it by what runs between two checks: a
//! linearization, a backward pass and a rollout at the longest horizon, then the final
//! linearization and tracking gains. [`check_fits`] refuses, at load, settings where that
//! indivisible work alone cannot fit the replanning period.

use pendubot_control::PlannerSettings as Settings;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

/// Modelled cost of one unit of work, ns: `examples/work_cost.rs` (a cold and a warm cycle
/// from 200 random starts, wall time over the work they count) measured 230–270 ns on the
/// 2-vCPU reference machine of docs/performance.md, rounded up. A faster machine finishes a
/// budget early; on a slower one the real clock's deadline still ends the daemon's cycles.
pub const NS_PER_WORK: f64 = 300.0;
/// Work units per knot of a linearization (the exact Jacobian and its ZOH series).
pub const LINEARIZE_WORK: u64 = 1;
/// Work units per knot of a backward pass (or of the tracking gains).
pub const BACKWARD_WORK: u64 = 1;

/// The budget of one cycle.
#[derive(Debug, Clone, Copy)]
pub enum Budget<'a> {
    /// No bound (the benches and tests of the optimizer itself).
    Unlimited,
    /// Virtual time: at most this much work.
    Work(u64),
    /// The real clock: until `deadline`; `stop` set cancels the cycle.
    Clock {
        /// When the replanning period ends.
        deadline: Instant,
        /// The thread's stop flag.
        stop: &'a AtomicBool,
    },
}

/// What a check of the budget says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Spent {
    /// Go on.
    Within,
    /// The budget is used up: finish with the best trajectory so far.
    Over,
    /// A stop: give up the cycle.
    Cancelled,
}

impl Budget<'_> {
    /// The budget of a virtual-time cycle of `settings` at the control period `ts`.
    pub fn virtual_time(settings: &Settings, ts: f64) -> Budget<'static> {
        Budget::Work(period_work(settings, ts))
    }

    /// Whether `work` units done so far are within the budget.
    pub fn check(&self, work: u64) -> Spent {
        match self {
            Budget::Unlimited => Spent::Within,
            Budget::Work(limit) => {
                if work >= *limit {
                    Spent::Over
                } else {
                    Spent::Within
                }
            }
            Budget::Clock { deadline, stop } => {
                if stop.load(Ordering::Relaxed) {
                    Spent::Cancelled
                } else if Instant::now() >= *deadline {
                    Spent::Over
                } else {
                    Spent::Within
                }
            }
        }
    }
}

/// The replanning period of `settings` at the control period `ts`, s.
pub fn replanning_period_s(settings: &Settings, ts: f64) -> f64 {
    f64::from(settings.every_periods) * ts
}

/// The work that fits one replanning period.
pub fn period_work(settings: &Settings, ts: f64) -> u64 {
    (replanning_period_s(settings, ts) * 1e9 / NS_PER_WORK).floor() as u64
}

/// The knots of the longest plan.
pub fn max_knots(settings: &Settings) -> u64 {
    (settings.max_horizon_s / settings.dt_s).ceil().max(1.0) as u64
}

/// The work between two checks of the budget at most, and after the last: a linearization, a
/// backward pass and one rollout at the longest horizon (the budget is checked before every
/// rollout of a line search too), then the final linearization and tracking gains.
pub fn indivisible_work(settings: &Settings) -> u64 {
    let n = max_knots(settings);
    n * (LINEARIZE_WORK + BACKWARD_WORK + 1) + n * (LINEARIZE_WORK + BACKWARD_WORK)
}

/// Refuses settings whose indivisible work (see the module's doc) cannot fit the replanning
/// period at the control period `ts`; the message names the keys that set both.
pub fn check_fits(settings: &Settings, ts: f64) -> Result<(), String> {
    let need_s = indivisible_work(settings) as f64 * NS_PER_WORK * 1e-9;
    let have_s = replanning_period_s(settings, ts);
    if need_s <= have_s {
        return Ok(());
    }
    Err(format!(
        "one planner iteration over the longest plan (planner.max_horizon_s = {} s at \
         planner.dt_s = {} s: {} knots) takes about {:.1} ms, more than the replanning period \
         (planner.every_periods = {} × {} µs = {:.1} ms); lengthen planner.dt_s, shorten \
         planner.max_horizon_s or raise planner.every_periods",
        settings.max_horizon_s,
        settings.dt_s,
        max_knots(settings),
        need_s * 1e3,
        settings.every_periods,
        ts * 1e6,
        have_s * 1e3
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// HEAVY of issue 23: in-range settings whose cycle took 16–22 s.
    fn heavy() -> Settings {
        Settings {
            dt_s: 0.0005,
            horizon_s: 10.0,
            max_horizon_s: 10.0,
            iterations: 1000,
            every_periods: 1,
            ..Settings::default()
        }
    }

    #[test]
    fn the_defaults_fit_and_heavy_settings_are_refused_naming_the_keys() {
        let ts = 0.0005;
        assert!(check_fits(&Settings::default(), ts).is_ok());
        let e = check_fits(&heavy(), ts).unwrap_err();
        for k in [
            "planner.max_horizon_s",
            "planner.dt_s",
            "planner.every_periods",
        ] {
            assert!(e.contains(k), "{e}");
        }
        // A long enough replanning period makes the same horizon acceptable.
        let slow = Settings {
            every_periods: 2000,
            ..heavy()
        };
        assert!(check_fits(&slow, ts).is_ok());
    }

    #[test]
    fn work_budgets_scale_with_the_replanning_period_and_a_stop_cancels() {
        let s = Settings::default();
        let w = period_work(&s, 0.0005);
        assert_eq!(w, (40.0 * 0.0005 * 1e9 / NS_PER_WORK) as u64);
        let b = Budget::virtual_time(&s, 0.0005);
        assert_eq!(b.check(w - 1), Spent::Within);
        assert_eq!(b.check(w), Spent::Over);
        let stop = AtomicBool::new(false);
        let far = Instant::now() + std::time::Duration::from_secs(60);
        let clock = Budget::Clock {
            deadline: far,
            stop: &stop,
        };
        assert_eq!(clock.check(u64::MAX), Spent::Within);
        stop.store(true, Ordering::Relaxed);
        assert_eq!(clock.check(0), Spent::Cancelled);
        let past = Budget::Clock {
            deadline: Instant::now(),
            stop: &AtomicBool::new(false),
        };
        assert_eq!(past.check(0), Spent::Over);
    }
}
