//! What the commands share: the configuration options (`--config`, `--set`) and the rule for a
//! flag that contradicts them, the progress bar, the error types that choose the exit code,
//! and the stdout/stderr writers that never panic.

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
        let config = pendubot_config::load(&self.config, &overrides, schedules)?;
        for w in &config.warnings {
            err_line(format_args!("warning: {w}"));
        }
        Ok(config)
    }

    /// The last `--set KEY=…` of `key` (dotted), as typed; the one that takes effect.
    pub fn set_of(&self, key: &str) -> Option<&str> {
        self.set
            .iter()
            .rev()
            .find(|s| Override::parse(s).is_ok_and(|o| o.key.join(".") == key))
            .map(String::as_str)
    }
}

/// The one rule for a command-line flag and a configuration key that say different things
/// (`sim --live` and `live.enabled = false`, `sim --seed` and `--set sim.seed`): the flag
/// wins, and this warning on stderr names both — the key's `--set` when one set it, else
/// the configuration file. See docs/cli.md.
pub fn warn_flag_wins(flag: &str, key: &str, config: &ConfigArgs) {
    let origin = match config.set_of(key) {
        Some(set) => format!("--set {set}"),
        None => format!("{key} of {}", config.config.display()),
    };
    err_line(format_args!(
        "warning: {flag} wins over {origin} (a command-line flag overrides the configuration)"
    ));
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

/// Whether `e` is a write to a reader that went away (`EPIPE`: `| head`), on stdout or on a
/// path to it (`/dev/stdout`, a FIFO): `main` ends quietly with exit 0.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    let pipe = |io: &std::io::Error| io.kind() == std::io::ErrorKind::BrokenPipe;
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some_and(pipe)
            || c.downcast_ref::<StdoutError>().is_some_and(|s| pipe(&s.0))
    })
}

/// `e` and its causes, `: `-separated, each cause once: a cause whose text an outer message
/// already quotes (a library error that prints its source too) is not repeated.
pub fn error_text(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}

/// Writes one line to stdout; a closed or full stdout is an error (never a panic): `main`
/// ends quietly with exit 0 on a broken pipe, and with exit 1 on any other write error.
pub fn out_line(args: std::fmt::Arguments<'_>) -> Result<()> {
    use std::io::Write;
    if let Some(r) = redirected(|f| f.write_fmt(args).and_then(|()| f.write_all(b"\n"))) {
        return r.map_err(|e| anyhow::Error::new(StdoutError(e)));
    }
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .map_err(|e| anyhow::Error::new(StdoutError(e)))
}

/// Writes one line to stderr; a closed or full stderr loses it, never panics.
pub fn err_line(args: std::fmt::Arguments<'_>) {
    use std::io::Write;
    if redirected(|f| writeln!(f, "{args}")).is_none() {
        let _ = writeln!(std::io::stderr(), "{args}");
    }
}

/// Where [`out_line`] and [`err_line`] write while a [`Transcript`] is open.
static TRANSCRIPT: std::sync::Mutex<Option<std::fs::File>> = std::sync::Mutex::new(None);

/// `write` on the open transcript, if there is one.
fn redirected(
    write: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Option<std::io::Result<()>> {
    let mut t = TRANSCRIPT.lock().unwrap_or_else(|p| p.into_inner());
    t.as_mut().map(write)
}

/// While it lives, the commands' stdout and stderr lines go to a file instead (`commission`
/// keeps each step's full output beside its one-line result).
pub struct Transcript(());

impl Transcript {
    /// Sends the lines to `file` (appended) until the transcript is dropped.
    pub fn to(file: &std::path::Path) -> std::io::Result<Transcript> {
        let f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(file)?;
        *TRANSCRIPT.lock().unwrap_or_else(|p| p.into_inner()) = Some(f);
        Ok(Transcript(()))
    }
}

impl Drop for Transcript {
    fn drop(&mut self) {
        *TRANSCRIPT.lock().unwrap_or_else(|p| p.into_inner()) = None;
    }
}

/// Where a command's lines for people go: stdout, or stderr while stdout carries a document
/// (`bench --json -`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lines {
    /// Stdout (its errors as [`out_line`]'s).
    Stdout,
    /// Stderr (never an error).
    Stderr,
}

impl Lines {
    /// Writes one line.
    pub fn line(self, args: std::fmt::Arguments<'_>) -> Result<()> {
        match self {
            Lines::Stdout => out_line(args),
            Lines::Stderr => {
                err_line(args);
                Ok(())
            }
        }
    }

    /// Writes `text` as it is (its own newlines).
    pub fn text(self, text: &str) -> Result<()> {
        use std::io::Write;
        if let Some(r) = redirected(|f| f.write_all(text.as_bytes())) {
            return r.map_err(|e| anyhow::Error::new(StdoutError(e)));
        }
        match self {
            Lines::Stdout => std::io::stdout()
                .write_all(text.as_bytes())
                .map_err(|e| anyhow::Error::new(StdoutError(e))),
            Lines::Stderr => {
                let _ = std::io::stderr().write_all(text.as_bytes());
                Ok(())
            }
        }
    }
}

/// `outln!` to a [`Lines`]: `sayln!(lines, "…", …)`.
macro_rules! sayln {
    ($lines:expr, $($t:tt)*) => { $lines.line(format_args!($($t)*))? };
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

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    /// A library error that prints its source in its own message, as `pendubot_log`'s
    /// `WriterError::Write` does.
    #[derive(Debug)]
    struct Quoting(std::io::Error);

    impl std::fmt::Display for Quoting {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "writing log file x.mcap failed: {}", self.0)
        }
    }

    impl std::error::Error for Quoting {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn an_error_prints_each_cause_once() {
        let io = std::io::Error::other("File too large (os error 27)");
        let e = anyhow::Error::new(Quoting(io)).context("finishing the MCAP log");
        assert_eq!(
            error_text(&e),
            "finishing the MCAP log: writing log file x.mcap failed: File too large (os error 27)"
        );
        let e: anyhow::Error = Err::<(), _>(std::io::Error::other("disk full"))
            .context("writing a.csv")
            .unwrap_err();
        assert_eq!(error_text(&e), "writing a.csv: disk full");
    }

    #[test]
    fn a_broken_pipe_is_found_behind_a_file_name_or_on_stdout() {
        let pipe = || std::io::Error::from(std::io::ErrorKind::BrokenPipe);
        let on_path = anyhow::Error::new(pipe()).context("writing /dev/stdout");
        assert!(is_broken_pipe(&on_path));
        assert!(is_broken_pipe(&anyhow::Error::new(StdoutError(pipe()))));
        let full = anyhow::Error::new(std::io::Error::from(std::io::ErrorKind::StorageFull));
        assert!(!is_broken_pipe(&full.context("writing x.csv")));
    }
}
