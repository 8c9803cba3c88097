//! The simulated identification experiment shared by the integration tests and the
//! `accuracy` example: the model of eq. (1) at T_s = 0.5 ms with 4 RK4 substeps and a
//! zero-order-hold input, encoders of 4096 counts per revolution.

#![allow(dead_code)]

use nalgebra::Vector2;
use pendubot_control::excitation::{Excitation, ExcitationConfig};
use pendubot_identify::Recording;
use pendubot_model::{State, TS_PAPER, Theta, integrate};
use std::f64::consts::PI;

pub const COUNTS_PER_REV: f64 = 4096.0;

/// Simulates the plant under `u` (one value per period) from `x0`, and records the angles
/// quantized to `COUNTS_PER_REV`, plus `noise_counts` counts of uniform integer noise
/// (−n..=n) drawn from `noise_seed`.
pub fn simulate(
    theta: &Theta,
    u: &[f64],
    x0: State,
    noise_counts: i64,
    noise_seed: u64,
) -> (Recording, Vec<State>) {
    simulate_with(theta, u, x0, noise_counts, noise_seed, 0.0)
}

/// [`simulate`] with an extra Coulomb friction torque of `coulomb` N·m on joint 1 (a
/// disturbance outside the model of eq. 1).
pub fn simulate_with(
    theta: &Theta,
    u: &[f64],
    x0: State,
    noise_counts: i64,
    noise_seed: u64,
    coulomb: f64,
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
            let d = Vector2::new(-coulomb * x[1].signum(), 0.0);
            x = integrate(theta, &x, uk, d, TS_PAPER, 4);
        }
    }
    (rec, states)
}

pub fn excitation(seed: u64) -> Vec<f64> {
    Excitation::new(&ExcitationConfig::PAPER, seed)
        .unwrap()
        .collect()
}

pub fn rest() -> State {
    State::new(PI, 0.0, 0.0, 0.0)
}

/// θ of the paper with each θ_i multiplied by `1 + pattern[i]`.
pub fn perturbed(pattern: [f64; 7]) -> Theta {
    let mut t = Theta::PAPER.to_array();
    for (t, p) in t.iter_mut().zip(pattern) {
        *t *= 1.0 + p;
    }
    Theta::from_array(t, 9.81)
}

pub fn relative_errors(found: &Theta, truth: &Theta) -> [f64; 7] {
    let (f, t) = (found.to_array(), truth.to_array());
    std::array::from_fn(|i| (f[i] - t[i]) / t[i])
}

/// Perturbations of θ1..θ7 relative to the paper's values.
pub const PATTERNS: [[f64; 7]; 5] = [
    [0.0; 7],
    [0.2, -0.2, 0.2, -0.2, 0.2, -0.2, 0.2],
    [-0.2, 0.2, -0.2, 0.2, -0.2, 0.2, -0.2],
    [0.2, 0.2, 0.2, 0.2, -0.2, -0.2, -0.2],
    [0.15, 0.05, -0.1, 0.2, -0.05, 0.2, -0.2],
];

/// A rig the model of eq. (1) does not describe: Coulomb friction `coulomb` N·m on each joint
/// (smoothed over ±0.01 rad/s, like the simulated board's) and the angles logged `delay`
/// periods late; encoders of `COUNTS_PER_REV`, no other noise.
pub fn simulate_rig(
    theta: &Theta,
    u: &[f64],
    x0: State,
    coulomb: [f64; 2],
    delay: usize,
) -> Recording {
    let q = 2.0 * PI / COUNTS_PER_REV;
    let mut states = Vec::with_capacity(u.len() + 1);
    let mut x = x0;
    states.push(x);
    for &uk in u {
        let h = TS_PAPER / 4.0;
        for _ in 0..4 {
            let d = Vector2::new(
                -coulomb[0] * (x[1] / 0.01).tanh(),
                -coulomb[1] * (x[3] / 0.01).tanh(),
            );
            x = integrate(theta, &x, uk, d, h, 1);
        }
        states.push(x);
    }
    let mut rec = Recording::default();
    for k in 0..=u.len() {
        let seen = states[k.saturating_sub(delay)];
        rec.t.push(k as f64 * TS_PAPER);
        rec.phi1.push((seen[0] / q).round() * q);
        rec.phi2.push((seen[2] / q).round() * q);
        rec.u.push(u.get(k).copied().unwrap_or(0.0));
    }
    rec
}
