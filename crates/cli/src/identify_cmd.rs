//! `pendubot identify LOG.mcap`: θ1..θ7 from the log of an excitation run (section III-A,
//! eq. 3), with the Coulomb friction of both joints and the loop delay, each with a 95 %
//! interval, via `pendubot_identify::rig::identify_rig`.
//!
//! The recording is the logged time, the *measured* angles `phi_meas` and the command `u`;
//! velocities come from smoothing those angles, never from the logged estimate `x_hat`,
//! whose observer runs on the nominal model and is biased exactly when the plant differs
//! from it (docs/identification.md, "Identifying from a log"). γ is the stored
//! configuration's `plant.gravity` (9.81 m/s² if absent).

use crate::log_cmd::open_log;
use anyhow::{Context, Result, bail};
use clap::Args;
use pendubot_identify::rig::{RigIdentified, RigOptions, identify_rig};
use pendubot_identify::{IdentifyOptions, Recording, VelocitySource};
use pendubot_log::{LogContents, StateSample};
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct IdentifyArgs {
    /// The MCAP log of an excitation run (`pendubot sim --mode excite --log …` or the daemon).
    pub log: PathBuf,
    /// Print {"theta": {...}, "coulomb_nm": [...], "delay_s": ..., "fit": {...}} as JSON on
    /// stdout.
    #[arg(long)]
    pub json: bool,
    /// Put θ1..θ7 into the [plant] table of this TOML file, keeping the rest of it.
    #[arg(long, value_name = "PATH")]
    pub write: Option<PathBuf>,
    /// Read what precedes damage in a truncated file instead of failing.
    #[arg(long)]
    pub tolerant: bool,
}

const NAMES: [&str; 7] = [
    "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7",
];

/// γ from the stored configuration, if it has one.
fn stored_gravity(log: &LogContents) -> Option<f64> {
    let table: toml::Table = log.config_toml.as_deref()?.parse().ok()?;
    let g = table.get("plant")?.get("gravity")?;
    g.as_float().or_else(|| g.as_integer().map(|i| i as f64))
}

/// The longest run of states whose time steps are within 1 % of the median step: a log with
/// dropped samples is identified on its longest gap-free stretch, not refused.
pub fn longest_uniform_run(states: &[StateSample]) -> std::ops::Range<usize> {
    if states.len() < 3 {
        return 0..states.len();
    }
    let dts: Vec<f64> = states.windows(2).map(|w| w[1].t - w[0].t).collect();
    let mut sorted = dts.clone();
    sorted.sort_by(f64::total_cmp);
    let step = sorted[sorted.len() / 2];
    let (mut best, mut start) = (0..1, 0);
    for (i, dt) in dts.iter().enumerate() {
        if dt.is_nan() || (dt - step).abs() > 0.01 * step.abs() {
            start = i + 1;
        } else if i + 2 - start > best.len() {
            best = start..i + 2;
        }
    }
    best
}

/// The recording of eq. (3) from states: t, measured φ1 φ2, u; no logged velocities.
pub fn recording(states: &[StateSample]) -> Recording {
    Recording {
        t: states.iter().map(|s| s.t).collect(),
        phi1: states.iter().map(|s| s.phi_meas[0]).collect(),
        phi2: states.iter().map(|s| s.phi_meas[1]).collect(),
        u: states.iter().map(|s| s.u).collect(),
        velocities: None,
    }
}

/// The options used: the library's defaults, smoothed velocities, γ from the log.
pub fn options(log: &LogContents) -> IdentifyOptions {
    IdentifyOptions {
        gravity: stored_gravity(log).unwrap_or(9.81),
        velocity: VelocitySource::Smoothed,
        ..IdentifyOptions::default()
    }
}

fn to_json(id: &RigIdentified, samples: usize, duration_s: f64) -> serde_json::Value {
    let by_name = |v: &[f64; 7]| -> serde_json::Map<String, serde_json::Value> {
        NAMES
            .iter()
            .zip(v)
            .map(|(n, x)| (n.to_string(), serde_json::json!(x)))
            .collect()
    };
    serde_json::json!({
        "theta": by_name(&id.theta.to_array()),
        "theta_ci95": by_name(&id.theta_ci95),
        "gravity": id.theta.gravity,
        "coulomb_nm": id.coulomb_nm,
        "coulomb_ci95_nm": id.coulomb_ci95_nm,
        "delay_s": id.delay_s,
        "delay_ci95_s": id.delay_ci95_s,
        "fit": {
            "relative_residual": id.relative_residual,
            "r_squared": id.r_squared,
            "condition_number": id.condition_number,
            "at_bound": bound_names(id),
            "rows": id.rows,
            "residual_by_delay": id.residual_by_delay,
            "window_work_j": id.window_work_j,
        },
        "samples": samples,
        "duration_s": duration_s,
    })
}

/// The parameters the non-negativity constraint holds at zero, by name.
fn bound_names(id: &RigIdentified) -> Vec<&'static str> {
    NAMES
        .iter()
        .chain(&["coulomb1", "coulomb2"])
        .zip(id.at_bound)
        .filter(|(_, b)| *b)
        .map(|(n, _)| *n)
        .collect()
}

pub fn run(args: &IdentifyArgs) -> Result<()> {
    let (id, json) = identify_log(&args.log, args.tolerant, !args.json)?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&json)?);
    } else {
        print_text(&id, &args.log)?;
    }
    if let Some(path) = &args.write {
        write_plant(path, &id)?;
        errln!("wrote θ1..θ7 into [plant] of {}", path.display());
    }
    Ok(())
}

