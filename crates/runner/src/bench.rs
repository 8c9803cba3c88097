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

use crate::Period;
use crate::sim::{PlannerDriver, SimOptions, SimRun, Summary, random_state, simulate_with};
use pendubot_control::HybridParams;
use pendubot_daq::DaqError;
use pendubot_daq::sim::SimBoard;
use pendubot_daq::sim::{GaussianPulse, Reset, Script, SimSettings};
use pendubot_log::NoLog;
use pendubot_model::{State, wrap_angle};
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

// ---------------------------------------------------------------------------------------------
// global

/// `bench global`: `runs` random starts of `duration_s` each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GlobalOptions {
    /// Number of runs.
    pub runs: usize,
    /// Simulated duration of each, s.
    pub duration_s: f64,
    /// The bench's seed; run i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
}

/// One random start and how it went.
#[derive(Debug, Clone, PartialEq)]
pub struct GlobalRun {
    /// The run's seed: `pendubot sim --start random --seed SEED` starts from the same state.
    pub seed: u64,
    /// Its summary.
    pub summary: Summary,
}

/// Throws over all runs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThrowTotals {
    /// Jumps into a throw mode.
    pub attempted: u64,
    /// Throws ended by their time-out.
    pub timed_out: u64,
}

/// The report of `bench global` (the keys of the JSON contract in `docs/cli.md`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GlobalReport {
    /// Runs.
    pub runs: usize,
    /// Runs that ended upright.
    pub succeeded: usize,
    /// `succeeded / runs`.
    pub success_rate: f64,
    /// Simulated duration of each run, s.
    pub duration_s: f64,
    /// `upright_since_s` over the successful runs.
    pub upright_since_s: Quantiles,
    /// Throws over all runs.
    pub throws: ThrowTotals,
    /// The runs that did not end upright.
    pub failures: Vec<Failure>,
    /// Every run, in index order (not in the JSON).
    #[serde(skip)]
    pub results: Vec<GlobalRun>,
}

/// The start of run `seed`: what `pendubot sim --start random --seed SEED` uses.
pub fn random_start(seed: u64) -> State {
    random_state(&mut fastrand::Rng::with_seed(seed), 5.0)
}

/// `bench global`.
pub fn global(
    bench: &Bench,
    opts: &GlobalOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<GlobalReport, DaqError> {
    let results = par_map(opts.runs, bench.jobs, done, |i| {
        let seed = run_seed(opts.seed, i);
        let mut settings = bench.sim.clone();
        settings.seed = seed;
        let run = SimRun {
            x0: random_start(seed),
            duration_s: opts.duration_s,
            pulses: Vec::new(),
            safety: None,
        };
        bench
            .simulate(settings, &run, &Script::default(), |_, _| {})
            .map(|summary| GlobalRun { seed, summary })
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    let ok: Vec<&GlobalRun> = results.iter().filter(|r| r.summary.upright).collect();
    let times: Vec<f64> = ok
        .iter()
        .filter_map(|r| r.summary.upright_since_s)
        .collect();
    let failures = results
        .iter()
        .filter(|r| !r.summary.upright)
        .map(|r| Failure {
            seed: r.seed,
            command: command(
                &bench.command_prefix,
                &[
                    "--start".into(),
                    "random".into(),
                    "--seed".into(),
                    r.seed.to_string(),
                    "--duration".into(),
                    format!("{:?}", opts.duration_s),
                ],
            ),
            final_state: r.summary.final_state,
        })
        .collect();
    Ok(GlobalReport {
        runs: opts.runs,
        succeeded: ok.len(),
        success_rate: ok.len() as f64 / opts.runs.max(1) as f64,
        duration_s: opts.duration_s,
        upright_since_s: Quantiles::of(&times),
        throws: ThrowTotals {
            attempted: results
                .iter()
                .map(|r| u64::from(r.summary.throws.attempted))
                .sum(),
            timed_out: results
                .iter()
                .map(|r| u64::from(r.summary.throws.timed_out))
                .sum(),
        },
        failures,
        results,
    })
}

// ---------------------------------------------------------------------------------------------
// robustness

/// Episode length of the robustness criteria, s.
pub const ROBUSTNESS_DURATION_S: f64 = 10.0;
/// Success tolerance on the final state about A_u: |φ1|, |φ2| (wrapped), |φ̇1|, |φ̇2|.
pub const ROBUSTNESS_TOLERANCE: [f64; 4] = [0.35, 1.0, 0.35, 1.0];

/// `bench robustness`. [`RobustnessOptions::standard`] is the benchmark's own grid; smaller
/// grids are for quick checks only (their scores are not comparable).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustnessOptions {
    /// The bench's seed; episode i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
    /// Values per criterion (21).
    pub values: usize,
    /// Runs per σ of the noise criteria (10; a σ passes when more than half succeed).
    pub noise_runs: usize,
    /// Runs of the perturbation criterion (50).
    pub perturbation_runs: usize,
}

impl RobustnessOptions {
    /// The benchmark's grid: 21 values, 10 runs per σ, 50 perturbation runs.
    pub fn standard(seed: u64) -> RobustnessOptions {
        RobustnessOptions {
            seed,
            values: 21,
            noise_runs: 10,
            perturbation_runs: 50,
        }
    }

    /// The number of episodes (for a progress bar).
    pub fn episodes(&self) -> usize {
        9 * self.values
            + 2 * self.values * self.noise_runs
            + 2 * self.values
            + self.perturbation_runs
    }
}

/// `n` evenly spaced values from `a` to `b` inclusive.
pub fn linspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| {
            if n == 1 {
                a
            } else {
                a + (b - a) * i as f64 / (n - 1) as f64
            }
        })
        .collect()
}

