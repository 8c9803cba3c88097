//! Robustness of the global result (issue 3): the true plant's θ perturbed by ±5 % with the
//! throws designed on that plant (as a lab records them on its rig), and one encoder count of
//! angle noise. The measured success rates are written down in docs/results.md.

use pendubot_design::configured::redesign_throws;
use pendubot_design::throws::SearchOptions;
use system_tests::{config, monte_carlo, story, upright_stats};

/// Four ±5 % patterns over θ1..θ7.
const PATTERNS: [[f64; 7]; 4] = [
    [1.05, 1.05, 1.05, 1.05, 1.05, 1.05, 1.05],
    [0.95, 0.95, 0.95, 0.95, 0.95, 0.95, 0.95],
    [1.05, 0.95, 1.05, 0.95, 1.05, 0.95, 1.05],
    [0.95, 1.05, 0.95, 1.05, 0.95, 1.05, 0.95],
];

#[test]
fn perturbed_plants_with_throws_designed_on_them() {
    let nominal = pendubot_model::Theta::PAPER.to_array();
    let runs_per_plant = 250;
    let mut total_ok = 0;
    let mut total = 0;
    for (i, pattern) in PATTERNS.iter().enumerate() {
        let overrides: Vec<String> = (0..7)
            .map(|j| format!("sim.plant.theta{}={}", j + 1, nominal[j] * pattern[j]))
            .collect();
        let refs: Vec<&str> = overrides.iter().map(String::as_str).collect();
        let base = config(&refs);
        let opts = SearchOptions {
            eval_starts: 12,
            refine_steps: 15,
            ..SearchOptions::default()
        };
        let (c, throws) = redesign_throws(&base, &opts, 100);
        for t in &throws {
            println!(
                "plant {i}: α_{} lands {}/{} (caught {}), τ = {:.2} s",
                t.kind.name(),
                t.report.landed,
                t.report.n,
                t.report.caught,
                t.tau
            );
        }
        let results = monte_carlo(&c, runs_per_plant, 7000 + i as u64, 30.0);
        let ok = results.iter().filter(|(_, s)| s.upright).count();
        let (p50, p95, max) = upright_stats(&results);
        println!(
            "plant {i} {pattern:?}: {ok}/{runs_per_plant} upright; median {p50:.2} s, p95 {p95:.2} s, max {max:.2} s"
        );
        for (x0, s) in results.iter().filter(|(_, s)| !s.upright).take(2) {
            eprintln!("plant {i} failed from {x0:?}:\n{}", story(s));
        }
        total_ok += ok;
        total += runs_per_plant;
    }
    let rate = total_ok as f64 / total as f64;
    println!(
        "perturbed plants: {total_ok}/{total} upright ({:.1} %)",
        100.0 * rate
    );
    assert!(rate >= 0.98, "only {:.1} % upright", 100.0 * rate);
}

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
