//! The disk fills during a run (a tmpfs as `log.dir` with room for the file's head and about
//! two seconds of samples): logging stops with an error in
//! the journal and "logging stopped" in STATUS, the file written so far stays readable, and
//! `log.on_failure` decides whether the loop goes on controlling or stops safely. Exit code 4
//! says the log is incomplete. Needs root (to mount the tmpfs), as the tests run in CI.

use std::process::Command;

use pendubot_log::{ReadOptions, read_log_with};

use super::Fixture;
use super::process::{Daemon, turn};

/// A small tmpfs, unmounted when dropped.
struct SmallDisk(std::path::PathBuf);

impl SmallDisk {
    /// Room for the file's head (mostly the stored configuration, `head` bytes) and about
    /// two seconds of samples.
    fn new(at: std::path::PathBuf, head: usize) -> SmallDisk {
        std::fs::create_dir_all(&at).unwrap();
        // About 25 bytes a state sample since issue 21 (44 before): 100 KiB ≈ 2 s at 2 kHz.
        let kib = head / 1024 + 100;
        let st = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={kib}k,mode=0750"),
                "tmpfs",
            ])
            .arg(&at)
            .status()
            .expect("mount runs");
        assert!(
            st.success(),
            "cannot mount a tmpfs at {} (root needed)",
            at.display()
        );
        SmallDisk(at)
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
    }
}

/// Periods run plus deadlines skipped (a loaded machine skips some): the loop's time, in
/// periods.
fn loop_periods(stderr: &str) -> u64 {
    let line = stderr
        .lines()
        .find(|l| l.contains("loop stopped"))
        .unwrap_or_else(|| panic!("{stderr}"));
    let field = |k: &str| -> u64 {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(k))
            .unwrap()
            .parse()
            .unwrap()
    };
    field("periods=") + field("skipped=")
}

/// Mounting needs root; elsewhere (a developer's `cargo test` as a user) these tests say so
/// loudly and do not run. CI runs as root.
fn have_root() -> bool {
    // SAFETY: geteuid has no preconditions and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        eprintln!("SKIPPED: the disk-full tests need root to mount a tmpfs");
    }
    root
}

fn run(on_failure: &str) -> (Option<i32>, String, Vec<String>, pendubot_log::LogContents) {
    let f = Fixture::new();
    let head = f.load(&[]).resolved_toml.len();
    let disk = SmallDisk::new(f.dir.path().join("small"), head);
    let set = format!("log.on_failure=\"{on_failure}\"");
    let mut d = Daemon::start_in(&f, &disk.0, &["--duration", "6", "--set", &set]);
    let (code, stderr) = d.wait();
    let file = std::fs::read_dir(&disk.0)
        .unwrap()
        .map(|e| e.unwrap().path())
        // The directory also holds the instance lock file.
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let log = read_log_with(&file, ReadOptions { tolerant: true })
        .unwrap_or_else(|e| panic!("the file written before the disk filled reads: {e}"));
    (code, stderr, d.seen.clone(), log)
}

#[test]
fn a_full_disk_stops_logging_and_the_loop_goes_on_controlling() {
    if !have_root() {
        return;
    }
    let _turn = turn();
    let (code, stderr, notes, log) = run("continue");
    assert_eq!(code, Some(4), "{stderr}");
    assert!(
        stderr.contains("ERROR") && stderr.contains("logging stopped: writing log file"),
        "{stderr}"
    );
    assert!(stderr.to_lowercase().contains("no space left"), "{stderr}");
    assert!(
        notes
            .iter()
            .any(|n| n.starts_with("STATUS=") && n.contains("logging stopped")),
        "{notes:?}"
    );
    // The loop ran its 6 s (12 000 periods) although the log ended early.
    let periods = loop_periods(&stderr);
    assert!(periods >= 11_900, "{periods} periods");
    assert!(
        !log.states.is_empty() && (log.states.len() as u64) < periods / 2,
        "{} states",
        log.states.len()
    );
    eprintln!(
        "continue: {periods} periods, {} states on disk, damage {:?}",
        log.states.len(),
        log.damage
    );
}

#[test]
fn a_full_disk_with_on_failure_stop_stops_safely() {
    if !have_root() {
        return;
    }
    let _turn = turn();
    let (code, stderr, _notes, log) = run("stop");
    assert_eq!(code, Some(4), "{stderr}");
    assert!(stderr.contains("logging stopped"), "{stderr}");
    assert!(
        stderr.contains("stopping safely with zero torque"),
        "{stderr}"
    );
    // Issue 23, row 18: the stop was reported as `loop stopped: Signal`, `stopping signal=0`.
    assert!(
        stderr.contains("loop stopped: logging stopped (log.on_failure = \"stop\")")
            && !stderr.contains("signal=0"),
        "{stderr}"
    );
    let periods = loop_periods(&stderr);
    assert!(
        periods < 11_000,
        "the loop stopped early: {periods} periods"
    );
    assert!(!log.states.is_empty());
}