/// Whether a final state (angles wrapped) is within [`ROBUSTNESS_TOLERANCE`] of A_u.
pub fn near_upright(x: &[f64; 4]) -> bool {
    (0..4).all(|i| {
        let v = if i % 2 == 0 { wrap_angle(x[i]) } else { x[i] };
        v.abs() < ROBUSTNESS_TOLERANCE[i]
    })
}

/// One value of a criterion and whether it passed.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Case {
    /// `theta1`…`theta7`, `coulomb1`, `coulomb2`, `angle_noise_rad`, `torque_noise_nm`,
    /// `motor_response`, `delay_s`, `perturbation`.
    pub parameter: String,
    /// The scale factor for a θ, N·m for Coulomb friction, σ for noise, k, s of delay, the
    /// run's index for a perturbation.
    pub value: f64,
    /// Whether it passed.
    pub success: bool,
    /// Runs that ended near A_u (for the noise criteria, out of `runs`).
    pub successes: usize,
    /// Runs of this case.
    pub runs: usize,
}

/// A criterion: the fraction of its cases that passed, and the cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CriterionScore {
    /// Passed cases / cases.
    pub score: f64,
    /// Every case, in order.
    pub cases: Vec<Case>,
}

/// The six criteria.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Criteria {
    /// θ1..θ5 scaled in [0.75, 1.25], θ6, θ7 in [0, 2]×, Coulomb friction in [0, 0.2] N·m.
    pub model: CriterionScore,
    /// Angle noise σ in [0, 0.05] rad, 10 runs each.
    pub measurement_noise: CriterionScore,
    /// Torque noise σ in [0, 1.1] N·m, 10 runs each.
    pub torque_noise: CriterionScore,
    /// Motor response k in [0.1, 2.0].
    pub motor_response: CriterionScore,
    /// Delay of the measured angles in [0, 40] ms.
    pub delay: CriterionScore,
    /// 50 runs with three Gaussian torque pulses on joint 1.
    pub perturbation: CriterionScore,
}

/// The report of `bench robustness`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RobustnessReport {
    /// The six criteria.
    pub criteria: Criteria,
    /// The mean of the six scores.
    pub overall: f64,
    /// Episodes run.
    pub episodes: usize,
    /// Every episode that did not end near A_u.
    pub failures: Vec<Failure>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Crit {
    Model,
    MeasurementNoise,
    TorqueNoise,
    MotorResponse,
    Delay,
    Perturbation,
}

/// One robustness episode, fully described.
#[derive(Debug, Clone)]
struct Episode {
    crit: Crit,
    parameter: String,
    value: f64,
    seed: u64,
    settings: SimSettings,
    script: Script,
    /// The `pendubot sim` arguments beyond the prefix.
    args: Vec<String>,
}

