//! Robustness of the global result to measurement noise: one encoder count of angle noise on
//! the default design. (Plant mismatch with the design left nominal is in
//! `tests/system/robust_throws.rs`; the wave-1 test that redesigned the throws on each perturbed true
//! plant was removed, since a redesign on the true plant hides exactly what a rig meets.) The
//! measured rates are in docs/results.md.

use system_tests::{config, monte_carlo, story, upright_stats};

#[test]
fn one_encoder_count_of_angle_noise() {
    let count = std::f64::consts::TAU / 4096.0;
    let c = config(&[&format!("sim.angle_noise_rad={count}")]);
    let n = 1000;
    let results = monte_carlo(&c, n, 4242, 30.0);
    let ok = results.iter().filter(|(_, s)| s.upright).count();
    let (p50, p95, max) = upright_stats(&results);
    println!(
        "noise of one count: {ok}/{n} upright; median {p50:.2} s, p95 {p95:.2} s, max {max:.2} s"
    );
    for (x0, s) in results.iter().filter(|(_, s)| !s.upright).take(3) {
        eprintln!("failed from {x0:?}:\n{}", story(s));
    }
    assert!(ok as f64 / n as f64 >= 0.98, "only {ok}/{n} upright");
}
