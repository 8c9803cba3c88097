//! The global test of issue 3: seeded random initial states on the simulated board with encoder
//! quantization and the torque limit on; every run must be upright within 30 s.

use system_tests::{config, monte_carlo, story, upright_stats};

#[test]
fn every_random_start_is_upright_within_30_s() {
    let c = config(&[]);
    assert!(c.sim.encoder_counts_per_rev > 0 && c.sim.torque_limit_nm.is_finite());
    let n = 1000;
    let results = monte_carlo(&c, n, 20261213, 30.0);
    assert_eq!(results.len(), n);
    let failures: Vec<_> = results.iter().filter(|(_, s)| !s.upright).collect();
    let (p50, p95, max) = upright_stats(&results);
    let throws: u32 = results.iter().map(|(_, s)| s.throws.attempted).sum();
    let timeouts: u32 = results.iter().map(|(_, s)| s.throws.timed_out).sum();
    println!(
        "global: {}/{n} upright; upright_since_s median {p50:.2}, p95 {p95:.2}, max {max:.2}; throws {throws}, timed out {timeouts}",
        n - failures.len()
    );
    for (x0, s) in failures.iter().take(5) {
        eprintln!("FAILED from {x0:?}:\n{}", story(s));
    }
    assert!(
        failures.is_empty(),
        "{} of {n} runs did not end upright",
        failures.len()
    );
    assert!(max <= 29.0, "the slowest run was upright only from {max} s");
}
