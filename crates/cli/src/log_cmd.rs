//! `pendubot log info` and `pendubot log export`: what a log holds, and its states as CSV.
//! Also [`open_log`], the one place the CLI reads a log (shared with `identify` and `plot`),
//! so every command reports a bad file the same way.

use crate::output::{self, Output};
use anyhow::{Result, bail};
use clap::Subcommand;
use pendubot_log::{LogContents, ReadOptions, StateSample, read_log_with};
use std::path::{Path, PathBuf};

#[derive(Subcommand, Debug)]
pub enum LogCommand {
    /// Topics, message counts, duration, drops, mode changes and the stored configuration; for
    /// a directory, its log files (every run's rotated parts) with their time ranges.
    Info {
        /// The MCAP log, or a directory of logs.
        log: PathBuf,
        /// Read what precedes damage in a truncated file instead of failing.
        #[arg(long)]
        tolerant: bool,
    },
    /// Write the `/pendubot/state` messages as CSV.
    Export {
        /// The MCAP log.
        log: PathBuf,
        /// The CSV file to write, or `-` for stdout.
        #[arg(long, value_name = "OUT.csv", value_parser = output::file_or_stdout)]
        csv: Output,
        /// Read what precedes damage in a truncated file instead of failing.
        #[arg(long)]
        tolerant: bool,
    },
}

pub fn run(cmd: &LogCommand) -> Result<()> {
    match cmd {
        LogCommand::Info { log, tolerant } => info(log, *tolerant),
        LogCommand::Export { log, csv, tolerant } => export(log, csv, *tolerant),
    }
}

/// Reads a pendubot log; a file with no state message is an error (nothing to work on).
pub fn open_log(path: &Path, tolerant: bool) -> Result<LogContents> {
    let log = read_any(path, tolerant)?;
    if log.states.is_empty() {
        bail!(
            "{} has no /pendubot/state messages: nothing to read (a run stopped before its first period)",
            path.display()
        );
    }
    Ok(log)
}

/// Reads a pendubot log, which may hold no state at all (a run stopped before its first
/// period); damage is reported on stderr in tolerant mode.
fn read_any(path: &Path, tolerant: bool) -> Result<LogContents> {
    let log = read_log_with(path, ReadOptions { tolerant }).map_err(|e| {
        let hint = if matches!(e, pendubot_log::ReadError::Damaged { .. }) {
            " (pass --tolerant to use what precedes the damage)"
        } else {
            ""
        };
        anyhow::Error::new(e).context(format!("reading log {}{hint}", path.display()))
    })?;
    if let Some(d) = &log.damage {
        errln!(
            "warning: {} is damaged ({d}); using the {} state messages before the damage",
            path.display(),
            log.states.len()
        );
    }
    Ok(log)
}

/// The CSV header of a state, as `pendubot sim --log X.csv` writes it.
pub const CSV_HEADER: &str =
    "t,phi1_hat,dphi1_hat,phi2_hat,dphi2_hat,phi1,phi2,u,q,p,tau,v_u,v_r,w_r";

/// One CSV line of a state (no newline), matching [`CSV_HEADER`].
pub fn csv_line(s: &StateSample) -> String {
    format!(
        "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
        s.t,
        s.x_hat[0],
        s.x_hat[1],
        s.x_hat[2],
        s.x_hat[3],
        s.phi_meas[0],
        s.phi_meas[1],
        s.u,
        s.q,
        s.p,
        s.tau,
        s.v_u,
        s.v_r,
        s.w_r
    )
}

fn export(path: &Path, out: &Output, tolerant: bool) -> Result<()> {
    if out.is_file(path) {
        return Err(crate::common::usage(format!(
            "--csv {}: that is the log itself; give another file",
            out.name()
        )));
    }
    let log = open_log(path, tolerant)?;
    let mut w = out.create()?;
    w.line(CSV_HEADER)?;
    for s in &log.states {
        w.line(&csv_line(s))?;
    }
    w.finish()?;
    errln!("wrote {} states to {}", log.states.len(), out.name());
    Ok(())
}

/// Periods missing from the state stream: steps longer than 1.5 median steps, in periods.
fn missing_periods(states: &[StateSample]) -> (f64, u64) {
    let mut dts: Vec<f64> = states.windows(2).map(|w| w[1].t - w[0].t).collect();
    if dts.is_empty() {
        return (0.0, 0);
    }
    let mut sorted = dts.clone();
    sorted.sort_by(f64::total_cmp);
    let step = sorted[sorted.len() / 2];
    if step <= 0.0 {
        return (step, 0);
    }
    let missing = dts
        .drain(..)
        .filter(|dt| *dt > 1.5 * step)
        .map(|dt| (dt / step).round() as u64 - 1)
        .sum();
    (step, missing)
}

/// A few facts of the stored configuration, one `key = value` per line.
pub fn config_facts(toml_text: &str) -> Vec<String> {
    let Ok(v) = toml_text.parse::<toml::Table>() else {
        return vec!["(the stored configuration does not parse as TOML)".into()];
    };
    let mut out = Vec::new();
    let get = |path: &str| -> Option<&toml::Value> {
        let mut cur: Option<&toml::Value> = None;
        for (i, part) in path.split('.').enumerate() {
            cur = if i == 0 {
                v.get(part)
            } else {
                cur?.as_table()?.get(part)
            };
        }
        cur
    };
    if let Some(plant) = get("plant").and_then(|p| p.as_table()) {
        let theta: Vec<String> = plant.iter().map(|(k, x)| format!("{k} = {x}")).collect();
        out.push(format!("plant (controller's θ): {}", theta.join(", ")));
    }
    if let Some(sim_plant) = get("sim.plant").and_then(|p| p.as_table())
        && !sim_plant.is_empty()
    {
        let theta: Vec<String> = sim_plant
            .iter()
            .map(|(k, x)| format!("{k} = {x}"))
            .collect();
        out.push(format!("sim.plant (true plant): {}", theta.join(", ")));
    }
    for key in [
        "board.kind",
        "rt.period_us",
        "sim.encoder_counts_per_rev",
        "sim.seed",
    ] {
        if let Some(x) = get(key) {
            out.push(format!("{key} = {x}"));
        }
    }
    out
}

