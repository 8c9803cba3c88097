//! Regression tests of issue 23 ("Hardening, second round"), the daemon's rows, each named
//! after what broke: lock files that followed a symbolic link (row 3), signals that killed the
//! daemon in its first millisecond (row 4), a log directory removed during the run (row 17),
//! and a `log.on_failure = "stop"` stop reported as a signal (row 18). Row 14 (the live view's
//! flood) is in `live`.

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use pendubot_log::{ReadOptions, read_log, read_log_with};

use super::Fixture;
use super::process::{Daemon, command, missing_library_board, turn};

// ---- Row 3: the locks follow no link. ----

/// A victim file beside the fixture, as in the repro.
fn victim(f: &Fixture) -> std::path::PathBuf {
    let v = f.dir.path().join("victim.txt");
    std::fs::write(&v, "precious\n").unwrap();
    v
}

#[test]
fn a_symlinked_log_dir_lock_is_refused_and_its_target_unchanged() {
    let _turn = turn();
    let f = Fixture::new();
    let victim = victim(&f);
    let lock = f.logs().join(".pendubotd.lock");
    std::os::unix::fs::symlink(&victim, &lock).unwrap();
    let mut d = Daemon::start(&f, &["--duration", "1"]);
    assert_refused_as_a_symlink(&mut d, &lock);
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
    assert!(f.log_files().is_empty(), "a log was begun");
}

/// The daemon exited 3 naming `lock` as a symbolic link; returns its stderr.
fn assert_refused_as_a_symlink(d: &mut Daemon, lock: &std::path::Path) -> String {
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "the lock file {} is a symbolic link",
            lock.display()
        )),
        "{stderr}"
    );
    stderr
}

/// Removes a board lock path when dropped (the board lock directory is shared).
struct Remove(std::path::PathBuf);

