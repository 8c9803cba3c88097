//! The bench engine: many virtual-time runs of the configured controller on the simulated
//! board, spread over threads, with results that depend only on the seed (each run's seed is
//! derived from its index, never from the thread that ran it). `pendubot bench` and the system
//! tests in `tests/` both run through here. Three benches:
//!
//! * [`global`]: random starts (angles uniform on the circle, velocities uniform in ±5 rad/s);
//! * [`robustness`]: the criteria of the public double-pendulum robustness benchmark (model
//!   mismatch, measurement noise, torque noise, motor response, delay, perturbations), each
//!   episode from rest for 10 s, judged on its final state;
//! * [`knockdown`]: 60 s episodes in which scripted resets knock the arm to random angles.
//!
//! Every run that fails carries the `pendubot sim …` arguments that reproduce it
//! ([`Failure::command`]); the caller gives the prefix (`pendubot sim --config … --set …`).
//! The controller always keeps its nominal design: only the true plant and board change.
//!
//! Not real-time code: it allocates and spawns threads freely.

mod dfki_v2;
mod global_runs;
mod knockdown_episodes;
mod limit_bound;
mod robustness_criteria;

pub use dfki_v2::*;
pub use global_runs::*;
pub use knockdown_episodes::*;
pub use limit_bound::*;
pub use robustness_criteria::*;

use crate::Period;
use crate::sim::{PlannerDriver, SimOptions, SimRun, Summary, simulate_with};
use pendubot_control::HybridParams;
use pendubot_daq::DaqError;
use pendubot_daq::sim::SimBoard;
use pendubot_daq::sim::{Script, SimSettings};
use pendubot_log::NoLog;
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};

/// What every bench needs: the controller, the simulated board, the threads and how to spell
/// a reproducing command.
#[derive(Debug, Clone)]
pub struct Bench {
    /// The controller's parameters (its nominal design).
    pub params: HybridParams,
    /// The simulated board as configured (its true plant and effects).
    pub sim: SimSettings,
    /// Worker threads (at least 1).
    pub jobs: usize,
    /// The start of every reproducing command, e.g. `pendubot sim --config c.toml --set a=1`.
    pub command_prefix: String,
    /// The planner driver of every run: the virtual one, or the daemon's thread in lockstep
    /// with the virtual clock (the check that the daemon's path has the same statistics).
    pub driver: PlannerDriver,
}

impl Bench {
    /// One simulated run of this bench's controller on `settings`, through the one runtime.
    pub fn simulate(
        &self,
        settings: SimSettings,
        run: &SimRun,
        script: &Script,
        on_period: impl FnMut(&Period, &SimBoard),
    ) -> Result<Summary, DaqError> {
        let opts = SimOptions {
            driver: self.driver,
            realtime: false,
        };
        simulate_with(
            self.params.clone(),
            settings,
            run,
            script,
            opts,
            NoLog,
            on_period,
        )
    }
}

/// A run that failed, and the command that runs it again.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failure {
    /// The run's seed (the board's noise and, for random starts, the start).
    pub seed: u64,
    /// `pendubot sim …` that reproduces the run.
    pub command: String,
    /// The true plant's final state, angles wrapped (what `pendubot sim --summary` reports as
    /// `final_state` for the command).
    pub final_state: [f64; 4],
}

/// Median, 95th and 99th percentile and maximum (nearest rank); `None` without samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quantiles {
    /// 50th percentile.
    pub median: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// 99th percentile.
    pub p99: Option<f64>,
    /// The largest.
    pub max: Option<f64>,
}

impl Quantiles {
    /// Of `values` (any order; NaNs sort last).
    pub fn of(values: &[f64]) -> Quantiles {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| (!v.is_empty()).then(|| v[((v.len() - 1) as f64 * p).round() as usize]);
        Quantiles {
            median: q(0.5),
            p95: q(0.95),
            p99: q(0.99),
            max: v.last().copied(),
        }
    }
}

/// The seed of run `index` of a bench seeded with `seed`: `seed · 10⁶ + index` (wrapping), so
/// a run's seed is readable from the bench's and independent of the thread that runs it.
pub fn run_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_mul(1_000_000).wrapping_add(index as u64)
}

/// The available cores (at least 1): the default of `--jobs`.
pub fn available_jobs() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
}

/// `f(0), …, f(n − 1)` on `jobs` threads, in index order; `done` is called with the count of
/// finished items after each one (for a progress bar). Items are handed out one at a time, so
/// the threads stay busy however uneven the items are; a panic in `f` is raised again in the
/// caller. The one parallel map of the workspace (the benches, the design searches and trials).
pub fn par_map<T: Send>(
    n: usize,
    jobs: usize,
    done: &(dyn Fn(usize) + Sync),
    f: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let threads = jobs.clamp(1, n.max(1));
    if threads == 1 {
        // No thread to spawn: the caller's own (nested maps stay cheap).
        return (0..n)
            .map(|i| {
                let t = f(i);
                done(i + 1);
                t
            })
            .collect();
    }
    let next = AtomicUsize::new(0);
    let finished = AtomicUsize::new(0);
    let mut parts: Vec<(usize, T)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut out = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break out;
                        }
                        out.push((i, f(i)));
                        done(finished.fetch_add(1, Ordering::Relaxed) + 1);
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| match h.join() {
                Ok(v) => v,
                Err(e) => std::panic::resume_unwind(e),
            })
            .collect()
    });
    parts.sort_by_key(|(i, _)| *i);
    parts.into_iter().map(|(_, t)| t).collect()
}