fn info(path: &Path, tolerant: bool) -> Result<()> {
    if path.is_dir() {
        return crate::log_dir::info_dir(path);
    }
    // A log of a run stopped before its first period (`--duration 0`, an early SIGTERM) holds
    // no state: `info` still describes it.
    let log = read_any(path, tolerant)?;
    let first = log.states.first().map_or(0.0, |s| s.t);
    let last = log.states.last().map_or(0.0, |s| s.t);
    let (step, missing) = missing_periods(&log.states);
    outln!("log {}", path.display());
    outln!(
        "  file: {}",
        match (&log.damage, log.summary_present) {
            (Some(d), _) => format!("damaged, read up to the damage ({d})"),
            (None, true) => "complete (summary present)".into(),
            (None, false) => "no summary section (not finished cleanly)".into(),
        }
    );
    outln!(
        "  size: {} bytes, {} (all topics; messages in {})",
        log.file_bytes,
        log.bytes_per_state()
            .map_or("no state samples".to_string(), |b| format!(
                "{b:.1} bytes per state sample"
            )),
        if log.state_encoding.is_empty() {
            "?"
        } else {
            log.state_encoding.as_str()
        }
    );
    outln!(
        "  duration: {:.3} s ({first:.3} s .. {last:.3} s), period {:.1} µs",
        last - first,
        step * 1e6
    );
    outln!("  topics (messages):");
    for (topic, n) in [
        ("/pendubot/state", log.states.len() as u64),
        ("/pendubot/mode", log.modes.len() as u64),
        ("/pendubot/timing", log.timings.len() as u64),
        ("/pendubot/scene", log.scene_messages),
        ("/log", log.logs.len() as u64),
    ] {
        outln!("    {topic:<18} {n}");
    }
    let drops = log.timings.iter().map(|t| t.drops).max().unwrap_or(0);
    let overruns: u64 = log.timings.iter().map(|t| t.overruns).sum();
    let skipped: u64 = log.timings.iter().map(|t| t.skipped).sum();
    outln!(
        "  drops: {drops} (reported by /pendubot/timing); {missing} periods missing from the state stream; {overruns} overruns"
    );
    // Why periods are missing: a late wake-up skips the deadlines it overslept (no sample is
    // taken for them), and a drop loses a sample between the loop and the file.
    outln!(
        "  periods skipped by late wake-ups: {skipped} (reported by /pendubot/timing); missing − skipped − drops = {}",
        missing as i64 - skipped as i64 - drops as i64
    );
    outln!("  mode changes: {}", log.modes.len());
    for m in &log.modes {
        // A q the supervisor does not have (a damaged or foreign log) is named as such.
        let name = pendubot_control::Mode::name_of(m.to_q, m.p);
        outln!(
            "    {:9.3} s  q {:>2} -> {:>2}  p = {}  {name:<24} ({})",
            m.t,
            m.from_q,
            m.to_q,
            m.p,
            m.reason
        );
    }
    let warnings: Vec<_> = log
        .logs
        .iter()
        .filter(|l| l.level != pendubot_log::Level::Info)
        .collect();
    if !warnings.is_empty() {
        outln!("  warnings and faults: {}", warnings.len());
        for l in warnings.iter().take(10) {
            outln!("    {:?}: {}", l.level, l.message);
        }
    }
    match &log.config_toml {
        Some(c) => {
            outln!("  configuration (stored in the file):");
            for f in config_facts(c) {
                outln!("    {f}");
            }
        }
        None => outln!("  configuration: not stored in the file"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64) -> StateSample {
        StateSample {
            t,
            ..StateSample::default()
        }
    }

    #[test]
    fn missing_periods_counts_the_gaps_in_periods() {
        let s: Vec<_> = [0.0, 1.0, 2.0, 5.0, 6.0, 8.0]
            .iter()
            .map(|t| at(*t * 5e-4))
            .collect();
        let (step, missing) = missing_periods(&s);
        assert!((step - 5e-4).abs() < 1e-12);
        assert_eq!(missing, 3);
    }

    #[test]
    fn config_facts_names_the_plant_and_the_true_plant() {
        let f = config_facts(
            "[plant]\ntheta1 = 0.03\n[sim]\nseed = 4\n[sim.plant]\ntheta4 = 0.2\n[rt]\nperiod_us = 500\n",
        );
        assert!(f.iter().any(|l| l.contains("theta1 = 0.03")), "{f:?}");
        assert!(
            f.iter()
                .any(|l| l.contains("sim.plant") && l.contains("theta4 = 0.2"))
        );
        assert!(f.iter().any(|l| l == "rt.period_us = 500"));
        assert_eq!(config_facts("= nope").len(), 1);
    }

    #[test]
    fn csv_line_has_one_field_per_header_column() {
        let n = CSV_HEADER.split(',').count();
        assert_eq!(csv_line(&at(1.0)).split(',').count(), n);
    }
}
