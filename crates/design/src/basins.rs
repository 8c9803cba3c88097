//! Basin estimates for κ_u and κ_r (section III-B). Two questions are asked of the simulated
//! plant with the board's torque limit, from states sampled on a level set `V(x) = L`:
//!
//! * ĉ: the largest L from which every sample converges to the node under the saturated
//!   stabilizer (the paper's "sublevel set contained in the basin of attraction"; it found
//!   ĉ_u = 15000 and ĉ_r = 1000 by trial and error on its rig);
//! * c: for the configured ĉ, the largest L from which every sample converges *without V ever
//!   exceeding ĉ* — the catch level at which the supervisor's hysteresis (catch below c, leave
//!   above ĉ) never abandons a catch that would have succeeded.

use pendubot_control::Stabilizer;
use pendubot_model::{State, Theta};
use pendubot_runner::stepper::Stepper;
use std::ops::ControlFlow;

/// How a basin is estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasinOptions {
    /// Boundary states sampled per level.
    pub samples: usize,
    /// Simulated time each sample gets to converge, s.
    pub horizon_s: f64,
    /// A sample has converged when `V` falls below this fraction of its start.
    pub converged_fraction: f64,
    /// A sample fails if `V` ever exceeds its start times this factor. With the supervisor's
    /// hysteresis a catch at `c = 0.95 ĉ` is abandoned at `ĉ`, so the default is 1/0.95.
    pub max_growth: f64,
    /// Seed.
    pub seed: u64,
}

impl Default for BasinOptions {
    fn default() -> Self {
        BasinOptions {
            samples: 100,
            horizon_s: 6.0,
            converged_fraction: 1e-3,
            max_growth: 1.0 / 0.95,
            seed: 3,
        }
    }
}

/// The setting of the question.
#[derive(Debug, Clone)]
pub struct BasinSetup {
    /// The stabilizer (its P defines V).
    pub kappa: Stabilizer,
    /// The plant it runs on.
    pub plant: Theta,
    /// `T_s`, s.
    pub ts: f64,
    /// The torque limit, N·m.
    pub torque_limit_nm: f64,
    /// RK4 steps per period.
    pub substeps: u32,
}

/// A state on `V(x) = level` in a uniformly random direction (in the metric of P).
pub fn boundary_sample(kappa: &Stabilizer, level: f64, rng: &mut fastrand::Rng) -> State {
    // Gaussian direction in coordinates z = Lᵀ δ (P = L Lᵀ), so V = |z|².
    let mut g = || {
        let u1 = 1.0 - rng.f64();
        let u2 = rng.f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    };
    let d = State::new(g(), g(), g(), g());
    let v1 = d.dot(&(kappa.p * d));
    kappa.at.state() + d * (level / v1).sqrt()
}

/// Whether the saturated stabilizer brings `x0` to its node within the horizon.
pub fn converges(setup: &BasinSetup, x0: &State, opts: &BasinOptions) -> bool {
    let v0 = setup.kappa.v(x0);
    let stepper = Stepper {
        plant: setup.plant,
        ts: setup.ts,
        substeps: setup.substeps,
        torque_limit_nm: setup.torque_limit_nm,
    };
    let periods = (opts.horizon_s / setup.ts).round() as usize;
    let (verdict, _) = stepper.run(
        x0,
        periods,
        |_, _, x| setup.kappa.u(x),
        |_, _, x, _| {
            let v = setup.kappa.v(x);
            if !v.is_finite() || v > opts.max_growth * v0 {
                ControlFlow::Break(false)
            } else if v < opts.converged_fraction * v0 {
                ControlFlow::Break(true)
            } else {
                ControlFlow::Continue(())
            }
        },
    );
    verdict.unwrap_or(false)
}

/// The fraction of boundary samples at `level` that converge.
pub fn success_rate(setup: &BasinSetup, level: f64, opts: &BasinOptions) -> f64 {
    let mut rng = fastrand::Rng::with_seed(opts.seed);
    let ok = (0..opts.samples)
        .filter(|_| converges(setup, &boundary_sample(&setup.kappa, level, &mut rng), opts))
        .count();
    ok as f64 / opts.samples.max(1) as f64
}

/// The result of a basin estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct BasinEstimate {
    /// The largest level found at which every sample converged.
    pub c_hat: f64,
    /// `(level, success rate)` for each level tried, in order.
    pub tried: Vec<(f64, f64)>,
}

