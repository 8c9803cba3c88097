//! Shared set-up of the system tests: the repository's configuration, loaded as a user would.

use pendubot_config::{Config, Override, ScheduleRequirement, load};
use pendubot_daq::sim::Pulse;
use pendubot_model::State;
use pendubot_runner::bench::{Bench, GlobalOptions, available_jobs, global, random_run, run_seed};
use pendubot_runner::sim::{SimRun, Summary, simulate};
use std::path::Path;

pub mod rate;

/// The repository's `config/pendubot.toml` with `overrides` applied.
pub fn config(overrides: &[&str]) -> Config {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/pendubot.toml");
    let o: Vec<Override> = overrides
        .iter()
        .map(|s| Override::parse(s).unwrap())
        .collect();
    load(&path, &o, ScheduleRequirement::Required).unwrap()
}

/// A pulse of `torque` N·m on `joint` at `t` for `duration` s.
pub fn pulse(t: f64, joint: u8, torque: f64, duration: f64) -> Pulse {
    Pulse {
        t_start_s: t,
        joint,
        torque_nm: torque,
        duration_s: duration,
    }
}

/// Runs the hybrid controller of `config` on its simulated board.
pub fn run(config: &Config, x0: State, duration_s: f64, pulses: Vec<Pulse>) -> Summary {
    let run = SimRun {
        x0,
        duration_s,
        pulses,
        safety: None,
    };
    simulate(
        config.hybrid_params().unwrap(),
        config.sim.clone(),
        &run,
        |_, _| {},
    )
    .unwrap()
}

/// The sequence of q values the summary went through (consecutive repeats collapsed).
pub fn q_sequence(s: &Summary) -> Vec<i8> {
    let mut out: Vec<i8> = Vec::new();
    for t in &s.transitions {
        if out.last() != Some(&t.q) {
            out.push(t.q);
        }
    }
    out
}

/// A readable account of the run for failure messages.
pub fn story(s: &Summary) -> String {
    s.transitions
        .iter()
        .map(|t| format!("{:.3}s q={} p={} ({})", t.t, t.q, t.p, t.reason))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Runs `n` seeded random starts (angles uniform on the circle, velocities uniform in ±5 rad/s)
/// for `duration_s` each on every core, through the bench engine of `pendubot bench global`
/// (run i has seed `seed·10⁶ + i` for its start and its board's noise).
pub fn monte_carlo(config: &Config, n: usize, seed: u64, duration_s: f64) -> Vec<(State, Summary)> {
    let opts = GlobalOptions {
        runs: n,
        duration_s,
        seed,
    };
    global(&bench(config), &opts, &|_| {})
        .unwrap()
        .results
        .into_iter()
        .map(|r| (pendubot_runner::bench::random_start(r.seed), r.summary))
        .collect()
}

/// The bench engine on `config`'s controller and simulated board, on every core.
pub fn bench(config: &Config) -> Bench {
    Bench {
        params: config.hybrid_params().unwrap(),
        sim: config.sim.clone(),
        jobs: available_jobs(),
        command_prefix: "pendubot sim".into(),
        driver: Default::default(),
    }
}

/// Median, 95th percentile and maximum of the `upright_since_s` of the successful runs.
pub fn upright_stats(results: &[(State, Summary)]) -> (f64, f64, f64) {
    let mut t: Vec<f64> = results
        .iter()
        .filter(|(_, s)| s.upright)
        .filter_map(|(_, s)| s.upright_since_s)
        .collect();
    t.sort_by(f64::total_cmp);
    if t.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.95), t[t.len() - 1])
}

/// Runs each `(board, x0)` case for `duration_s` on every core through the bench engine's
/// `par_map`, with the controller of `config` (its design unchanged: only the simulated plant
/// and board differ per case).
pub fn run_cases(
    config: &Config,
    cases: &[(pendubot_daq::sim::SimSettings, State)],
    duration_s: f64,
) -> Vec<Summary> {
    let params = config.hybrid_params().unwrap();
    pendubot_runner::bench::par_map(cases.len(), available_jobs(), &|_| {}, |i| {
        let (board, x0) = &cases[i];
        let run = SimRun {
            x0: *x0,
            duration_s,
            pulses: Vec::new(),
            safety: None,
        };
        simulate(params.clone(), board.clone(), &run, |_, _| {}).unwrap()
    })
}

/// The cases of `bench global`'s runs `range` with the bench seed `seed` (run i: the start and
/// the board's noise seed [`run_seed`]`(seed, i)`, as `pendubot sim --start random --seed` has
/// them), on `config`'s simulated board: the same runs as [`monte_carlo`], a range at a time.
pub fn global_cases(
    config: &Config,
    seed: u64,
    range: std::ops::Range<usize>,
) -> Vec<(pendubot_daq::sim::SimSettings, State)> {
    range
        .map(|i| {
            let (board, run) = random_run(&config.sim, run_seed(seed, i), 0.0);
            (board, run.x0)
        })
        .collect()
}
