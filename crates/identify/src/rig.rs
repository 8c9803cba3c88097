//! Commissioning's fit: θ1..θ7 of eq. (3), Coulomb friction on both joints and the loop delay
//! from command to measured motion, each with a 95 % confidence interval.
//!
//! # The model
//!
//! Eq. (3) with a Coulomb torque `c_i sign(φ̇_i)` on each joint adds the work it dissipates:
//!
//! ```text
//! ∫ u φ̇1 dt = ΔK + ΔU_r + θ6 ∫ φ̇1² dt + θ7 ∫ φ̇2² dt + c1 ∫ |φ̇1| dt + c2 ∫ |φ̇2| dt
//! ```
//!
//! still linear, now in nine unknowns, solved by the same non-negative least squares.
//!
//! # The delay
//!
//! A loop delay of `d` periods means the angle logged at sample `k` is the plant's at `k − d`,
//! so the input that moved it is `u[k − d]`. Each candidate lag `d = 0 ..= max_delay_samples`
//! pairs the angles with the input `d` samples earlier and fits; the lag with the smallest
//! relative residual wins, refined between samples by the parabola through its neighbours.
//!
//! # The confidence intervals
//!
//! The windows overlap, so the residuals are correlated and the textbook standard errors are
//! optimistic ([`crate::Fit::relative_std_error`]). Here the intervals come from a
//! delete-a-group jackknife instead: the recording is cut into `blocks` stretches of time, each
//! refit drops every window that touches one stretch, and the spread of those refits gives the
//! standard error; the interval is ± t(0.975, blocks − 1) of it. The delay's interval is never
//! narrower than half a period, the resolution of the data.

use crate::{IdentifyError, IdentifyOptions, Recording, Regression, Velocities, regression, solve};
use nalgebra::{DMatrix, DVector};
use pendubot_model::Theta;

/// Settings of [`identify_rig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigOptions {
    /// The fit of eq. (3) (filters, windows, conditioning).
    pub base: IdentifyOptions,
    /// The longest loop delay tried, in samples (periods).
    pub max_delay_samples: usize,
    /// The jackknife's stretches of time (at least 3).
    pub blocks: usize,
}

impl Default for RigOptions {
    /// Delays up to 20 samples (10 ms at 2 kHz), 10 stretches.
    fn default() -> Self {
        RigOptions {
            base: IdentifyOptions::default(),
            max_delay_samples: 20,
            blocks: 10,
        }
    }
}

/// What [`identify_rig`] found; every `*_ci95` is the half-width of a 95 % interval.
#[derive(Debug, Clone, PartialEq)]
pub struct RigIdentified {
    /// θ1..θ7, with γ as given in the options.
    pub theta: Theta,
    pub theta_ci95: [f64; 7],
    /// Coulomb friction of joints 1 and 2, N·m.
    pub coulomb_nm: [f64; 2],
    pub coulomb_ci95_nm: [f64; 2],
    /// The loop delay, s (`delay_samples` periods, refined between samples).
    pub delay_s: f64,
    pub delay_ci95_s: f64,
    /// The candidate lag that fitted best, samples.
    pub delay_samples: usize,
    /// Regression rows (windows) at that lag.
    pub rows: usize,
    /// `‖A x − b‖ / ‖b‖` at that lag.
    pub relative_residual: f64,
    /// `1 − ‖A x − b‖² / ‖b − mean(b)‖²` at that lag.
    pub r_squared: f64,
    /// Which of θ1..θ7, c1, c2 the non-negativity constraint holds at zero.
    pub at_bound: [bool; 9],
    /// Condition number of the column-scaled nine-column regressor.
    pub condition_number: f64,
    /// The relative residual of each candidate lag `0 ..`, in order (the last lags are missing
    /// when the recording is too short for them).
    pub residual_by_delay: Vec<f64>,
    /// Each window of the fit at the best lag: `[t, measured, predicted]`, its middle's time
    /// (s, the recording's clock) and the input work over it measured (`∫ u φ̇1 dt`) and
    /// predicted by the identified θ and Coulomb friction, J (the excitation-fit plot).
    pub window_work_j: Vec<[f64; 3]>,
}

/// The two-sided 97.5 % quantile of Student's t with `dof` degrees of freedom.
fn t975(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    T.get(dof.wrapping_sub(1)).copied().unwrap_or(1.96)
}

/// The recording with the angles (and logged velocities) paired with the input `d` samples
/// earlier: `d` samples shorter.
fn shifted(data: &Recording, d: usize) -> Recording {
    let n = data.t.len();
    Recording {
        t: data.t[d..].to_vec(),
        phi1: data.phi1[d..].to_vec(),
        phi2: data.phi2[d..].to_vec(),
        u: data.u[..n - d].to_vec(),
        velocities: data.velocities.as_ref().map(|v| Velocities {
            dphi1: v.dphi1[d..].to_vec(),
            dphi2: v.dphi2[d..].to_vec(),
        }),
    }
}

