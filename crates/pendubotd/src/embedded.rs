//! The daemon's excitation run inside another process: how `pendubot commission` runs the
//! identification excitation on a hardware board (issue 22). It is the daemon's own
//! `--mode excite` ([`crate::run`]): the board and instance locks, the real-time loop thread,
//! the board's life cycle (the amplifier enabled after the first good read, zero torque and
//! the amplifier off on every way out), the safety monitor and the MCAP writer. A stop signal
//! (Ctrl-C) during it is the daemon's safe stop.
//!
//! What the daemon changes in its process is given back afterwards: the signal handlers
//! ([`signals::restore_defaults`]), the memory lock (`munlockall`) and the calling thread's CPU
//! affinity (the daemon moves it off the loop's core). No control socket and no live view are
//! served (`daemon.socket = ""`, `live.enabled = false`); one log file for the run
//! (`log.rotate_s = 3600`). The daemon's journal goes to the process's stderr
//! ([`crate::journal::init`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use nix::sched::{sched_getaffinity, sched_setaffinity};
use nix::unistd::Pid;

use crate::{Args, EXIT_OK, RunMode, signals};

/// Runs `[excite]` of `config` (with the overrides `set`) for `duration_s` on the board it
/// names, logging into the directory `log_dir` (created if missing); returns the log file.
pub fn excite(config: &Path, set: &[String], duration_s: f64, log_dir: &Path) -> Result<PathBuf> {
    std::fs::create_dir_all(log_dir).with_context(|| format!("creating {}", log_dir.display()))?;
    let mut set = set.to_vec();
    set.extend(
        [
            "daemon.socket=\"\"",
            "daemon.start=\"armed\"",
            "live.enabled=false",
            "log.rotate_s=3600",
        ]
        .map(String::from),
    );
    let args = Args {
        config: config.to_path_buf(),
        set,
        duration: Some(duration_s),
        mode: RunMode::Excite,
        log_dir: Some(log_dir.to_path_buf()),
        disturb: Vec::new(),
        bench_latency: None,
        test_kill_planner_after: None,
        test_panic_at: None,
    };
    // The daemon's journal on stderr (its warnings: a degraded real-time setup, the loop's end).
    crate::journal::init();
    let affinity = sched_getaffinity(Pid::from_raw(0)).ok();
    let result = crate::run(args);
    let sig = signals::received();
    let restored = signals::restore_defaults();
    // SAFETY: munlockall has no preconditions; without a lock it does nothing.
    unsafe { libc::munlockall() };
    if let Some(set) = affinity {
        let _ = sched_setaffinity(Pid::from_raw(0), &set);
    }
    restored.context("restoring the signal handlers after the excitation")?;
    if sig != 0 {
        bail!(
            "the excitation was interrupted by {}: stopped at zero torque, amplifier off",
            signals::name(sig)
        );
    }
    match result {
        Ok(EXIT_OK) => {}
        Ok(code) => bail!("the excitation's daemon run ended with exit code {code}"),
        Err(f) => return Err(f.error),
    }
    let mut logs: Vec<PathBuf> = std::fs::read_dir(log_dir)
        .with_context(|| format!("reading {}", log_dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    logs.sort();
    logs.pop()
        .ok_or_else(|| anyhow!("the excitation wrote no log into {}", log_dir.display()))
}
