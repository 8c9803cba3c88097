//! `bench global`: random starts (angles uniform on the circle, velocities uniform in
//! ±5 rad/s), each judged by the summary's `upright`.

use super::{Bench, Failure, Quantiles, command, par_map, run_seed};
use crate::sim::{SimRun, Summary, random_state};
use pendubot_daq::DaqError;
use pendubot_daq::sim::{Script, SimSettings};
use pendubot_model::State;
use serde::Serialize;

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
    /// Runs whose true final state is within the double-pendulum benchmark's tolerance of A_u
    /// ([`super::ROBUSTNESS_TOLERANCE`]: 0.35 rad, 1 rad/s). Stricter than `succeeded` (κ_u in
    /// force for a second and `V_u ≤ ĉ_u`), which a slow creep away from A_u can still meet.
    pub ended_near_upright: usize,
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

/// Run `seed` of a bench on the simulated board `sim`: the board with that noise seed and the
/// run from [`random_start`]`(seed)` for `duration_s`, as `pendubot sim --start random --seed
/// SEED` has them.
pub fn random_run(sim: &SimSettings, seed: u64, duration_s: f64) -> (SimSettings, SimRun) {
    let mut settings = sim.clone();
    settings.seed = seed;
    let run = SimRun {
        x0: random_start(seed),
        duration_s,
        pulses: Vec::new(),
        safety: None,
    };
    (settings, run)
}

/// The failure of random run `seed`: the `pendubot sim --start random` command that
/// reproduces it and the state it ended in.
pub fn random_failure(bench: &Bench, seed: u64, duration_s: f64, final_state: [f64; 4]) -> Failure {
    Failure {
        seed,
        command: command(
            &bench.command_prefix,
            &[
                "--start".into(),
                "random".into(),
                "--seed".into(),
                seed.to_string(),
                "--duration".into(),
                format!("{duration_s:?}"),
            ],
        ),
        final_state,
    }
}

/// `bench global`.
pub fn global(
    bench: &Bench,
    opts: &GlobalOptions,
    done: &(dyn Fn(usize) + Sync),
) -> Result<GlobalReport, DaqError> {
    let results = par_map(opts.runs, bench.jobs, done, |i| {
        let seed = run_seed(opts.seed, i);
        let (settings, run) = random_run(&bench.sim, seed, opts.duration_s);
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
        .map(|r| random_failure(bench, r.seed, opts.duration_s, r.summary.final_state))
        .collect();
    Ok(GlobalReport {
        runs: opts.runs,
        succeeded: ok.len(),
        success_rate: ok.len() as f64 / opts.runs.max(1) as f64,
        ended_near_upright: results
            .iter()
            .filter(|r| super::near_upright(&r.summary.final_state))
            .count(),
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