/// One lag's regression with the Coulomb columns appended.
struct Lag {
    a: DMatrix<f64>,
    b: DVector<f64>,
    windows: Vec<(usize, usize)>,
    samples: usize,
}

impl Lag {
    fn new(reg: Regression, samples: usize) -> Lag {
        let rows = reg.a.nrows();
        let mut a = DMatrix::zeros(rows, 9);
        a.columns_mut(0, 7).copy_from(&reg.a);
        a.columns_mut(7, 2).copy_from(&reg.coulomb);
        Lag {
            a,
            b: reg.b,
            windows: reg.windows,
            samples,
        }
    }

    /// The rows whose window does not touch stretch `g` of `blocks` (all rows for `None`).
    fn rows_without(&self, g: Option<usize>, blocks: usize) -> Vec<usize> {
        let len = self.samples.div_ceil(blocks).max(1);
        (0..self.windows.len())
            .filter(|&r| {
                g.is_none_or(|g| {
                    let (i, j) = self.windows[r];
                    let (lo, hi) = (g * len, (g + 1) * len);
                    j < lo || i >= hi
                })
            })
            .collect()
    }

    /// The nine-parameter fit on `rows`.
    fn fit(&self, rows: &[usize], max_condition: f64) -> Result<LagFit, IdentifyError> {
        let a = self.a.select_rows(rows);
        let b = self.b.select_rows(rows);
        let s = solve(&a, &b, max_condition)?;
        let mean = b.mean();
        let tss = b.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        Ok(LagFit {
            relative_residual: s.rss.sqrt() / b.norm(),
            r_squared: if tss > 0.0 {
                1.0 - s.rss / tss
            } else {
                f64::NAN
            },
            solved: s,
        })
    }
}

/// One lag's fit.
#[derive(Debug, Clone)]
struct LagFit {
    solved: crate::Solved,
    relative_residual: f64,
    r_squared: f64,
}

/// The best lag of `residuals` (by index), refined by the parabola through its neighbours,
/// in samples.
fn best_lag(residuals: &[f64]) -> (usize, f64) {
    let (k, _) = residuals
        .iter()
        .enumerate()
        .fold(
            (0, f64::INFINITY),
            |best, (k, &r)| if r < best.1 { (k, r) } else { best },
        );
    let refined = if k > 0 && k + 1 < residuals.len() {
        let (l, c, r) = (residuals[k - 1], residuals[k], residuals[k + 1]);
        let curvature = l - 2.0 * c + r;
        if curvature > 0.0 {
            k as f64 + (0.5 * (l - r) / curvature).clamp(-0.5, 0.5)
        } else {
            k as f64
        }
    } else {
        k as f64
    };
    (k, refined)
}

/// The jackknife's 95 % half-width from the leave-one-group-out estimates `est`.
fn jackknife_ci95(est: &[f64]) -> f64 {
    let g = est.len() as f64;
    let mean = est.iter().sum::<f64>() / g;
    let var = (g - 1.0) / g * est.iter().map(|e| (e - mean).powi(2)).sum::<f64>();
    t975(est.len() - 1) * var.sqrt()
}