/// The three perturbation pulses of run `seed`: each peak 1 + U·0.5 s after the previous one
/// (the first after t = 0), σ ~ U[0.05, 0.1] s, peak ±U[0.5, 5] N·m, on joint 1.
pub fn perturbation_pulses(seed: u64) -> Vec<GaussianPulse> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let mut t = 0.0;
    (0..3)
        .map(|_| {
            t += 1.0 + 0.5 * rng.f64();
            let sigma_s = 0.05 + 0.05 * rng.f64();
            let magnitude = 0.5 + 4.5 * rng.f64();
            let sign = if rng.bool() { 1.0 } else { -1.0 };
            GaussianPulse {
                t_center_s: t,
                joint: 1,
                peak_nm: sign * magnitude,
                sigma_s,
            }
        })
        .collect()
}

fn episodes(bench: &Bench, opts: &RobustnessOptions) -> Vec<Episode> {
    let n = opts.values;
    let mut out = Vec::new();
    let base = &bench.sim;
    let ts = bench.params.ts;
    let mut push = |crit, parameter: &str, value, settings: SimSettings, script, args| {
        out.push(Episode {
            crit,
            parameter: parameter.to_string(),
            value,
            seed: 0,
            settings,
            script,
            args,
        });
    };
    let nominal = base.plant.to_array();
    for i in 0..7 {
        let scales = if i < 5 {
            linspace(0.75, 1.25, n)
        } else {
            linspace(0.0, 2.0, n)
        };
        for s in scales {
            let mut t = nominal;
            t[i] = nominal[i] * s;
            let settings = SimSettings {
                plant: pendubot_model::Theta::from_array(t, base.plant.gravity),
                ..base.clone()
            };
            let args = set(&format!("sim.plant.theta{}", i + 1), format!("{:?}", t[i])).to_vec();
            push(
                Crit::Model,
                &format!("theta{}", i + 1),
                s,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for j in 0..2 {
        for c in linspace(0.0, 0.2, n) {
            let mut cf = base.coulomb_friction_nm;
            cf[j] = c;
            let settings = SimSettings {
                coulomb_friction_nm: cf,
                ..base.clone()
            };
            let args = set(
                "sim.coulomb_friction_nm",
                format!("[{:?},{:?}]", cf[0], cf[1]),
            )
            .to_vec();
            push(
                Crit::Model,
                &format!("coulomb{}", j + 1),
                c,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for sigma in linspace(0.0, 0.05, n) {
        for _ in 0..opts.noise_runs {
            let settings = SimSettings {
                angle_noise_rad: sigma,
                ..base.clone()
            };
            let args = set("sim.angle_noise_rad", format!("{sigma:?}")).to_vec();
            push(
                Crit::MeasurementNoise,
                "angle_noise_rad",
                sigma,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for sigma in linspace(0.0, 1.1, n) {
        for _ in 0..opts.noise_runs {
            let settings = SimSettings {
                torque_noise_nm: sigma,
                ..base.clone()
            };
            let args = set("sim.torque_noise_nm", format!("{sigma:?}")).to_vec();
            push(
                Crit::TorqueNoise,
                "torque_noise_nm",
                sigma,
                settings,
                Script::default(),
                args,
            );
        }
    }
    for k in linspace(0.1, 2.0, n) {
        let settings = SimSettings {
            motor_response: k,
            ..base.clone()
        };
        let args = set("sim.motor_response", format!("{k:?}")).to_vec();
        push(
            Crit::MotorResponse,
            "motor_response",
            k,
            settings,
            Script::default(),
            args,
        );
    }
    for d in linspace(0.0, 0.040, n) {
        let steps = (d / ts).round() as usize;
        let settings = SimSettings {
            delay_steps: steps,
            ..base.clone()
        };
        let args = set("sim.delay_steps", steps).to_vec();
        push(Crit::Delay, "delay_s", d, settings, Script::default(), args);
    }
    for r in 0..opts.perturbation_runs {
        push(
            Crit::Perturbation,
            "perturbation",
            r as f64,
            base.clone(),
            Script::default(),
            Vec::new(),
        );
    }
    // Seeds from the index; the perturbations drawn from the episode's seed.
    for (i, e) in out.iter_mut().enumerate() {
        e.seed = run_seed(opts.seed, i);
        e.settings.seed = e.seed;
        if e.crit == Crit::Perturbation {
            e.script.gaussian_pulses = perturbation_pulses(e.seed);
            for g in &e.script.gaussian_pulses {
                e.args.push("--gauss".into());
                e.args.push(format!(
                    "{:?}:{}:{:?}:{:?}",
                    g.t_center_s, g.joint, g.peak_nm, g.sigma_s
                ));
            }
        }
        e.args.extend([
            "--start".into(),
            "rest".into(),
            "--seed".into(),
            e.seed.to_string(),
            "--duration".into(),
            format!("{ROBUSTNESS_DURATION_S:?}"),
        ]);
    }
    out
}

/// `bench robustness`.
pub fn robustness(
    bench: &Bench,
    opts: &RobustnessOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<RobustnessReport, DaqError> {
    let eps = episodes(bench, opts);
    let x0 = pendubot_model::Equilibrium::Rest.state();
    let ok = par_map(eps.len(), bench.jobs, done, |i| {
        let e = &eps[i];
        let run = SimRun {
            x0,
            duration_s: ROBUSTNESS_DURATION_S,
            pulses: Vec::new(),
            safety: None,
        };
        bench
            .simulate(e.settings.clone(), &run, &e.script, |_, _| {})
            .map(|s| s.final_state)
    })
    .into_iter()
    .collect::<Result<Vec<[f64; 4]>, _>>()?;
    let finals = ok;
    let ok: Vec<bool> = finals.iter().map(near_upright).collect();
    let score = |crit: Crit, grouped: bool| {
        let mut cases: Vec<Case> = Vec::new();
        for (e, &good) in eps.iter().zip(&ok).filter(|(e, _)| e.crit == crit) {
            match cases.last_mut() {
                Some(c) if grouped && c.parameter == e.parameter && c.value == e.value => {
                    c.runs += 1;
                    c.successes += usize::from(good);
                }
                _ => cases.push(Case {
                    parameter: e.parameter.clone(),
                    value: e.value,
                    success: false,
                    successes: usize::from(good),
                    runs: 1,
                }),
            }
        }
        for c in &mut cases {
            c.success = 2 * c.successes > c.runs;
        }
        let passed = cases.iter().filter(|c| c.success).count();
        CriterionScore {
            score: passed as f64 / cases.len().max(1) as f64,
            cases,
        }
    };
    let criteria = Criteria {
        model: score(Crit::Model, false),
        measurement_noise: score(Crit::MeasurementNoise, true),
        torque_noise: score(Crit::TorqueNoise, true),
        motor_response: score(Crit::MotorResponse, false),
        delay: score(Crit::Delay, false),
        perturbation: score(Crit::Perturbation, false),
    };
    let overall = [
        &criteria.model,
        &criteria.measurement_noise,
        &criteria.torque_noise,
        &criteria.motor_response,
        &criteria.delay,
        &criteria.perturbation,
    ]
    .iter()
    .map(|c| c.score)
    .sum::<f64>()
        / 6.0;
    let failures = eps
        .iter()
        .zip(ok.iter().zip(&finals))
        .filter(|(_, (good, _))| !**good)
        .map(|(e, (_, x))| Failure {
            seed: e.seed,
            command: command(&bench.command_prefix, &e.args),
            final_state: *x,
        })
        .collect();
    Ok(RobustnessReport {
        criteria,
        overall,
        episodes: eps.len(),
        failures,
    })
}

// ---------------------------------------------------------------------------------------------
// knockdown

/// `bench knockdown`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KnockdownOptions {
    /// Episodes.
    pub runs: usize,
    /// The bench's seed; episode i uses [`run_seed`]`(seed, i)`.
    pub seed: u64,
    /// Drawn length of link 1, m (the scene's, `pendubot_log::SceneOptions`).
    pub l1_m: f64,
    /// Drawn length of link 2, m.
    pub l2_m: f64,
}

/// Episode length, s.
pub const KNOCKDOWN_DURATION_S: f64 = 60.0;
/// Resets per episode.
pub const KNOCKDOWN_RESETS: usize = 15;
/// Length of a reset, s.
pub const KNOCKDOWN_RESET_S: f64 = 0.2;
/// "Up" while the tip height exceeds this fraction of `l1 + l2`.
pub const KNOCKDOWN_UP_FRACTION: f64 = 0.9;
/// A swing-up (and a recovery) is an entry into "up" that stays up at least this long, s; a
/// spinning arm passing through the line counts as uptime but not as a swing-up.
pub const KNOCKDOWN_HOLD_S: f64 = 0.5;

/// The resets of episode `seed`: at `linspace(3.75, 56.25, 15)` each jittered by U(−1, 1) s,
/// 0.2 s long, toward joint angles U[−π, π).
pub fn knockdown_resets(seed: u64) -> Vec<Reset> {
    let mut rng = fastrand::Rng::with_seed(seed);
    let pi = std::f64::consts::PI;
    linspace(3.75, 56.25, KNOCKDOWN_RESETS)
        .into_iter()
        .map(|t| {
            let t_start_s = t + (2.0 * rng.f64() - 1.0);
            let target = [rng.f64() * 2.0 * pi - pi, rng.f64() * 2.0 * pi - pi];
            Reset {
                t_start_s,
                duration_s: KNOCKDOWN_RESET_S,
                target,
            }
        })
        .collect()
}

/// The tip's height above joint 1, m: `l1 cos φ1 + l2 cos(φ1 + φ2)` (φ1 from upright).
#[inline]
pub fn tip_height(l1: f64, l2: f64, x: &State) -> f64 {
    l1 * x[0].cos() + l2 * (x[0] + x[2]).cos()
}

/// One knock-down episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KnockdownEpisode {
    /// The episode's seed.
    pub seed: u64,
    /// `uptime_s / 60`.
    pub score: f64,
    /// Time the tip spent above the line, s.
    pub uptime_s: f64,
    /// Entries into "up" held at least [`KNOCKDOWN_HOLD_S`].
    pub swingups: usize,
    /// For each reset after which the arm came up before the next one: time from the reset's
    /// end to being up, s.
    pub recovery_s: Vec<f64>,
    /// Resets after which the arm did not come up before the next reset (or the end).
    pub unrecovered: usize,
    /// `pendubot sim …` that runs the episode again.
    pub command: String,
    /// The true plant's final state, angles wrapped.
    pub final_state: [f64; 4],
}

/// The report of `bench knockdown`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct KnockdownReport {
    /// Episodes.
    pub runs: usize,
    /// Mean of the episodes' scores.
    pub score: f64,
    /// Mean uptime per episode, s.
    pub uptime_s: f64,
    /// Swing-ups (entries into "up" held at least 0.5 s) over all episodes.
    pub swingups: usize,
    /// Recovery times over all episodes.
    pub recovery_s: Quantiles,
    /// Resets not recovered from over all episodes.
    pub unrecovered: usize,
    /// The link lengths the "up" line uses, m.
    pub link_lengths_m: [f64; 2],
    /// Every episode.
    pub episodes: Vec<KnockdownEpisode>,
    /// Episodes with a reset not recovered from.
    pub failures: Vec<Failure>,
}

/// One period of a recorded knock-down episode (for the strip plot).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time, s.
    pub t: f64,
    /// True φ1, φ2 (wrapped), rad.
    pub phi: [f64; 2],
    /// Tip height / (l1 + l2).
    pub height: f64,
    /// The supervisor's q.
    pub q: i8,
}

/// Runs one episode; with `trace`, records every `decimate`-th period.
fn knockdown_episode(
    bench: &Bench,
    opts: &KnockdownOptions,
    seed: u64,
    mut trace: Option<(&mut Vec<TracePoint>, u64)>,
) -> Result<KnockdownEpisode, DaqError> {
    let resets = knockdown_resets(seed);
    let script = Script {
        resets: resets.clone(),
        ..Script::default()
    };
    let mut settings = bench.sim.clone();
    settings.seed = seed;
    let run = SimRun {
        x0: pendubot_model::Equilibrium::Rest.state(),
        duration_s: KNOCKDOWN_DURATION_S,
        pulses: Vec::new(),
        safety: None,
    };
    let ts = bench.params.ts;
    let line = KNOCKDOWN_UP_FRACTION * (opts.l1_m + opts.l2_m);
    let mut up_periods = 0u64;
    let mut up_since: Option<f64> = None;
    let mut up_entries: Vec<f64> = Vec::new();
    let summary = bench.simulate(settings, &run, &script, |p, board| {
        // The true state sampled at the start of period k, t = k T_s.
        let x = board.true_state();
        let h = tip_height(opts.l1_m, opts.l2_m, &x);
        let up = h > line;
        let t = p.k as f64 * ts;
        if up {
            up_periods += 1;
            if up_since.is_none() {
                up_since = Some(t);
            }
        } else if let Some(t0) = up_since.take()
            && t - t0 >= KNOCKDOWN_HOLD_S
        {
            up_entries.push(t0);
        }
        if let Some((points, every)) = trace.as_mut()
            && p.k % *every == 0
        {
            points.push(TracePoint {
                t,
                phi: [wrap_angle(x[0]), wrap_angle(x[2])],
                height: h / (opts.l1_m + opts.l2_m),
                q: p.out.mode.q.value(),
            });
        }
    })?;
    if let Some(t0) = up_since
        && KNOCKDOWN_DURATION_S - t0 >= KNOCKDOWN_HOLD_S
    {
        up_entries.push(t0);
    }
    let mut recovery_s = Vec::new();
    let mut unrecovered = 0;
    for (k, r) in resets.iter().enumerate() {
        let end = r.t_start_s + r.duration_s;
        let next = resets
            .get(k + 1)
            .map_or(KNOCKDOWN_DURATION_S, |n| n.t_start_s);
        match up_entries.iter().find(|&&t| t >= end && t < next) {
            Some(t) => recovery_s.push(t - end),
            None => unrecovered += 1,
        }
    }
    let uptime_s = up_periods as f64 * ts;
    let mut args = vec![
        "--start".to_string(),
        "rest".into(),
        "--seed".into(),
        seed.to_string(),
        "--duration".into(),
        format!("{KNOCKDOWN_DURATION_S:?}"),
    ];
    for r in &resets {
        args.push("--reset".into());
        args.push(format!(
            "{:?}:{:?}:{:?}:{:?}",
            r.t_start_s, r.duration_s, r.target[0], r.target[1]
        ));
    }
    Ok(KnockdownEpisode {
        seed,
        score: uptime_s / KNOCKDOWN_DURATION_S,
        uptime_s,
        swingups: up_entries.len(),
        recovery_s,
        unrecovered,
        command: command(&bench.command_prefix, &args),
        final_state: summary.final_state,
    })
}

/// `bench knockdown`.
pub fn knockdown(
    bench: &Bench,
    opts: &KnockdownOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<KnockdownReport, DaqError> {
    let episodes = par_map(opts.runs, bench.jobs, done, |i| {
        knockdown_episode(bench, opts, run_seed(opts.seed, i), None)
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    let n = episodes.len().max(1) as f64;
    let recoveries: Vec<f64> = episodes
        .iter()
        .flat_map(|e| e.recovery_s.iter().copied())
        .collect();
    let failures = episodes
        .iter()
        .filter(|e| e.unrecovered > 0)
        .map(|e| Failure {
            seed: e.seed,
            command: e.command.clone(),
            final_state: e.final_state,
        })
        .collect();
    Ok(KnockdownReport {
        runs: opts.runs,
        score: episodes.iter().map(|e| e.score).sum::<f64>() / n,
        uptime_s: episodes.iter().map(|e| e.uptime_s).sum::<f64>() / n,
        swingups: episodes.iter().map(|e| e.swingups).sum(),
        recovery_s: Quantiles::of(&recoveries),
        unrecovered: episodes.iter().map(|e| e.unrecovered).sum(),
        link_lengths_m: [opts.l1_m, opts.l2_m],
        episodes,
        failures,
    })
}

/// Episode `seed` again, recording every `decimate`-th period (the strip plot).
pub fn knockdown_trace(
    bench: &Bench,
    opts: &KnockdownOptions,
    seed: u64,
    decimate: u64,
) -> Result<(KnockdownEpisode, Vec<Reset>, Vec<TracePoint>), DaqError> {
    let mut points = Vec::new();
    let e = knockdown_episode(bench, opts, seed, Some((&mut points, decimate.max(1))))?;
    Ok((e, knockdown_resets(seed), points))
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
