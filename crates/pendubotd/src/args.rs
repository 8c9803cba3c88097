//! The daemon's command line: what the loop runs, for how long, where it logs, and the test
//! and benchmark switches.

use clap::{Parser, ValueEnum};
use std::path::PathBuf;

/// The longest `--duration` or `--bench-latency`, s (about 116 days; omit `--duration` to run
/// until a signal).
pub const MAX_DURATION_S: f64 = 1e7;

/// What the loop runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RunMode {
    /// The hybrid swing-up controller.
    Hybrid,
    /// The open-loop identification excitation (`[excite]`).
    Excite,
}

/// The command line.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "pendubotd",
    version,
    about = "The pendubot's real-time controller daemon"
)]
pub struct Args {
    /// The main configuration file.
    #[arg(long, value_name = "PATH")]
    pub config: PathBuf,
    /// Override a configuration key (VALUE is a TOML value), e.g. `rt.require_realtime=false`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Stop cleanly after this many seconds, 0..=1e7 (default: run until a stop signal).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// What the loop runs.
    #[arg(long, value_enum, default_value = "hybrid")]
    pub mode: RunMode,
    /// Write the MCAP log here instead of `log.dir`.
    #[arg(long, value_name = "DIR")]
    pub log_dir: Option<PathBuf>,
    /// Sim board only: a torque pulse `T:JOINT:TORQUE:DURATION` (s from the start, joint 1 or 2,
    /// N·m, s) on the simulated plant, e.g. a knock for a soak test; may be repeated.
    #[arg(long, value_name = "T:JOINT:TORQUE:DURATION")]
    pub disturb: Vec<String>,
    /// Benchmark: run for S seconds, then print the loop's wake-up latency and compute time
    /// (and the log's size per sample) as one JSON object on stdout; S in 0..=1e7.
    #[arg(long, value_name = "S")]
    pub bench_latency: Option<f64>,
    /// Test only: the planner thread panics at its N-th wake-up (the supervision test).
    #[arg(long, value_name = "N", hide = true)]
    pub test_kill_planner_after: Option<u64>,
    /// Test only: the loop panics at this control period (the panic-safety test on a board).
    #[arg(long, value_name = "K", hide = true)]
    pub test_panic_at: Option<u64>,
}