/// Identifies θ1..θ7, the Coulomb friction of both joints and the loop delay from a recording
/// of the identification excitation (see the module documentation).
pub fn identify_rig(data: &Recording, opts: &RigOptions) -> Result<RigIdentified, IdentifyError> {
    if opts.blocks < 3 {
        return Err(IdentifyError::InvalidOption {
            option: "blocks",
            value: opts.blocks as f64,
        });
    }
    let max_condition = opts.base.max_condition;
    // Lag 0 validates the recording: its errors are the caller's. A longer lag that no longer
    // fits (too short, too few windows) ends the search.
    let mut lags = vec![Lag::new(regression(data, &opts.base)?, data.t.len())];
    for d in 1..=opts.max_delay_samples.min(data.t.len().saturating_sub(1)) {
        match regression(&shifted(data, d), &opts.base) {
            Ok(reg) => lags.push(Lag::new(reg, data.t.len() - d)),
            Err(_) => break,
        }
    }
    let fits: Vec<Option<LagFit>> = lags
        .iter()
        .map(|lag| lag.fit(&lag.rows_without(None, 1), max_condition).ok())
        .collect();
    let residual_by_delay: Vec<f64> = fits
        .iter()
        .map(|f| f.as_ref().map_or(f64::INFINITY, |f| f.relative_residual))
        .collect();
    let (k, refined) = best_lag(&residual_by_delay);
    // At the best lag the fit exists unless every lag failed: then lag 0's error is the answer.
    let Some(best) = fits[k].clone() else {
        let lag = &lags[0];
        return Err(lag
            .fit(&lag.rows_without(None, 1), max_condition)
            .unwrap_err());
    };

    // The jackknife: every stretch left out in turn, the lag chosen again each time.
    let mut params: Vec<Vec<f64>> = vec![Vec::new(); 9];
    let mut delays = Vec::new();
    for g in 0..opts.blocks {
        let residuals: Vec<f64> = lags
            .iter()
            .map(|lag| {
                lag.fit(&lag.rows_without(Some(g), opts.blocks), max_condition)
                    .map_or(f64::INFINITY, |f| f.relative_residual)
            })
            .collect();
        let (_, refined_g) = best_lag(&residuals);
        delays.push(refined_g);
        let lag = &lags[k];
        if let Ok(f) = lag.fit(&lag.rows_without(Some(g), opts.blocks), max_condition) {
            for (p, v) in params.iter_mut().zip(f.solved.x) {
                p.push(v);
            }
        }
    }
    let ci = |j: usize| {
        if params[j].len() >= 3 {
            jackknife_ci95(&params[j])
        } else {
            f64::NAN
        }
    };
    let dt = (data.t[data.t.len() - 1] - data.t[0]) / (data.t.len() - 1) as f64;
    let x = &best.solved.x;
    let lag = &lags[k];
    let predicted = &lag.a * DVector::from_column_slice(x.as_slice());
    let window_work_j = lag
        .windows
        .iter()
        .enumerate()
        .map(|(r, &(i, j))| [data.t[k + (i + j) / 2], lag.b[r], predicted[r]])
        .collect();
    Ok(RigIdentified {
        theta: Theta::from_array(std::array::from_fn(|j| x[j]), opts.base.gravity),
        theta_ci95: std::array::from_fn(ci),
        coulomb_nm: [x[7], x[8]],
        coulomb_ci95_nm: [ci(7), ci(8)],
        delay_s: refined * dt,
        delay_ci95_s: (jackknife_ci95(&delays) * dt).max(0.5 * dt),
        delay_samples: k,
        rows: lags[k].windows.len(),
        relative_residual: best.relative_residual,
        r_squared: best.r_squared,
        condition_number: best.solved.condition,
        at_bound: std::array::from_fn(|j| best.solved.at_bound[j]),
        residual_by_delay,
        window_work_j,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_lag_is_refined_between_samples() {
        // A parabola with its minimum at 3.25.
        let r: Vec<f64> = (0..8).map(|k| (k as f64 - 3.25).powi(2) + 1.0).collect();
        let (k, refined) = best_lag(&r);
        assert_eq!(k, 3);
        assert!((refined - 3.25).abs() < 1e-9, "{refined}");
        // At the edge of the search: not refined.
        assert_eq!(best_lag(&[1.0, 2.0, 3.0]), (0, 0.0));
    }

    #[test]
    fn the_jackknife_interval_grows_with_the_spread() {
        assert_eq!(jackknife_ci95(&[2.0; 10]), 0.0);
        let narrow = jackknife_ci95(&[1.0, 1.1, 0.9, 1.0, 1.05]);
        let wide = jackknife_ci95(&[1.0, 2.1, -0.1, 1.0, 1.5]);
        assert!(narrow > 0.0 && wide > 5.0 * narrow, "{narrow} {wide}");
        assert_eq!(t975(9), 2.262);
        assert_eq!(t975(1000), 1.96);
    }

    #[test]
    fn a_shifted_recording_pairs_each_angle_with_the_earlier_input() {
        let data = Recording {
            t: vec![0.0, 1.0, 2.0, 3.0],
            phi1: vec![10.0, 11.0, 12.0, 13.0],
            phi2: vec![20.0, 21.0, 22.0, 23.0],
            u: vec![0.5, 1.5, 2.5, 3.5],
            velocities: None,
        };
        let s = shifted(&data, 2);
        assert_eq!(s.t, [2.0, 3.0]);
        assert_eq!(s.phi1, [12.0, 13.0]);
        assert_eq!(s.u, [0.5, 1.5]);
    }

    #[test]
    fn too_few_blocks_are_refused() {
        let opts = RigOptions {
            blocks: 2,
            ..RigOptions::default()
        };
        let e = identify_rig(&Recording::default(), &opts).unwrap_err();
        assert!(
            matches!(
                e,
                IdentifyError::InvalidOption {
                    option: "blocks",
                    ..
                }
            ),
            "{e}"
        );
    }
}
