//! Parameter identification of the pendubot (section III-A of the paper): the least-squares fit
//! of θ1..θ7 from the energy theorem, eq. (3), on a log of the open-loop excitation.
//!
//! # Why it is shaped so
//!
//! The two halves of the experiment run in different places. The excitation runs inside the
//! 2 kHz loop, so it lives with the controller (`pendubot_control::excitation`: a small
//! allocation-free struct with a `sample` method) and the daemon does not link this crate.
//! [`identify`] runs offline on a [`Recording`] of that experiment; it allocates freely and
//! reports every bad input as an [`IdentifyError`] instead of panicking, because recordings come
//! from hardware.
//!
//! # The regression (eq. 3 over a window `[t_a, t_b]`)
//!
//! ```text
//! ∫ u φ̇1 dt = ΔK + ΔU_r + θ6 ∫ φ̇1² dt + θ7 ∫ φ̇2² dt
//!
//! K   = θ1 · ½φ̇1² + θ2 · ½(φ̇1+φ̇2)² + θ3 · cos φ2 (φ̇1² + φ̇1 φ̇2)
//! U_r = θ4 · γ (cos φ1 + 1) + θ5 · γ (cos(φ1+φ2) + 1)
//! ```
//!
//! so each window gives one row, linear in θ, with the input work on the right. Conventions
//! (state order, angles, units) are those of `pendubot_model`; `docs/identification.md`
//! explains the choices (velocities, windows, solver) and the accuracy measured.

pub mod nnls;
pub mod rig;
pub mod savgol;
mod stretches;
pub use stretches::identify_stretches;

use nalgebra::{DMatrix, DVector};
use pendubot_model::Theta;
use std::f64::consts::PI;
use thiserror::Error;

/// A recorded identification experiment, sampled at a uniform step.
///
/// `u[k]` is the torque applied (held) over `[t[k], t[k+1])`, as the loop writes it after
/// reading `φ(t[k])`. Angles are in rad, possibly quantized and possibly wrapped (they are
/// unwrapped before use); `φ1` from upright, `φ2` relative to link 1 (see `pendubot_model`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    /// Sample times, s, uniformly spaced.
    pub t: Vec<f64>,
    /// φ1, rad.
    pub phi1: Vec<f64>,
    /// φ2, rad.
    pub phi2: Vec<f64>,
    /// The applied torque u, N·m.
    pub u: Vec<f64>,
    /// Velocity estimates logged by the loop (e.g. the observer's), if any.
    pub velocities: Option<Velocities>,
}

/// Logged joint velocities, rad/s, one per sample of the [`Recording`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Velocities {
    /// φ̇1, rad/s.
    pub dphi1: Vec<f64>,
    /// φ̇2, rad/s.
    pub dphi2: Vec<f64>,
}

/// Where the velocities come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VelocitySource {
    /// The logged [`Velocities`] if the recording has them, otherwise the Savitzky–Golay
    /// derivative of the angles.
    LoggedIfPresent,
    /// Always the Savitzky–Golay derivative of the angles.
    Smoothed,
}

/// How the input work `∫ u φ̇1 dt` is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WorkIntegral {
    /// [`WorkIntegral::HeldInput`] with the quantized φ1 replaced, at each step of u and at
    /// window ends in the middle of a hold, by a local polynomial fit (a fit with a jump of
    /// φ̈ at a step of u, [`savgol::SavGol::kinked`]). Only those samples matter: within a
    /// hold the sum telescopes.
    HeldInputRefined,
    /// `Σ u[k] (φ1[k+1] − φ1[k])`: exact for a zero-order-hold input and needs no velocity;
    /// the quantization of φ1 enters only at the steps of u.
    HeldInput,
    /// The paper's `trapz(t, u φ̇1)` over the samples (it smears each step of `u` over one
    /// period).
    Trapezoid,
}

