//! `identify_rig` on rigs eq. (1) does not describe: Coulomb friction on both joints and a
//! loop delay, with every θ off the paper's (issue 22, step 2).

mod common;

use common::{excitation, perturbed, relative_errors, rest, simulate_rig};
use pendubot_identify::rig::{RigOptions, identify_rig};
use pendubot_model::TS_PAPER;

/// θ 15 % off in alternating directions.
const OFF: [f64; 7] = [0.15, -0.15, 0.15, -0.15, 0.15, -0.15, 0.15];

#[test]
fn theta_coulomb_and_delay_of_a_rig_with_every_theta_15_percent_off() {
    let truth = perturbed(OFF);
    let u = excitation(7);
    for (coulomb, delay) in [([0.05, 0.03], 8), ([0.0, 0.0], 0), ([0.02, 0.01], 3)] {
        let rec = simulate_rig(&truth, &u, rest(), coulomb, delay);
        let id = identify_rig(&rec, &RigOptions::default()).unwrap();
        let e = relative_errors(&id.theta, &truth);
        println!(
            "coulomb {coulomb:?}, delay {delay}: θ errors % {:?}, ci95 {:?}; coulomb {:?} ± {:?}; delay {:.2} ± {:.2} ms; residual by lag {:?}",
            e.map(|e| (1e3 * e).round() / 10.0),
            id.theta_ci95,
            id.coulomb_nm,
            id.coulomb_ci95_nm,
            1e3 * id.delay_s,
            1e3 * id.delay_ci95_s,
            &id.residual_by_delay[..10.min(id.residual_by_delay.len())]
        );
        for (i, e) in e.iter().enumerate() {
            assert!(e.abs() <= 0.03, "θ{} off by {:.2} %", i + 1, 100.0 * e);
        }
        for (j, (found, c)) in id.coulomb_nm.iter().zip(coulomb).enumerate() {
            assert!(
                (found - c).abs() <= 0.01,
                "Coulomb {}: {found} against {c}",
                j + 1
            );
        }
        let true_delay = delay as f64 * TS_PAPER;
        assert!(
            (id.delay_s - true_delay).abs() <= 1e-3,
            "delay {} s against {true_delay} s",
            id.delay_s
        );
        // The intervals are finite and not vacuous: none is wider than a fifth of the value.
        let t = truth.to_array();
        for (i, (ci, t)) in id.theta_ci95.iter().zip(t).enumerate() {
            assert!(ci.is_finite() && *ci < 0.2 * t, "θ{} ± {ci}", i + 1);
        }
        assert!(id.delay_ci95_s >= 0.5 * TS_PAPER && id.delay_ci95_s < 2e-3);
    }
}