/// θ, friction and delay identified from the excitation log at `path`, and their JSON (the
/// keys of `identify --json`); `progress` says what it reads on stderr.
pub fn identify_log(
    path: &Path,
    tolerant: bool,
    progress: bool,
) -> Result<(RigIdentified, serde_json::Value)> {
    let log = open_log(path, tolerant)?;
    let run = longest_uniform_run(&log.states);
    if run.len() < log.states.len() {
        errln!(
            "warning: the state stream has gaps (dropped samples); using its longest gap-free stretch, {:.3} s .. {:.3} s ({} of {} states)",
            log.states[run.start].t,
            log.states[run.end - 1].t,
            run.len(),
            log.states.len()
        );
    }
    let data = recording(&log.states[run]);
    let opts = RigOptions {
        base: options(&log),
        ..RigOptions::default()
    };
    let samples = data.t.len();
    let duration_s = data.t.last().copied().unwrap_or(0.0) - data.t.first().copied().unwrap_or(0.0);
    if progress {
        errln!(
            "identifying from {} states ({duration_s:.2} s) of {}…",
            samples,
            path.display()
        );
    }
    let id = identify_rig(&data, &opts).with_context(|| {
        format!(
            "identifying θ from {} (it needs the log of an excitation run: `pendubot sim --mode excite` or the daemon's excitation mode, 15 s)",
            path.display()
        )
    })?;
    if id.theta.to_array().iter().any(|x| !x.is_finite()) {
        bail!("identification gave a non-finite θ: {:?}", id.theta);
    }
    let mut json = to_json(&id, samples, duration_s);
    json["motion_rad"] = serde_json::json!([spread(&data.phi1), spread(&data.phi2)]);
    Ok((id, json))
}

/// The largest minus the smallest of `v` (0 when empty): how far a joint moved.
fn spread(v: &[f64]) -> f64 {
    let (lo, hi) = v
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if hi >= lo { hi - lo } else { 0.0 }
}

fn print_text(id: &RigIdentified, path: &Path) -> Result<()> {
    outln!(
        "θ identified from {} ({} windows), with 95 % intervals:",
        path.display(),
        id.rows
    );
    for ((name, x), ci) in NAMES.iter().zip(id.theta.to_array()).zip(id.theta_ci95) {
        outln!("  {name} = {x:.6} ± {ci:.6}");
    }
    outln!("  gravity = {} (given, not identified)", id.theta.gravity);
    let ([c1, c2], [e1, e2]) = (id.coulomb_nm, id.coulomb_ci95_nm);
    outln!("Coulomb friction: joint 1 {c1:.4} ± {e1:.4} N·m, joint 2 {c2:.4} ± {e2:.4} N·m");
    outln!(
        "loop delay (command to measured motion): {:.2} ± {:.2} ms",
        1e3 * id.delay_s,
        1e3 * id.delay_ci95_s
    );
    outln!(
        "fit: relative residual {:.3e}, R² {:.6}, condition number {:.1}",
        id.relative_residual,
        id.r_squared,
        id.condition_number
    );
    let bound = bound_names(id);
    if bound.iter().any(|n| n.starts_with("theta")) {
        outln!(
            "warning: held at zero by the non-negativity constraint: {} (too little excitation or a wrong model?)",
            bound.join(", ")
        );
    }
    Ok(())
}

/// Sets `plant.theta1..theta7` in a TOML file (the rest of it untouched).
pub fn write_plant(path: &Path, id: &RigIdentified) -> Result<()> {
    let keys: Vec<String> = NAMES.iter().map(|n| format!("plant.{n}")).collect();
    let items: Vec<(&str, toml_edit::Item)> = keys
        .iter()
        .zip(id.theta.to_array())
        .map(|(k, x)| (k.as_str(), toml_edit::value(x)))
        .collect();
    pendubot_config::update_file(path, &items)
        .with_context(|| format!("writing θ into {}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_takes_the_measured_angles_not_the_estimate() {
        let s = StateSample {
            t: 0.5,
            x_hat: [9.0, 9.0, 9.0, 9.0],
            phi_meas: [0.1, 0.2],
            u: 0.3,
            ..StateSample::default()
        };
        let log = LogContents {
            states: vec![s],
            config_toml: Some("[plant]\ngravity = 9.8\n".into()),
            ..LogContents::default()
        };
        let r = recording(&log.states);
        assert_eq!((r.t[0], r.phi1[0], r.phi2[0], r.u[0]), (0.5, 0.1, 0.2, 0.3));
        assert!(r.velocities.is_none());
        assert_eq!(options(&log).gravity, 9.8);
        assert_eq!(options(&LogContents::default()).gravity, 9.81);
    }

    #[test]
    fn the_longest_gap_free_stretch_is_used() {
        let at = |t: f64| StateSample {
            t: t * 5e-4,
            ..StateSample::default()
        };
        // 0..=3, a gap, 10..=16, a gap, 20..=21.
        let ts = [0, 1, 2, 3, 10, 11, 12, 13, 14, 15, 16, 20, 21];
        let s: Vec<_> = ts.iter().map(|&t| at(f64::from(t))).collect();
        assert_eq!(longest_uniform_run(&s), 4..11);
        let uniform: Vec<_> = (0..50).map(|t| at(f64::from(t))).collect();
        assert_eq!(longest_uniform_run(&uniform), 0..50);
        assert_eq!(longest_uniform_run(&uniform[..2]), 0..2);
    }
}