impl Drop for Remove {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[test]
fn a_symlinked_board_lock_is_refused_and_its_target_unchanged() {
    let _turn = turn();
    let f = Fixture::new();
    // A card of this test alone: the board lock directory (/run/lock) is the machine's.
    let card = format!("pendubotd-test-symlinked-lock-{}", std::process::id());
    let board = missing_library_board(10.0).replace("pendubotd-test-missing-library", &card);
    f.edit("kind = \"sim\"", &board);
    let name = pendubotd::instance::board_lock_name(&f.load(&[])).unwrap();
    let lock = pendubotd::instance::board_lock_dir().join(format!("pendubotd-{name}.lock"));
    let _ = std::fs::remove_file(&lock);
    let victim = victim(&f);
    std::os::unix::fs::symlink(&victim, &lock).unwrap();
    let _cleanup = Remove(lock.clone());
    let mut d = Daemon::start(&f, &["--duration", "1"]);
    let stderr = assert_refused_as_a_symlink(&mut d, &lock);
    // Refused at the lock, before the board's library is even looked for.
    assert!(!stderr.contains("libhil"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "precious\n");
}

// ---- Row 4: signals from the first instruction. ----

/// Bit `sig` of the hexadecimal mask `key` (`SigBlk`, `SigIgn`, `SigCgt`) in
/// `/proc/PID/status`; false if the process or the line is gone.
fn mask_has(status: &str, key: &str, sig: Signal) -> bool {
    status
        .lines()
        .find_map(|l| l.strip_prefix(key)?.strip_prefix(':'))
        .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
        .is_some_and(|m| m & (1 << (sig as i32 - 1)) != 0)
}

/// Whether the daemon's own code has taken `sig` over: blocked (its first instruction,
/// `signals::block`), ignored or caught (`signals::install`). Before that, the kernel's
/// `execve` and the dynamic loader run, and a signal takes its default action in any program.
fn taken_over(pid: u32, sig: Signal) -> bool {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    ["SigBlk", "SigIgn", "SigCgt"]
        .iter()
        .any(|k| mask_has(&status, k, sig))
}

/// A small random generator (xorshift64*), seeded from the clock; the seed is printed.
struct Rng(u64);

impl Rng {
    fn new() -> Rng {
        let seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
            | 1;
        eprintln!("random instants: seed {seed}");
        Rng(seed)
    }

    /// Uniform in [0, 1).
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// What one run of [`signal_at`] gave.
#[derive(Debug)]
enum Outcome {
    /// Exit 0; the log, if one was begun, is complete.
    Clean { log: bool },
    /// Killed by the signal, sent this long after the spawn, before the daemon's first
    /// instruction.
    BeforeFirstInstruction(Duration),
}

/// Spawns the daemon (`extra` arguments, its own log directory `logs`), sends `sig` `after`
/// the spawn, and checks the end: exit 0 and every log file complete (strictly readable with
/// its summary), or death by `sig` sent before the daemon's code had taken the signal over.
fn signal_at(f: &Fixture, logs: &Path, extra: &[&str], sig: Signal, after: Duration) -> Outcome {
    let child = command(f, logs, extra).spawn().unwrap();
    let t0 = Instant::now();
    // Sleep most of the way, then yield (a busy wait would take the CPU the child needs on
    // this 2-core machine, and so lengthen its start).
    if let Some(d) = after.checked_sub(Duration::from_micros(200)) {
        std::thread::sleep(d);
    }
    while t0.elapsed() < after {
        std::thread::yield_now();
    }
    let taken = taken_over(child.id(), sig);
    let sent = t0.elapsed();
    kill(Pid::from_raw(child.id() as i32), sig).unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let at = format!("{sig:?} {} µs after the spawn", sent.as_micros());
    if out.status.signal() == Some(sig as i32) && !taken {
        return Outcome::BeforeFirstInstruction(sent);
    }
    assert_eq!(
        out.status.code(),
        Some(0),
        "{at}: {:?}\n{stderr}",
        out.status
    );
    let mut log = false;
    for e in std::fs::read_dir(logs).into_iter().flatten() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "mcap") {
            let l = read_log(&p).unwrap_or_else(|e| panic!("{at}: {}: {e}", p.display()));
            assert!(l.summary_present, "{at}: {}", p.display());
            log = true;
        }
    }
    Outcome::Clean { log }
}

/// `runs` runs of [`signal_at`] at random instants in 0..5 ms after the spawn, one after the
/// other; returns (clean exits with a log, clean exits without, deaths before the first
/// instruction).
fn storm(sig: Signal, runs: usize, extra: &[&str]) -> (usize, usize, usize) {
    let _turn = turn();
    let f = Fixture::new();
    let mut rng = Rng::new();
    let outcomes: Vec<Outcome> = (0..runs)
        .map(|i| {
            let after = Duration::from_secs_f64(5e-3 * rng.next());
            let logs = f.dir.path().join(format!("logs-{i}"));
            signal_at(&f, &logs, extra, sig, after)
        })
        .collect();
    let mut early: Vec<u128> = outcomes
        .iter()
        .filter_map(|o| match o {
            Outcome::BeforeFirstInstruction(sent) => Some(sent.as_micros()),
            Outcome::Clean { .. } => None,
        })
        .collect();
    early.sort_unstable();
    let with_log = outcomes
        .iter()
        .filter(|o| matches!(o, Outcome::Clean { log: true }))
        .count();
    let clean = outcomes.len() - early.len();
    eprintln!(
        "{sig:?} at random instants 0..5 ms after the spawn, {runs} runs: {clean} exits 0 \
         ({with_log} with a complete log, {} with none), {} before the daemon's first \
         instruction (sent at {early:?} µs)",
        clean - with_log,
        early.len()
    );
    (with_log, clean - with_log, early.len())
}

#[test]
fn sigterm_at_random_instants_of_the_first_5_ms_exits_0_with_a_complete_log_or_none() {
    // Row 4: a TERM in the first millisecond after exec took its default action (24 of 24
    // tries): killed, no log.
    let (with_log, without, _) = storm(Signal::SIGTERM, 200, &["--duration", "2"]);
    // Not vacuous: how many TERMs land before the first instruction depends on how soon the
    // child gets a CPU (on this loaded 2-core VM up to about 2 ms), but many reach its code.
    assert!(
        with_log + without >= 50,
        "only {} of 200 TERMs reached the daemon's code: the machine is too loaded to tell",
        with_log + without
    );
}

#[test]
fn sigusr1_at_random_instants_of_the_first_5_ms_is_ignored() {
    // Row 4: USR1 killed the daemon in 18 of 24 tries; it is ignored, so every run that
    // reaches the daemon's code runs its duration and finishes its log.
    let (with_log, without, _) = storm(Signal::SIGUSR1, 40, &["--duration", "0.2"]);
    assert_eq!(without, 0, "an ignored USR1 stopped a run");
    assert!(
        with_log >= 10,
        "only {with_log} of 40 USR1 reached the daemon's code"
    );
}

#[test]
fn the_signals_are_blocked_before_the_runtime_starts() {
    // Row 4: the handlers were installed first in `main`, after the Rust runtime's start-up
    // (which reads /proc/self/maps and installs its own handlers), about a millisecond after
    // exec. The block is now the program's first system call after the loader's.
    let Ok(out) = Command::new("strace")
        .args(["-qq", "-e", "trace=rt_sigprocmask,rt_sigaction,openat"])
        .arg(env!("CARGO_BIN_EXE_pendubotd"))
        .arg("--version")
        .output()
    else {
        eprintln!("SKIPPED: strace is not installed (apt-get install strace)");
        return;
    };
    let trace = String::from_utf8_lossy(&out.stderr);
    // The loader makes no signal call: the first is the program's own, and it comes before
    // the Rust runtime's start-up (which ignores SIGPIPE, reads /proc/self/maps, installs its
    // stack-overflow handlers).
    let own: Vec<&str> = trace
        .lines()
        .skip_while(|l| !l.starts_with("rt_sig"))
        .collect();
    let first = own.first().copied().unwrap_or_default();
    assert!(
        first.starts_with("rt_sigprocmask(SIG_BLOCK, [")
            && ["HUP", "INT", "QUIT", "USR1", "USR2", "TERM", "XFSZ"]
                .iter()
                .all(|s| first.contains(s)),
        "the first signal call: {first}\n{trace}"
    );
    // The runtime's first act is to ignore SIGPIPE; it comes after the block.
    assert!(
        own.iter()
            .skip(1)
            .any(|l| l.starts_with("rt_sigaction(SIGPIPE")),
        "{trace}"
    );
    let handler = own
        .iter()
        .position(|l| l.starts_with("rt_sigaction(SIGTERM, {sa_handler=0x"))
        .unwrap_or_else(|| panic!("{trace}"));
    let unblock = own
        .iter()
        .position(|l| l.starts_with("rt_sigprocmask(SIG_UNBLOCK") && l.contains("TERM"))
        .unwrap_or_else(|| panic!("{trace}"));
    assert!(handler < unblock, "unblocked before the handler:\n{trace}");
}

// ---- Row 17: the log directory removed during the run. ----

#[test]
fn a_log_directory_removed_during_the_run_is_reported_gone_with_exit_4() {
    let _turn = turn();
    let f = Fixture::new();
    let logs = f.dir.path().join("doomed");
    let mut d = Daemon::start_in(&f, &logs, &[]);
    d.wait_note("READY=1");
    let file = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    std::fs::remove_dir_all(&logs).unwrap();
    std::thread::sleep(Duration::from_millis(300));
    d.signal(Signal::SIGTERM);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(4), "{stderr}");
    assert!(
        stderr.contains(&format!("log file {} is gone", file.display())),
        "{stderr}"
    );
    assert!(!stderr.contains("log finished"), "{stderr}");
    // The stop itself was the safe one.
    assert!(
        stderr.contains("loop stopped: SIGTERM received"),
        "{stderr}"
    );
}

