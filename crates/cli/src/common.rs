//! Options every command that reads the configuration shares.

use anyhow::Result;
use clap::Args;
use pendubot_config::{Config, Override, ScheduleRequirement};
use std::path::PathBuf;

/// `--config PATH` and `--set KEY=VALUE`.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// The main configuration file.
    #[arg(long, default_value = "config/pendubot.toml")]
    pub config: PathBuf,
    /// Override a configuration key (VALUE is TOML), e.g. --set sim.plant.theta4=0.19.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// Loads and validates the configuration.
    pub fn load(&self, schedules: ScheduleRequirement) -> Result<Config> {
        let overrides = self
            .set
            .iter()
            .map(|s| Override::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(pendubot_config::load(&self.config, &overrides, schedules)?)
    }
}

/// A progress bar on stderr for long work (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg:>14} [{bar:40}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// A bad command-line argument found by the command itself (not by clap): exit code 2, like
/// clap's own usage errors and configuration errors.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// A usage error (exit 2) with this message.
pub fn usage(msg: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(UsageError(msg.into()))
}

/// The environment refused (a board that does not open, a device that is busy): exit code 3.
#[derive(Debug)]
pub struct Refused(pub String);

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Refused {}

/// Stdout could not be written (`| head` closed it, or `> /dev/full`).
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write to stdout: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

/// Writes one line to stdout; a closed or full stdout is an error (never a panic): `main`
/// ends quietly with exit 0 on a broken pipe, and with exit 1 on any other write error.
pub fn out_line(args: std::fmt::Arguments<'_>) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .map_err(|e| anyhow::Error::new(StdoutError(e)))
}

/// Writes one line to stderr; a closed or full stderr loses it, never panics.
pub fn err_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr(), "{args}");
}

/// `println!` that returns the write error with `?` instead of panicking (see [`out_line`]).
macro_rules! outln {
    () => { $crate::common::out_line(format_args!(""))? };
    ($($t:tt)*) => { $crate::common::out_line(format_args!($($t)*))? };
}

/// `eprintln!` that never panics (see [`err_line`]).
macro_rules! errln {
    ($($t:tt)*) => { $crate::common::err_line(format_args!($($t)*)) };
}