/// `s` as one POSIX shell word: as it is when it holds only characters no shell splits or
/// expands, else in single quotes (a `'` inside written `'\''`). For the reproducing commands
/// the benches print and the invocation they record.
pub fn shell_quote(s: &str) -> String {
    if !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.=/:,+".contains(c))
    {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// `pendubot sim` arguments as one string: the prefix, then each argument quoted if needed.
fn command(prefix: &str, args: &[String]) -> String {
    let mut c = prefix.to_string();
    for a in args {
        let _ = write!(c, " {}", shell_quote(a));
    }
    c
}

/// `--set KEY=VALUE` as two arguments.
fn set(key: &str, value: impl std::fmt::Display) -> [String; 2] {
    ["--set".into(), format!("{key}={value}")]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn par_map_keeps_the_order_whatever_the_threads() {
        let f = |i: usize| (i * 7919) % 101;
        let one = par_map(50, 1, &|_| {}, f);
        for jobs in [2, 3, 8, 100] {
            assert_eq!(par_map(50, jobs, &|_| {}, f), one);
        }
        assert_eq!(one.len(), 50);
        assert!(par_map(0, 4, &|_| {}, f).is_empty());
        let count = AtomicUsize::new(0);
        par_map(
            17,
            3,
            &|_| {
                count.fetch_add(1, Ordering::Relaxed);
            },
            f,
        );
        assert_eq!(count.load(Ordering::Relaxed), 17);
        let last = AtomicUsize::new(0);
        par_map(9, 1, &|k| last.store(k, Ordering::Relaxed), f);
        assert_eq!(last.load(Ordering::Relaxed), 9);
    }

    #[test]
    fn par_map_raises_a_panic_of_an_item_in_the_caller() {
        for jobs in [1, 4] {
            let r = std::panic::catch_unwind(|| {
                par_map(20, jobs, &|_| {}, |i| {
                    assert!(i != 13, "item 13 fails");
                    i
                })
            });
            assert!(r.is_err(), "jobs = {jobs}");
        }
    }

    #[test]
    fn quantiles_by_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).rev().collect();
        let q = Quantiles::of(&v);
        assert_eq!(q.median, Some(51.0));
        assert_eq!(q.p95, Some(95.0));
        assert_eq!(q.p99, Some(99.0));
        assert_eq!(q.max, Some(100.0));
        assert_eq!(Quantiles::of(&[]).median, None);
    }

    #[test]
    fn the_criteria_have_the_published_grids() {
        assert_eq!(linspace(0.75, 1.25, 21)[10], 1.0);
        assert_eq!(linspace(0.0, 0.04, 21)[20], 0.04);
        let p = perturbation_pulses(3);
        assert_eq!(p.len(), 3);
        let mut prev = 0.0;
        for g in &p {
            let gap = g.t_center_s - prev;
            assert!((1.0..=1.5).contains(&gap), "{gap}");
            assert!((0.05..=0.1).contains(&g.sigma_s));
            assert!((0.5..=5.0).contains(&g.peak_nm.abs()) && g.joint == 1);
            prev = g.t_center_s;
        }
        let r = knockdown_resets(5);
        assert_eq!(r.len(), 15);
        for (k, (reset, t)) in r.iter().zip(linspace(3.75, 56.25, 15)).enumerate() {
            assert!((reset.t_start_s - t).abs() <= 1.0, "{k}");
            assert!(
                reset
                    .target
                    .iter()
                    .all(|a| (-std::f64::consts::PI..std::f64::consts::PI).contains(a))
            );
        }
        assert!(near_upright(&[0.3, -0.9, -0.3, 0.9]));
        assert!(near_upright(&[std::f64::consts::TAU + 0.1, 0.0, 0.0, 0.0]));
        assert!(!near_upright(&[0.36, 0.0, 0.0, 0.0]));
        assert!(!near_upright(&[0.0, 0.0, 0.0, -1.01]));
    }

    #[test]
    fn commands_quote_what_the_shell_would_split() {
        let c = command(
            "pendubot sim",
            &[
                "--set".into(),
                "sim.coulomb_friction_nm=[0.1,0.0]".into(),
                "--seed".into(),
                "7".into(),
            ],
        );
        assert_eq!(
            c,
            "pendubot sim --set 'sim.coulomb_friction_nm=[0.1,0.0]' --seed 7"
        );
        assert_eq!(shell_quote("it's"), r"'it'\''s'");
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("$HOME"), "'$HOME'");
        assert_eq!(shell_quote(""), "''");
        assert_eq!(shell_quote("config/rig.toml"), "config/rig.toml");
    }
}
