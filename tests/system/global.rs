//! The global test of issues 3 and 14: seeded random initial states on the simulated board with
//! encoder quantization and the torque limit on; every run must be upright within 30 s, with
//! the planner on (the default; fast) and off (the paper's path alone, which stays the safety
//! net that makes the controller global).

use system_tests::{config, monte_carlo, story, upright_stats};

/// Runs 1000 random starts on `overrides`; asserts all are upright and returns the median and
/// 95th percentile of `upright_since_s`.
fn global(overrides: &[&str], label: &str) -> (f64, f64) {
    let c = config(overrides);
    assert!(c.sim.encoder_counts_per_rev > 0 && c.sim.torque_limit_nm.is_finite());
    let n = 1000;
    let results = monte_carlo(&c, n, 20261213, 30.0);
    assert_eq!(results.len(), n);
    let failures: Vec<_> = results.iter().filter(|(_, s)| !s.upright).collect();
    let (p50, p95, max) = upright_stats(&results);
    let throws: u32 = results.iter().map(|(_, s)| s.throws.attempted).sum();
    let timeouts: u32 = results.iter().map(|(_, s)| s.throws.timed_out).sum();
    println!(
        "global ({label}): {}/{n} upright; upright_since_s median {p50:.2}, p95 {p95:.2}, max {max:.2}; throws {throws}, timed out {timeouts}",
        n - failures.len()
    );
    for (x0, s) in failures.iter().take(5) {
        eprintln!("FAILED from {x0:?}:\n{}", story(s));
    }
    assert!(
        failures.is_empty(),
        "{label}: {} of {n} runs did not end upright",
        failures.len()
    );
    assert!(max <= 29.0, "the slowest run was upright only from {max} s");
    (p50, p95)
}

#[test]
fn every_random_start_is_upright_fast_with_the_planner() {
    let (p50, p95) = global(&[], "planner on");
    // Issue 14: median ≤ 1.5 s, p95 ≤ 3 s (simulated time, not a wall-clock figure).
    assert!(p50 <= 1.5, "median upright_since_s {p50:.2} s");
    assert!(p95 <= 3.0, "p95 upright_since_s {p95:.2} s");
}

#[test]
fn every_random_start_is_upright_on_the_papers_path_alone() {
    global(&["planner.enabled=false"], "planner off");
}
