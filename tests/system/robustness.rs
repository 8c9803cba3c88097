//! Robustness of the global result to measurement noise: one encoder count of angle noise on
//! the default design. (Plant mismatch with the design left nominal is in
//! `tests/system/robust_throws.rs`; the wave-1 test that redesigned the throws on each perturbed true
//! plant was removed, since a redesign on the true plant hides exactly what a rig meets.) The
//! measured rates are in docs/results.md.

use system_tests::rate::{RateCheck, check_rate};
use system_tests::{config, global_cases, run_cases, story};

#[test]
fn one_encoder_count_of_angle_noise() {
    let count = std::f64::consts::TAU / 4096.0;
    let c = config(&[&format!("sim.angle_noise_rad={count}")]);
    // The runs of `bench global --seed 4242`, as many as the rate check needs (tests/common/rate.rs).
    let outcome = check_rate(&RateCheck::at_least(0.98), |range| {
        let cases = global_cases(&c, 4242, range);
        let results = run_cases(&c, &cases, 30.0);
        for ((_, x0), s) in cases
            .iter()
            .zip(&results)
            .filter(|(_, s)| !s.upright)
            .take(3)
        {
            eprintln!("failed from {x0:?}:\n{}", story(s));
        }
        results.iter().map(|s| s.upright).collect()
    });
    println!("noise of one count: {outcome}");
    assert!(outcome.passed, "noise of one count: {outcome}");
}
