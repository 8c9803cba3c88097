//! Issue 9: the closed-loop (TVLQR-tracked) throws on plants the design did not see. The
//! controller keeps the repository's design (nominal θ); only the simulated true plant and
//! board change. Each run starts at a seeded random state (angles uniform on the circle,
//! velocities uniform in ±5 rad/s) and counts when the summary says upright (caught at A_u
//! for at least the last second, true V_u ≤ ĉ_u). The measured rates are in docs/results.md.

use pendubot_model::{State, Theta};
use pendubot_runner::grid::{GridOptions, SCALES, grid};
use pendubot_runner::sim::random_state;
use system_tests::rate::{RateCheck, check_rate};
use system_tests::{bench, config, run_cases};

/// Simulated duration of each run, s.
const DURATION_S: f64 = 30.0;

fn random_starts(n: usize, seed: u64) -> Vec<State> {
    let mut rng = fastrand::Rng::with_seed(seed);
    (0..n).map(|_| random_state(&mut rng, 5.0)).collect()
}

#[test]
fn per_parameter_grid_each_theta_scaled_alone() {
    let c = config(&[]);
    let opts = GridOptions {
        thetas: (1..=7).collect(),
        scales: SCALES.to_vec(),
        runs_per_cell: 20,
        duration_s: DURATION_S,
        seed: 909,
    };
    let report = grid(&bench(&c), &opts, &|_| {}).unwrap();
    let table = report.markdown();
    println!(
        "{table}\noverall {}/{} = {:.1} %",
        report.upright,
        report.runs,
        100.0 * report.rate
    );
    let weak: Vec<String> = report
        .cells
        .iter()
        .filter(|c| (c.scale - 1.0).abs() <= 0.1 + 1e-9 && c.rate < 0.95)
        .map(|c| format!("{} × {}: {}/{}", c.parameter, c.scale, c.upright, c.runs))
        .collect();
    for f in report.failures.iter().take(5) {
        eprintln!("failed: {}", f.command);
    }
    assert_eq!(report.runs, 7 * 8 * 20);
    assert!(
        weak.is_empty(),
        "cells within ±10 % below 95 %: {weak:?}\n{table}"
    );
    assert!(
        report.rate >= 0.85,
        "only {:.1} % over all cells\n{table}",
        100.0 * report.rate
    );
}

#[test]
fn joint_mismatch_every_theta_within_five_percent() {
    let c = config(&[]);
    let nominal = c.plant.to_array();
    let mut rng = fastrand::Rng::with_seed(5555);
    let starts = random_starts(1000, 5556);
    let cases: Vec<_> = starts
        .iter()
        .enumerate()
        .map(|(k, x0)| {
            let t: [f64; 7] =
                std::array::from_fn(|i| nominal[i] * (1.0 + 0.05 * (2.0 * rng.f64() - 1.0)));
            let mut board = c.sim.clone();
            board.plant = Theta::from_array(t, c.plant.gravity);
            board.seed = k as u64;
            (board, *x0)
        })
        .collect();
    let outcome = rate_of(&c, &cases);
    println!("joint ±5 % mismatch: {outcome}");
    assert!(outcome.passed, "joint ±5 % mismatch: {outcome}");
}

#[test]
fn unmodelled_coulomb_friction() {
    let c = config(&["sim.coulomb_friction_nm=[0.05, 0.02]"]);
    assert_eq!(c.sim.coulomb_friction_nm, [0.05, 0.02]);
    let starts = random_starts(1000, 7777);
    let cases: Vec<_> = starts
        .iter()
        .enumerate()
        .map(|(k, x0)| {
            let mut board = c.sim.clone();
            board.seed = k as u64;
            (board, *x0)
        })
        .collect();
    let outcome = rate_of(&c, &cases);
    println!("Coulomb 0.05 / 0.02 N·m: {outcome}");
    assert!(outcome.passed, "Coulomb 0.05 / 0.02 N·m: {outcome}");
}

/// "At least 98 % upright" over `cases`, taken in order, as many as the rate check needs
/// (tests/common/rate.rs).
fn rate_of(
    c: &pendubot_config::Config,
    cases: &[(pendubot_daq::sim::SimSettings, State)],
) -> system_tests::rate::RateOutcome {
    check_rate(&RateCheck::at_least(0.98), |range| {
        run_cases(c, &cases[range], DURATION_S)
            .iter()
            .map(|s| s.upright)
            .collect()
    })
}