// ---- Row 18: a log failure's stop is reported as such. ----

#[test]
fn an_on_failure_stop_is_reported_as_the_log_failure_not_a_signal() {
    // A file size limit (`LimitFSIZE=`; SIGXFSZ is ignored, so writes fail with EFBIG) in
    // place of a full disk: no root needed. Room for the file's head and about two seconds.
    let _turn = turn();
    let f = Fixture::new();
    let limit = (f.load(&[]).resolved_toml.len() + 200 * 1024) as u64;
    let mut cmd = command(
        &f,
        &f.logs(),
        &["--duration", "6", "--set", "log.on_failure=\"stop\""],
    );
    // SAFETY: setrlimit is async-signal-safe and touches no memory of the parent.
    unsafe {
        cmd.pre_exec(move || {
            nix::sys::resource::setrlimit(nix::sys::resource::Resource::RLIMIT_FSIZE, limit, limit)
                .map_err(std::io::Error::from)
        });
    }
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(4), "{:?}\n{stderr}", out.status);
    assert!(stderr.contains("File too large"), "{stderr}");
    assert!(
        stderr.contains("stopping: logging stopped (log.on_failure = \"stop\")"),
        "{stderr}"
    );
    assert!(
        stderr.contains("loop stopped: logging stopped (log.on_failure = \"stop\")"),
        "{stderr}"
    );
    assert!(
        !stderr.contains("signal=0") && !stderr.contains("Requested"),
        "{stderr}"
    );
    let file = f.log_files().pop().unwrap();
    let log = read_log_with(&file, ReadOptions { tolerant: true }).unwrap();
    assert!(!log.states.is_empty());
}