/// How the recording is cut into windows, one regression row each.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Windows {
    /// Windows of `length_s` starting every `stride_s`.
    Sliding { length_s: f64, stride_s: f64 },
    /// Windows from the middle of one run of constant u to the middle of a later one, every
    /// pair whose length is in `[min_length_s, max_length_s]`. There the trajectory is smooth
    /// over the whole hold filter (`hold_half_width`), so K and U_r at the ends are
    /// estimated with a wide filter and little bias. Runs shorter than `2 hold_half_width`
    /// samples give no ends.
    HoldCenters {
        min_length_s: f64,
        max_length_s: f64,
    },
    /// `count` windows `[t_0, t_0 + k T / count]`, k = 1..=count: eq. (3) read literally,
    /// `∫_0^t`, with the paper's 32 "iterations" as the default count.
    FromStart { count: usize },
}

/// The settings of [`identify`]. SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IdentifyOptions {
    /// γ, m/s² (known, not identified).
    pub gravity: f64,
    /// Where the velocities come from.
    pub velocity: VelocitySource,
    /// Half-width `m` of the Savitzky–Golay window, in samples (`2m + 1` samples).
    pub savgol_half_width: usize,
    /// Polynomial order of the Savitzky–Golay filter.
    pub savgol_order: usize,
    /// Half-width of the filters used in the middle of a hold and at a step of u, samples.
    pub hold_half_width: usize,
    /// Polynomial order of those filters (at least 2).
    pub hold_order: usize,
    /// How the input work is integrated.
    pub work: WorkIntegral,
    /// The windows.
    pub windows: Windows,
    /// The largest condition number of the column-scaled regressor that is accepted.
    pub max_condition: f64,
    /// The largest relative deviation of one time step from the mean step.
    pub time_step_tolerance: f64,
}

impl Default for IdentifyOptions {
    /// The settings whose accuracy `docs/identification.md` reports.
    fn default() -> Self {
        IdentifyOptions {
            gravity: 9.81,
            velocity: VelocitySource::LoggedIfPresent,
            savgol_half_width: 20,
            savgol_order: 3,
            hold_half_width: 60,
            hold_order: 4,
            work: WorkIntegral::HeldInputRefined,
            windows: Windows::HoldCenters {
                min_length_s: 0.5,
                max_length_s: 2.0,
            },
            max_condition: 1e4,
            time_step_tolerance: 0.05,
        }
    }
}

/// The identified parameters and how well they fit.
#[derive(Debug, Clone, PartialEq)]
pub struct Identified {
    /// θ1..θ7, with γ as given in the options.
    pub theta: Theta,
    /// The number of windows, i.e. of regression rows.
    pub rows: usize,
    /// Fit quality.
    pub fit: Fit,
}

/// Fit quality of an [`Identified`].
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// `‖A θ − b‖ / ‖b‖`, with `b` the input work of each window.
    pub relative_residual: f64,
    /// `1 − ‖A θ − b‖² / ‖b − mean(b)‖²`.
    pub r_squared: f64,
    /// Condition number of the column-scaled regressor (σ_max / σ_min).
    pub condition_number: f64,
    /// Relative standard error of each θ from the residual, `√(σ² (AᵀA)⁻¹_jj) / θ_j`. The
    /// windows overlap, so their errors are correlated and this is optimistic: read it as a
    /// ranking of how well each θ is determined, not as a confidence interval.
    pub relative_std_error: [f64; 7],
    /// Which θ the non-negativity constraint holds at zero (a sign of too little
    /// excitation or a wrong model when it is any of θ1..θ5).
    pub at_bound: [bool; 7],
}

