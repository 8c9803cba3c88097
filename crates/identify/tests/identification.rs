//! Integration tests of `pendubot-identify`: a simulated identification experiment (the
//! model of eq. 1 at T_s = 0.5 ms, 4 RK4 substeps, zero-order-hold input, 4096-count
//! encoders) identified from angles and u only, and the error classes.

use nalgebra::Vector2;
use pendubot_identify::{
    Excitation, ExcitationConfig, IdentifyError, IdentifyOptions, Recording, Velocities, identify,
};
use pendubot_model::{State, TS_PAPER, Theta, integrate};
use std::f64::consts::PI;

const COUNTS_PER_REV: f64 = 4096.0;

/// Simulates the plant under `u` (one value per period) from `x0`, and records the angles
/// quantized to `COUNTS_PER_REV`, plus `noise_counts` counts of uniform integer noise
/// (−n..=n) drawn from `noise_seed`.
fn simulate(
    theta: &Theta,
    u: &[f64],
    x0: State,
    noise_counts: i64,
    noise_seed: u64,
) -> (Recording, Vec<State>) {
    let q = 2.0 * PI / COUNTS_PER_REV;
    let mut s = noise_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut noise = || {
        if noise_counts == 0 {
            return 0.0;
        }
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        let span = (2 * noise_counts + 1) as u64;
        ((s % span) as i64 - noise_counts) as f64
    };
    let mut rec = Recording::default();
    let mut states = Vec::with_capacity(u.len() + 1);
    let mut x = x0;
    for k in 0..=u.len() {
        rec.t.push(k as f64 * TS_PAPER);
        rec.phi1.push(((x[0] / q).round() + noise()) * q);
        rec.phi2.push(((x[2] / q).round() + noise()) * q);
        rec.u.push(u.get(k).copied().unwrap_or(0.0));
        states.push(x);
        if let Some(&uk) = u.get(k) {
            x = integrate(theta, &x, uk, Vector2::zeros(), TS_PAPER, 4);
        }
    }
    (rec, states)
}

fn excitation(seed: u64) -> Vec<f64> {
    Excitation::new(&ExcitationConfig::PAPER, seed)
        .unwrap()
        .collect()
}

fn rest() -> State {
    State::new(PI, 0.0, 0.0, 0.0)
}

/// θ of the paper with each θ_i multiplied by `1 + pattern[i]`.
fn perturbed(pattern: [f64; 7]) -> Theta {
    let mut t = Theta::PAPER.to_array();
    for (t, p) in t.iter_mut().zip(pattern) {
        *t *= 1.0 + p;
    }
    Theta::from_array(t, 9.81)
}

fn relative_errors(found: &Theta, truth: &Theta) -> [f64; 7] {
    let (f, t) = (found.to_array(), truth.to_array());
    std::array::from_fn(|i| (f[i] - t[i]) / t[i])
}

fn assert_accurate(errors: &[f64; 7], what: &str) {
    for (i, e) in errors.iter().enumerate() {
        let tol = if i < 5 { 0.02 } else { 0.10 };
        assert!(
            e.abs() <= tol,
            "{what}: θ{} off by {:+.3} % (tolerance {} %)",
            i + 1,
            100.0 * e,
            100.0 * tol
        );
    }
}

fn show(what: &str, e: &[f64; 7]) {
    let pct: Vec<String> = e.iter().map(|e| format!("{:+.3}", 100.0 * e)).collect();
    println!("{what}: relative errors % θ1..θ7 = [{}]", pct.join(", "));
}

const PATTERNS: [[f64; 7]; 4] = [
    [0.0; 7],
    [0.2, -0.2, 0.2, -0.2, 0.2, -0.2, 0.2],
    [-0.2, 0.2, -0.2, 0.2, -0.2, 0.2, -0.2],
    [0.15, 0.05, -0.1, 0.2, -0.05, 0.2, -0.2],
];

#[test]
fn identifies_perturbed_plants_from_quantized_angles() {
    for (p, pattern) in PATTERNS.iter().enumerate() {
        let truth = perturbed(*pattern);
        let (rec, _) = simulate(&truth, &excitation(11 + p as u64), rest(), 0, 0);
        let id = identify(&rec, &IdentifyOptions::default()).unwrap();
        let e = relative_errors(&id.theta, &truth);
        show(&format!("pattern {p}"), &e);
        println!(
            "  rows {}, cond {:.1}, rel. residual {:.2e}, R² {:.6}",
            id.rows, id.fit.condition_number, id.fit.relative_residual, id.fit.r_squared
        );
        assert_accurate(&e, &format!("pattern {p}"));
        assert!(id.fit.r_squared > 0.99);
        assert!(id.fit.at_bound.iter().all(|b| !b));
    }
}