/// Bisects (on a log scale) for the largest level at which every boundary sample converges,
/// between `lo` (assumed to pass) and `hi`.
pub fn estimate(
    setup: &BasinSetup,
    lo: f64,
    hi: f64,
    iterations: usize,
    opts: &BasinOptions,
    mut progress: impl FnMut(usize, usize),
) -> BasinEstimate {
    let mut tried = Vec::new();
    let (mut lo, mut hi) = (lo, hi);
    let r_hi = success_rate(setup, hi, opts);
    tried.push((hi, r_hi));
    if r_hi >= 1.0 {
        return BasinEstimate { c_hat: hi, tried };
    }
    for i in 0..iterations {
        progress(i, iterations);
        let mid = (lo * hi).sqrt();
        let r = success_rate(setup, mid, opts);
        tried.push((mid, r));
        if r >= 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    progress(iterations, iterations);
    BasinEstimate { c_hat: lo, tried }
}

/// A picture of the basin: the states `node + (δφ1, 0, δφ2, 0)` on an `n × n` grid with
/// `|δφ1| ≤ half_width[0]`, `|δφ2| ≤ half_width[1]` (the velocities zero: a slice of the
/// four-dimensional basin), and whether each [`converges`] (the node itself does); row by row, δφ2 from
/// `−half_width[1]` up, δφ1 from `−half_width[0]` across.
pub fn position_slice(
    setup: &BasinSetup,
    half_width: [f64; 2],
    n: usize,
    opts: &BasinOptions,
) -> Vec<bool> {
    let node = setup.kappa.at.state();
    let at = |i: usize, h: f64| {
        if n > 1 {
            -h + 2.0 * h * i as f64 / (n - 1) as f64
        } else {
            0.0
        }
    };
    (0..n * n)
        .map(|k| {
            let d = State::new(at(k % n, half_width[0]), 0.0, at(k / n, half_width[1]), 0.0);
            // The node itself (V = 0) is where it converges to.
            d == State::zeros() || converges(setup, &(node + d), opts)
        })
        .collect()
}

/// The half-widths in φ1 and φ2 of the ellipse `V = level` in the slice of [`position_slice`]
/// (velocities zero): `√(level · (P_pp⁻¹)_ii)` with `P_pp` the angles' 2 × 2 block of P.
pub fn slice_extent(kappa: &Stabilizer, level: f64) -> [f64; 2] {
    let p = &kappa.p;
    let (a, b, d) = (p[(0, 0)], p[(0, 2)], p[(2, 2)]);
    let det = a * d - b * b;
    [(level * d / det).sqrt(), (level * a / det).sqrt()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lqr::{LqrWeights, design};
    use pendubot_model::Equilibrium;

    fn setup(at: Equilibrium, limit: f64) -> BasinSetup {
        let d = design(&Theta::PAPER, at, &LqrWeights::PAPER).unwrap();
        BasinSetup {
            kappa: Stabilizer::new(at, d.k, d.p),
            plant: Theta::PAPER,
            ts: 0.0005,
            torque_limit_nm: limit,
            substeps: 2,
        }
    }

    #[test]
    fn boundary_samples_lie_on_the_level() {
        let s = setup(Equilibrium::Upright, 10.0);
        let mut rng = fastrand::Rng::with_seed(1);
        for _ in 0..10 {
            let x = boundary_sample(&s.kappa, 15000.0, &mut rng);
            assert!((s.kappa.v(&x) - 15000.0).abs() < 1e-6);
        }
    }

    #[test]
    fn the_papers_upright_basin_holds_without_a_torque_limit_and_a_huge_one_does_not() {
        let opts = BasinOptions {
            samples: 20,
            max_growth: 50.0,
            ..BasinOptions::default()
        };
        let s = setup(Equilibrium::Upright, 1e9);
        assert_eq!(success_rate(&s, 15000.0, &opts), 1.0);
        assert!(success_rate(&s, 3e6, &opts) < 1.0);
        // A tight torque limit shrinks it.
        let tight = setup(Equilibrium::Upright, 0.3);
        assert!(success_rate(&tight, 15000.0, &opts) < 1.0);
    }

    #[test]
    fn the_papers_hysteresis_gap_is_too_narrow_at_the_upright_node() {
        // From V_u = c_u = 0.95 ĉ_u some trajectories pass above ĉ_u = 15000 before they
        // converge (V decays slowly: closed-loop poles ≈ 0.9992), so the supervisor would drop
        // them; from V_u = 4500 none does.
        let s = setup(Equilibrium::Upright, 10.0);
        let at = |c: f64| {
            let opts = BasinOptions {
                samples: 60,
                max_growth: 15000.0 / c,
                ..BasinOptions::default()
            };
            success_rate(&s, c, &opts)
        };
        assert!(at(14250.0) < 1.0);
        assert_eq!(at(4500.0), 1.0);
    }

    #[test]
    fn the_slice_converges_near_the_node_and_its_extent_is_on_the_level_set() {
        let s = setup(Equilibrium::Upright, 10.0);
        let e = slice_extent(&s.kappa, 100.0);
        let p = s.kappa.p;
        let x = s.kappa.at.state();
        // Minimising V over φ2 with φ1 at the extent gives V = level.
        let b = -p[(0, 2)] / p[(2, 2)] * e[0];
        let v_min = s.kappa.v(&(x + State::new(e[0], 0.0, b, 0.0)));
        assert!((v_min - 100.0).abs() < 1e-6, "{v_min}");
        let opts = BasinOptions {
            max_growth: 50.0,
            ..BasinOptions::default()
        };
        let tiny = position_slice(&s, [1e-3, 1e-3], 3, &opts);
        assert_eq!(tiny.len(), 9);
        assert!(tiny.iter().all(|&c| c), "{tiny:?}");
        // Far out (a quarter turn off upright with 10 N·m) it does not.
        let far = position_slice(&s, [1.5, 1.5], 2, &opts);
        assert!(far.iter().any(|&c| !c), "{far:?}");
    }
}