/// Why a recording could not be identified.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum IdentifyError {
    /// A signal's length differs from that of `t`.
    #[error("signal `{signal}` has {len} samples but `t` has {expected}")]
    LengthMismatch {
        signal: &'static str,
        len: usize,
        expected: usize,
    },
    /// Too few samples for the filter and the windows.
    #[error(
        "recording too short: {samples} samples, need at least {needed} for the filter and 7 windows"
    )]
    TooShort { samples: usize, needed: usize },
    /// Long enough, but fewer than 7 windows fit: with [`Windows::HoldCenters`], the input
    /// does not hold its values long enough.
    #[error(
        "only {windows} windows fit, need 7 (`Windows::HoldCenters` needs runs of constant u of at least {min_run} samples; use `Windows::Sliding` otherwise)"
    )]
    TooFewWindows { windows: usize, min_run: usize },
    /// A NaN or infinity in the data.
    #[error("signal `{signal}` is not finite at sample {index}: {value}")]
    NonFinite {
        signal: &'static str,
        index: usize,
        value: f64,
    },
    /// A time step that is not positive or deviates from the mean step.
    #[error(
        "time step {dt} s after sample {index} deviates from the mean step {nominal} s by more than {tolerance} (relative)"
    )]
    NonUniformTime {
        index: usize,
        dt: f64,
        nominal: f64,
        tolerance: f64,
    },
    /// The regressor is (nearly) rank deficient: the plant was not excited enough.
    #[error(
        "too little excitation: condition number {condition:.3e} of the scaled regressor exceeds {max:.3e}"
    )]
    TooLittleExcitation { condition: f64, max: f64 },
    /// No work was done on the plant, so the scale of θ is not observable.
    #[error(
        "too little excitation: the input did no work (largest |∫ u φ̇1 dt| over a window is {work} J)"
    )]
    NoInputWork { work: f64 },
    /// An option out of range.
    #[error("invalid option `{option}` = {value}")]
    InvalidOption { option: &'static str, value: f64 },
    /// The non-negative least-squares solver reached its iteration cap.
    #[error("nnls did not converge in {iterations} iterations")]
    Solver { iterations: usize },
}

/// The regression of eq. (3): one row per window, `a θ = b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Regression {
    /// The regressor, `rows × 7`, columns for θ1..θ7 (unscaled).
    pub a: DMatrix<f64>,
    /// The input work of each window, J.
    pub b: DVector<f64>,
    /// The Coulomb columns, `rows × 2`: `∫ |φ̇1| dt` and `∫ |φ̇2| dt` over each window, the
    /// work a Coulomb torque `c_i sign(φ̇_i)` dissipates per N·m of `c_i` (used by
    /// [`rig::identify_rig`]; eq. (3) itself has no Coulomb term).
    pub coulomb: DMatrix<f64>,
    /// Each row's window as `(start, end)` sample indices of the recording.
    pub windows: Vec<(usize, usize)>,
}

/// Builds the regression of eq. (3) from a recording (validating it and the options).
pub fn regression(data: &Recording, opts: &IdentifyOptions) -> Result<Regression, IdentifyError> {
    check_options(opts)?;
    let n = data.t.len();
    check_lengths(data)?;
    let filter = savgol::SavGol::new(opts.savgol_half_width, opts.savgol_order).ok_or(
        IdentifyError::InvalidOption {
            option: "savgol_order",
            value: opts.savgol_order as f64,
        },
    )?;
    let bad_hold = IdentifyError::InvalidOption {
        option: "hold_order",
        value: opts.hold_order as f64,
    };
    let hold_filter =
        savgol::SavGol::new(opts.hold_half_width, opts.hold_order).ok_or(bad_hold.clone())?;
    let kink_filter =
        savgol::SavGol::kinked(opts.hold_half_width, opts.hold_order).ok_or(bad_hold)?;
    let m = filter.half_width();
    let mh = opts.hold_half_width;
    check_finite(data)?;
    let dt = if n >= 2 {
        (data.t[n - 1] - data.t[0]) / (n - 1) as f64
    } else {
        0.0
    };
    check_time(&data.t, dt, opts.time_step_tolerance)?;
    let runs = constant_runs(&data.u);
    let plan = window_pairs(n, m, mh, dt, opts, &runs)?;

    let phi1 = unwrap(&data.phi1);
    let phi2 = unwrap(&data.phi2);
    let logged = match (opts.velocity, &data.velocities) {
        (VelocitySource::LoggedIfPresent, Some(v)) => Some(v),
        _ => None,
    };
    let g = opts.gravity;
    // The five energy columns of one sample: ½φ̇1², ½(φ̇1+φ̇2)², cos φ2 (φ̇1² + φ̇1 φ̇2),
    // γ cos φ1, γ cos(φ1+φ2).
    let energy = |k: usize, f: &savgol::SavGol| -> [f64; 5] {
        let (p1, d1) = f.at(&phi1, k, dt).unwrap_or_default();
        let (p2, d2) = f.at(&phi2, k, dt).unwrap_or_default();
        let (d1, d2) = logged.map_or((d1, d2), |v| (v.dphi1[k], v.dphi2[k]));
        [
            0.5 * d1 * d1,
            0.5 * (d1 + d2) * (d1 + d2),
            p2.cos() * (d1 * d1 + d1 * d2),
            g * p1.cos(),
            g * (p1 + p2).cos(),
        ]
    };

    // Velocities on the interior samples m ..= n − 1 − m (index k − m), for the integrals.
    let interior = m..n - m;
    let len = interior.len();
    let mut sq1 = vec![0.0; len];
    let mut sq2 = vec![0.0; len];
    let mut abs1 = vec![0.0; len];
    let mut abs2 = vec![0.0; len];
    let mut uv = vec![0.0; len];
    for (i, k) in interior.enumerate() {
        let (_, d1) = filter.at(&phi1, k, dt).unwrap_or_default();
        let (_, d2) = filter.at(&phi2, k, dt).unwrap_or_default();
        let (d1, d2) = logged.map_or((d1, d2), |v| (v.dphi1[k], v.dphi2[k]));
        sq1[i] = d1 * d1;
        sq2[i] = d2 * d2;
        abs1[i] = d1.abs();
        abs2[i] = d2.abs();
        uv[i] = data.u[k] * d1;
    }

    // φ1 for the held-input work: within a run of constant u the sum telescopes, so only the
    // values at the steps of u and at the window ends matter; there the quantized angle is
    // replaced by a local fit.
    let mut phi1_work = phi1.clone();
    if opts.work == WorkIntegral::HeldInputRefined {
        for pair in runs.windows(2) {
            let (a, s, b) = (pair[0].0, pair[0].1, pair[1].1);
            if s - a >= mh
                && b - s >= mh
                && let Some((v, _)) = kink_filter.at(&phi1, s, dt)
            {
                phi1_work[s] = v;
            }
        }
        if plan.at_hold_centers {
            for &(i, j) in &plan.pairs {
                for k in [i, j] {
                    if let Some((v, _)) = hold_filter.at(&phi1, k, dt) {
                        phi1_work[k] = v;
                    }
                }
            }
        }
    }

    // Cumulative integrals from the first interior sample.
    let mut c1 = vec![0.0; len];
    let mut c2 = vec![0.0; len];
    let mut f1 = vec![0.0; len];
    let mut f2 = vec![0.0; len];
    let mut work = vec![0.0; len];
    for i in 1..len {
        let k = m + i;
        let h = data.t[k] - data.t[k - 1];
        c1[i] = c1[i - 1] + 0.5 * h * (sq1[i] + sq1[i - 1]);
        c2[i] = c2[i - 1] + 0.5 * h * (sq2[i] + sq2[i - 1]);
        f1[i] = f1[i - 1] + 0.5 * h * (abs1[i] + abs1[i - 1]);
        f2[i] = f2[i - 1] + 0.5 * h * (abs2[i] + abs2[i - 1]);
        work[i] = work[i - 1]
            + match opts.work {
                WorkIntegral::HeldInput | WorkIntegral::HeldInputRefined => {
                    data.u[k - 1] * (phi1_work[k] - phi1_work[k - 1])
                }
                WorkIntegral::Trapezoid => 0.5 * h * (uv[i] + uv[i - 1]),
            };
    }
    let end_filter = if plan.at_hold_centers {
        &hold_filter
    } else {
        &filter
    };
    let rows = plan.pairs.len();
    let mut a = DMatrix::zeros(rows, 7);
    let mut b = DVector::zeros(rows);
    let mut coulomb = DMatrix::zeros(rows, 2);
    for (r, &(i, j)) in plan.pairs.iter().enumerate() {
        let (ei, ej) = (energy(i, end_filter), energy(j, end_filter));
        for c in 0..5 {
            a[(r, c)] = ej[c] - ei[c];
        }
        a[(r, 5)] = c1[j - m] - c1[i - m];
        a[(r, 6)] = c2[j - m] - c2[i - m];
        coulomb[(r, 0)] = f1[j - m] - f1[i - m];
        coulomb[(r, 1)] = f2[j - m] - f2[i - m];
        b[r] = work[j - m] - work[i - m];
    }
    Ok(Regression {
        a,
        b,
        coulomb,
        windows: plan.pairs,
    })
}

/// A non-negative least-squares fit `a x ≈ b` and its statistics.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Solved {
    /// The solution (unscaled columns).
    pub x: Vec<f64>,
    /// `‖a x − b‖²`.
    pub rss: f64,
    /// Condition number of the column-scaled regressor.
    pub condition: f64,
    /// `√(σ² (AᵀA)⁻¹_jj)` of each x_j, with σ² = rss / (rows − columns).
    pub std_error: Vec<f64>,
    /// Which x_j the constraint holds at zero.
    pub at_bound: Vec<bool>,
}

/// Solves `a x ≈ b`, x ≥ 0, after scaling the columns to unit norm; refuses a regressor whose
/// scaled condition number exceeds `max_condition` or a `b` with no positive work.
pub(crate) fn solve(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    max_condition: f64,
) -> Result<Solved, IdentifyError> {
    let (rows, cols) = a.shape();
    // Scale the columns to unit norm for conditioning; an all-zero column is rank deficiency.
    let scale: Vec<f64> = (0..cols).map(|j| a.column(j).norm()).collect();
    if scale.iter().any(|&s| !(s > 0.0 && s.is_finite())) {
        return Err(IdentifyError::TooLittleExcitation {
            condition: f64::INFINITY,
            max: max_condition,
        });
    }
    let mut scaled = a.clone();
    for (j, s) in scale.iter().enumerate() {
        scaled.column_mut(j).scale_mut(1.0 / s);
    }
    let sv = scaled.clone().svd(false, false).singular_values;
    let condition = sv.max() / sv.min();
    if condition.is_nan() || condition > max_condition {
        return Err(IdentifyError::TooLittleExcitation {
            condition,
            max: max_condition,
        });
    }
    // The input work is the only term not multiplied by θ: without it θ = 0 fits.
    let largest_work = b.amax();
    if largest_work.is_infinite() {
        return Err(IdentifyError::NonFinite {
            signal: "input work",
            index: b.iamax(),
            value: largest_work,
        });
    }
    if largest_work.is_nan() || largest_work <= 0.0 {
        return Err(IdentifyError::NoInputWork { work: largest_work });
    }
    let sol = nnls::nnls(&scaled, b).map_err(|e| IdentifyError::Solver {
        iterations: e.iterations,
    })?;
    let x: Vec<f64> = (0..cols).map(|j| sol.x[j] / scale[j]).collect();
    let rss = (b - a * DVector::from_column_slice(&x)).norm_squared();
    let sigma2 = rss / (rows as f64 - cols as f64).max(1.0);
    let gram_inv = (scaled.tr_mul(&scaled))
        .try_inverse()
        .unwrap_or_else(|| DMatrix::from_element(cols, cols, f64::NAN));
    // In scaled coordinates the standard error of x_j is √(σ² G⁻¹_jj).
    let std_error = (0..cols)
        .map(|j| (sigma2 * gram_inv[(j, j)]).sqrt() / scale[j])
        .collect();
    let at_bound = (0..cols).map(|j| sol.x[j] == 0.0).collect();
    Ok(Solved {
        x,
        rss,
        condition,
        std_error,
        at_bound,
    })
}

/// Identifies θ1..θ7 from a recording by non-negative least squares on eq. (3) (section
/// III-A).
pub fn identify(data: &Recording, opts: &IdentifyOptions) -> Result<Identified, IdentifyError> {
    let Regression { a, b, .. } = regression(data, opts)?;
    fit_theta(&a, &b, opts)
}

/// θ1..θ7 from the regression `a θ = b` of eq. (3): the non-negative least-squares fit on
/// unit-norm columns ([`solve`]), with its fit figures.
pub(crate) fn fit_theta(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    opts: &IdentifyOptions,
) -> Result<Identified, IdentifyError> {
    let fit = solve(a, b, opts.max_condition)?;
    let theta: [f64; 7] = std::array::from_fn(|j| fit.x[j]);
    let mean = b.mean();
    let tss = b.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
    Ok(Identified {
        theta: Theta::from_array(theta, opts.gravity),
        rows: a.nrows(),
        fit: Fit {
            relative_residual: fit.rss.sqrt() / b.norm(),
            r_squared: if tss > 0.0 {
                1.0 - fit.rss / tss
            } else {
                f64::NAN
            },
            condition_number: fit.condition,
            relative_std_error: std::array::from_fn(|j| fit.std_error[j] / theta[j].abs()),
            at_bound: std::array::from_fn(|j| fit.at_bound[j]),
        },
    })
}

fn check_options(o: &IdentifyOptions) -> Result<(), IdentifyError> {
    let bad = |option, value| Err(IdentifyError::InvalidOption { option, value });
    if !(o.gravity.is_finite() && o.gravity > 0.0) {
        return bad("gravity", o.gravity);
    }
    if o.max_condition.is_nan() || o.max_condition < 1.0 {
        return bad("max_condition", o.max_condition);
    }
    if !(o.time_step_tolerance.is_finite() && o.time_step_tolerance >= 0.0) {
        return bad("time_step_tolerance", o.time_step_tolerance);
    }
    if o.savgol_half_width == 0 {
        return bad("savgol_half_width", 0.0);
    }
    if o.hold_half_width == 0 {
        return bad("hold_half_width", 0.0);
    }
    match o.windows {
        Windows::Sliding { length_s, stride_s } => {
            if !(length_s.is_finite() && length_s > 0.0) {
                return bad("windows.length_s", length_s);
            }
            if !(stride_s.is_finite() && stride_s > 0.0) {
                return bad("windows.stride_s", stride_s);
            }
        }
        Windows::HoldCenters {
            min_length_s,
            max_length_s,
        } => {
            if !(min_length_s.is_finite() && min_length_s > 0.0) {
                return bad("windows.min_length_s", min_length_s);
            }
            if !(max_length_s.is_finite() && max_length_s >= min_length_s) {
                return bad("windows.max_length_s", max_length_s);
            }
        }
        Windows::FromStart { count } => {
            if count < 7 {
                return bad("windows.count", count as f64);
            }
        }
    }
    Ok(())
}

fn check_lengths(d: &Recording) -> Result<(), IdentifyError> {
    let expected = d.t.len();
    let mut signals = vec![
        ("phi1", d.phi1.len()),
        ("phi2", d.phi2.len()),
        ("u", d.u.len()),
    ];
    if let Some(v) = &d.velocities {
        signals.push(("dphi1", v.dphi1.len()));
        signals.push(("dphi2", v.dphi2.len()));
    }
    for (signal, len) in signals {
        if len != expected {
            return Err(IdentifyError::LengthMismatch {
                signal,
                len,
                expected,
            });
        }
    }
    Ok(())
}

fn check_finite(d: &Recording) -> Result<(), IdentifyError> {
    let mut signals = vec![
        ("t", &d.t),
        ("phi1", &d.phi1),
        ("phi2", &d.phi2),
        ("u", &d.u),
    ];
    if let Some(v) = &d.velocities {
        signals.push(("dphi1", &v.dphi1));
        signals.push(("dphi2", &v.dphi2));
    }
    for (signal, x) in signals {
        if let Some((index, &value)) = x.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(IdentifyError::NonFinite {
                signal,
                index,
                value,
            });
        }
    }
    Ok(())
}

fn check_time(t: &[f64], nominal: f64, tolerance: f64) -> Result<(), IdentifyError> {
    for (index, w) in t.windows(2).enumerate() {
        let dt = w[1] - w[0];
        if !(dt > 0.0 && (dt - nominal).abs() <= tolerance * nominal) {
            return Err(IdentifyError::NonUniformTime {
                index,
                dt,
                nominal,
                tolerance,
            });
        }
    }
    Ok(())
}

/// The windows as `(start, end)` sample indices, all inside the interior `m ..= n − 1 − m`.
struct Plan {
    pairs: Vec<(usize, usize)>,
    /// Whether the ends sit in the middle of runs of constant u (and get the hold filter).
    at_hold_centers: bool,
}

/// The runs of constant input, `(a, b)` with `u[a..b]` equal: the trajectory is smooth on
/// the samples `a ..= b`. Consecutive runs share their boundary sample.
fn constant_runs(u: &[f64]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut a = 0;
    for k in 1..u.len() {
        if u[k] != u[a] {
            runs.push((a, k));
            a = k;
        }
    }
    if u.len() > 1 {
        runs.push((a, u.len() - 1));
    }
    runs
}

/// Cuts the recording into windows; `TooShort` if fewer than 7 fit.
fn window_pairs(
    n: usize,
    m: usize,
    mh: usize,
    dt: f64,
    opts: &IdentifyOptions,
    runs: &[(usize, usize)],
) -> Result<Plan, IdentifyError> {
    let samples = |s: f64| (s / dt).round().clamp(1.0, 1e12) as usize;
    let last = n.saturating_sub(m + 1);
    let (needed, pairs, at_hold_centers) = match opts.windows {
        Windows::Sliding { length_s, stride_s } => {
            let (len, stride) = if dt > 0.0 {
                (samples(length_s), samples(stride_s))
            } else {
                (1, 1)
            };
            let needed = 2 * m + len + 6 * stride + 1;
            let pairs: Vec<(usize, usize)> = (0..)
                .map(|r| m + r * stride)
                .take_while(|&i| i + len <= last)
                .map(|i| (i, i + len))
                .collect();
            (needed, pairs, false)
        }
        Windows::FromStart { count } => {
            let needed = 2 * m + count + 1;
            let span = last.saturating_sub(m);
            let pairs = if span >= count {
                (1..=count).map(|k| (m, m + k * span / count)).collect()
            } else {
                Vec::new()
            };
            (needed, pairs, false)
        }
        Windows::HoldCenters {
            min_length_s,
            max_length_s,
        } => {
            let centers: Vec<usize> = runs
                .iter()
                .filter(|&&(a, b)| b - a >= 2 * mh)
                .map(|&(a, b)| (a + b) / 2)
                .filter(|&c| c >= m.max(mh) && c <= last && c + mh < n)
                .collect();
            let (lo, hi) = if dt > 0.0 {
                (samples(min_length_s), samples(max_length_s))
            } else {
                (1, 0)
            };
            let mut pairs = Vec::new();
            for (x, &i) in centers.iter().enumerate() {
                for &j in &centers[x + 1..] {
                    if j - i > hi {
                        break;
                    }
                    if j - i >= lo {
                        pairs.push((i, j));
                    }
                }
            }
            let needed = 2 * m.max(mh) + hi + 1;
            (needed, pairs, true)
        }
    };
    if n < needed {
        return Err(IdentifyError::TooShort { samples: n, needed });
    }
    if pairs.len() < 7 {
        return Err(IdentifyError::TooFewWindows {
            windows: pairs.len(),
            min_run: 2 * mh,
        });
    }
    Ok(Plan {
        pairs,
        at_hold_centers,
    })
}

/// Removes the 2π jumps of a wrapped angle (a jump of more than π between two samples).
fn unwrap(phi: &[f64]) -> Vec<f64> {
    let mut out = Vec::with_capacity(phi.len());
    let mut offset = 0.0;
    let mut prev = None;
    for &p in phi {
        if let Some(q) = prev {
            let jump: f64 = p - q;
            if jump.abs() > PI {
                offset -= 2.0 * PI * (jump / (2.0 * PI)).round();
            }
        }
        prev = Some(p);
        out.push(p + offset);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unwrap_removes_jumps_only() {
        let raw = [3.0, 3.1, -3.1, -3.0, 3.1, 0.5];
        let u = unwrap(&raw);
        assert!((u[2] - (2.0 * PI - 3.1)).abs() < 1e-12);
        assert!((u[4] - 3.1).abs() < 1e-12);
        // 3.1 → 0.5 is a jump of 2.6 < π: kept.
        assert!((u[5] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn from_start_windows_grow_from_the_first_interior_sample() {
        let opts = IdentifyOptions {
            windows: Windows::FromStart { count: 32 },
            ..IdentifyOptions::default()
        };
        let p = window_pairs(10_041, 20, 80, 0.0005, &opts, &[])
            .unwrap()
            .pairs;
        assert_eq!(p.len(), 32);
        assert!(p.iter().all(|&(a, _)| a == 20));
        assert_eq!(p[31].1, 10_020);
        assert!(p.windows(2).all(|w| w[0].1 < w[1].1));
    }

    #[test]
    fn sliding_windows_fit_inside_the_interior() {
        let opts = IdentifyOptions {
            windows: Windows::Sliding {
                length_s: 1.0,
                stride_s: 0.05,
            },
            ..IdentifyOptions::default()
        };
        // 15 s at 2 kHz, m = 20: windows of 2000 samples every 100 in 20..=29 980.
        let p = window_pairs(30_001, 20, 80, 0.0005, &opts, &[])
            .unwrap()
            .pairs;
        assert_eq!(p[0], (20, 2020));
        assert!(p.iter().all(|&(a, b)| b - a == 2000 && b <= 29_980));
        assert_eq!(p.len(), (29_980 - 2020) / 100 + 1);
    }

    #[test]
    fn hold_center_windows_join_the_middles_of_long_runs() {
        // Runs of 200 samples, and one short run of 50 that gives no end.
        let mut u = Vec::new();
        for r in 0..40 {
            let len = if r == 5 { 50 } else { 200 };
            u.extend(std::iter::repeat_n(f64::from(r % 3), len));
        }
        let runs = constant_runs(&u);
        assert_eq!(runs[0], (0, 200));
        assert_eq!(runs[1], (200, 400));
        let opts = IdentifyOptions {
            windows: Windows::HoldCenters {
                min_length_s: 0.5,
                max_length_s: 1.0,
            },
            ..IdentifyOptions::default()
        };
        let plan = window_pairs(u.len(), 20, 80, 0.0005, &opts, &runs).unwrap();
        assert!(plan.at_hold_centers);
        let centers: Vec<usize> = runs.iter().map(|&(a, b)| (a + b) / 2).collect();
        for &(i, j) in &plan.pairs {
            assert!(centers.contains(&i) && centers.contains(&j));
            assert!((1000..=2000).contains(&(j - i)));
            assert_ne!(i, centers[5]);
            assert_ne!(j, centers[5]);
        }
        assert!(plan.pairs.len() > 50);
    }
}
