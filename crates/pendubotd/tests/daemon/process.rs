//! The real `pendubotd` binary on the simulated board, in real time.
//!
//! What is honest to check on a shared 2-core machine (a VM whose other tenant may take the
//! core for longer than a period now and then): the sample count against the daemon's own
//! count of cycles (exact; "within 0.1 % of duration/T_s" with the duration measured by the
//! daemon's cycle count), and the span of the sample times — the loop's absolute deadlines
//! `k · T_s` — against samples plus the deadlines the runner reports as skipped (so no sample is
//! lost between loop and file, however loaded the machine). How many deadlines were skipped is
//! printed, not asserted; waits have generous timeouts that only guard against a hang.

use std::os::unix::net::UnixDatagram;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use pendubot_log::{ReadOptions, read_log, read_log_with};
use pendubot_runner::runtime::STOPPED_MESSAGE;

use super::{Fixture, TS};

const BIN: &str = env!("CARGO_BIN_EXE_pendubotd");

/// The daemon's command line as the tests run it (stdout to /dev/null, stderr piped), without
/// a notify socket: the fixture's configuration with the real-time setup optional, the live
/// view on a free port, a 1 s stall allowance, the log in `log_dir`, then `extra`.
pub(crate) fn command(f: &Fixture, log_dir: &std::path::Path, extra: &[&str]) -> Command {
    let mut c = Command::new(BIN);
    c.arg("--config")
        .arg(f.config())
        .args(["--set", "rt.require_realtime=false"])
        // The live view on a free loopback port (tests never take 8765).
        .args(["--set", "live.bind=\"127.0.0.1:0\""])
        // This shared VM's host takes the vCPU away for tens of ms at times: the tests
        // allow a 1 s gap between periods, so such a stall is not a fault. The stall test
        // sets its own gap (a later --set wins).
        .args(["--set", "rt.max_gap_ms=1000"])
        .arg("--log-dir")
        .arg(log_dir)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

/// A daemon started with a notify socket of our own.
pub(crate) struct Daemon {
    pub(crate) child: Child,
    notes: mpsc::Receiver<String>,
    pub(crate) seen: Vec<String>,
    _sock_dir: tempfile::TempDir,
}

impl Daemon {
    pub(crate) fn start(f: &Fixture, extra: &[&str]) -> Daemon {
        Daemon::start_in(f, &f.logs(), extra)
    }

    pub(crate) fn start_in(f: &Fixture, log_dir: &std::path::Path, extra: &[&str]) -> Daemon {
        Daemon::start_with_env(f, log_dir, extra, &[])
    }

    /// [`Daemon::start_in`] with extra environment variables (the stand-ins' hooks).
    pub(crate) fn start_with_env(
        f: &Fixture,
        log_dir: &std::path::Path,
        extra: &[&str],
        env: &[(&str, &str)],
    ) -> Daemon {
        let sock_dir = tempfile::tempdir().unwrap();
        let sock_path = sock_dir.path().join("notify");
        let sock = UnixDatagram::bind(&sock_path).unwrap();
        let (tx, notes) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 512];
            while let Ok(n) = sock.recv(&mut buf) {
                if tx
                    .send(String::from_utf8_lossy(&buf[..n]).into_owned())
                    .is_err()
                {
                    break;
                }
            }
        });
        let child = command(f, log_dir, extra)
            .env("NOTIFY_SOCKET", &sock_path)
            .env("WATCHDOG_USEC", "200000")
            .envs(env.iter().copied())
            .spawn()
            .unwrap();
        Daemon {
            child,
            notes,
            seen: Vec::new(),
            _sock_dir: sock_dir,
        }
    }

    /// Waits for a notify message starting with `prefix` (a hang guard of 60 s, not a timing
    /// assertion).
    pub(crate) fn wait_note(&mut self, prefix: &str) {
        let deadline = Instant::now() + Duration::from_secs(60);
        while !self.seen.iter().any(|m| m.starts_with(prefix)) {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.notes.recv_timeout(left) {
                Ok(m) => self.seen.push(m),
                Err(_) => {
                    let stderr = self.kill_and_stderr();
                    panic!(
                        "no {prefix} from the daemon; got {:?}; stderr:\n{stderr}",
                        self.seen
                    )
                }
            }
        }
    }

    /// [`Daemon::wait_note`], returning when the message arrived.
    pub(crate) fn wait_note_at(&mut self, prefix: &str) -> Instant {
        self.wait_note(prefix);
        Instant::now()
    }

    pub(crate) fn signal(&self, sig: Signal) {
        kill(Pid::from_raw(self.child.id() as i32), sig).unwrap();
    }

    fn kill_and_stderr(&mut self) -> String {
        let _ = self.child.kill();
        self.wait().1
    }

    /// Waits for the exit (hang guard 60 s); returns the exit code (None if killed) and stderr.
    pub(crate) fn wait(&mut self) -> (Option<i32>, String) {
        let deadline = Instant::now() + Duration::from_secs(60);
        let status = loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                break s;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!("the daemon did not exit");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        while let Ok(m) = self.notes.try_recv() {
            self.seen.push(m);
        }
        (status.code(), err)
    }
}

/// Real-time runs take the machine alone (see `super::MACHINE`).
pub(crate) fn turn() -> std::sync::RwLockWriteGuard<'static, ()> {
    super::exclusive()
}

#[test]
fn sigterm_after_three_seconds_gives_a_complete_log_with_one_sample_per_period() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &[]);
    d.wait_note("READY=1");
    std::thread::sleep(Duration::from_secs(3));
    d.signal(Signal::SIGTERM);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");

    // systemd saw the whole life cycle, in order.
    let pos = |p: &str| d.seen.iter().position(|m| m.starts_with(p));
    let ready = pos("READY=1").unwrap();
    let stopping = pos("STOPPING=1").unwrap_or_else(|| panic!("{:?}", d.seen));
    assert!(ready < stopping, "{:?}", d.seen);
    assert!(
        d.seen
            .iter()
            .any(|m| m.starts_with("STATUS=") && m.contains("mode q=") && m.contains("overruns")),
        "{:?}",
        d.seen
    );
    assert!(d.seen.iter().any(|m| m == "WATCHDOG=1"), "{:?}", d.seen);

    let files = f.log_files();
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_string_lossy().into_owned();
    assert!(
        name.starts_with("pendubot-") && name.ends_with("Z.mcap"),
        "{name}"
    );
    let log = read_log(&files[0]).unwrap();
    assert!(log.summary_present, "no summary: {:?}", log.damage);

    // One sample per control period: exactly the daemon's own count …
    let n = log.states.len();
    let reported = log
        .logs
        .iter()
        .find_map(|l| l.message.strip_prefix(STOPPED_MESSAGE))
        .map(|v| v.trim().parse::<f64>().unwrap() as usize)
        .expect("the final /log line with the number of periods");
    assert_eq!(n, reported);
    // … the timing windows account for every cycle (plus the stop cycle, which runs none) …
    let cycles: u64 = log.timings.iter().map(|t| t.cycles).sum();
    assert_eq!(cycles, n as u64 + 1);
    // … so within 0.1 % of duration/T_s with the duration the daemon's own cycle count …
    let duration_s = (cycles - 1) as f64 * TS;
    assert!((n as f64 - duration_s / TS).abs() <= 1e-3 * n as f64);
    // … and every deadline in the span of the sample times has its sample, unless the runner
    // counted it as skipped.
    let t_first = log.states[0].t;
    let t_last = log.states[n - 1].t;
    assert_eq!(t_first, 0.0);
    assert!(t_last >= 2.5, "ran only {t_last} s");
    let span = ((t_last - t_first) / TS).round() as u64 + 1;
    let skipped: u64 = log.timings.iter().map(|t| t.skipped).sum();
    eprintln!("{n} samples, {span} deadlines in their span, {skipped} skipped by overruns");
    assert!(
        span - n as u64 <= skipped,
        "{n} samples over {span} deadlines with only {skipped} skipped"
    );
    for w in log.states.windows(2) {
        assert!(w[1].t - w[0].t >= TS * 0.999, "{} then {}", w[0].t, w[1].t);
    }

    // Zero drops, at least one timing message per second.
    assert!(
        log.timings.iter().all(|t| t.drops == 0),
        "{:?}",
        log.timings
    );
    assert!(!log.logs.iter().any(|l| l.message.contains("dropped")));
    let seconds = (t_last - t_first).floor() as usize;
    assert!(
        log.timings.len() >= seconds,
        "{} timing messages over {seconds} s",
        log.timings.len()
    );

    // The mode changes: the first from the start mode at t = 0 (the supervisor's "start" jump
    // is replaced by the first real jump when both happen in the first period), and every
    // jump agrees with the samples.
    assert!(!log.modes.is_empty());
    assert_eq!(log.modes[0].t, 0.0);
    assert_eq!(log.modes[0].from_q, 0);
    for m in &log.modes {
        let k = (m.t / TS).round() as usize;
        let s = log.states.iter().find(|s| (s.t - m.t).abs() < TS / 2.0);
        let s = s.unwrap_or_else(|| panic!("no sample at the jump t = {} (k = {k})", m.t));
        assert_eq!(s.q, m.to_q, "jump {m:?}");
        assert_eq!(s.p, m.p, "jump {m:?}");
    }

    // The resolved configuration, with the override and the schedules.
    let cfg = log.config_toml.expect("configuration stored");
    let table: toml::Table = cfg.parse().unwrap();
    assert_eq!(table["rt"]["require_realtime"].as_bool(), Some(false));
    assert_eq!(table["rt"]["period_us"].as_integer(), Some(500));
    assert!(table["schedules"].get("r_to_u").is_some(), "{cfg}");
    assert!(table["gains"].is_table());
}

#[test]
fn after_sigkill_all_but_the_last_second_of_samples_are_recoverable() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &[]);
    d.wait_note("READY=1");
    let ready = Instant::now();
    std::thread::sleep(Duration::from_millis(2500));
    // The loop started before READY was sent, so this undercounts its run time.
    let elapsed = ready.elapsed().as_secs_f64();
    d.signal(Signal::SIGKILL);
    let (code, stderr) = d.wait();
    assert_eq!(code, None, "killed by a signal; stderr:\n{stderr}");

    let files = f.log_files();
    assert_eq!(files.len(), 1);
    assert!(read_log(&files[0]).is_err(), "a killed run has no summary");
    let log = read_log_with(&files[0], ReadOptions { tolerant: true }).unwrap();
    assert!(!log.summary_present);
    assert!(
        log.config_toml.is_some(),
        "the configuration is in the head"
    );
    let n = log.states.len();
    assert!(n > 0, "nothing recovered: {:?}", log.damage);
    let t_last = log.states[n - 1].t;
    assert!(
        t_last >= elapsed - 1.0,
        "recovered up to t = {t_last} s of at least {elapsed} s run"
    );
    // Recovered samples are the run's first ones: each recovered 1 s timing window holds
    // exactly as many samples as the loop ran cycles in it.
    assert_eq!(log.states[0].t, 0.0);
    assert!(!log.timings.is_empty(), "no timing window recovered");
    for w in &log.timings {
        let inside = log
            .states
            .iter()
            .filter(|s| s.t >= w.t - 1.0 - TS / 2.0 && s.t < w.t - TS / 2.0)
            .count();
        assert_eq!(inside as u64, w.cycles, "window ending at {} s", w.t);
    }
    let skipped: u64 = log.timings.iter().map(|t| t.skipped).sum();
    eprintln!(
        "recovered {n} samples up to t = {t_last} s after at least {elapsed} s; {skipped} skipped"
    );
}

#[test]
fn a_configuration_error_exits_2_naming_the_key_and_starts_nothing() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &["--set", "rt.period_us=fast"]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("rt.period_us"), "{stderr}");
    assert!(f.log_files().is_empty());
    assert!(!d.seen.iter().any(|m| m == "READY=1"));

    f.edit(
        "queue_capacity = 8192",
        "queue_capacity = 8192\nqueue_size = 3",
    );
    let mut d = Daemon::start(&f, &[]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("log.queue_size"), "{stderr}");
    let text = std::fs::read_to_string(f.config()).unwrap();
    let line = text.lines().position(|l| l.contains("queue_size")).unwrap() + 1;
    assert!(
        stderr.contains(&format!("pendubot.toml:{line}")),
        "{stderr}"
    );
    assert!(f.log_files().is_empty());
}

#[test]
fn missing_schedules_are_a_configuration_error_in_hybrid_mode_only() {
    let _turn = turn();
    let f = Fixture::new();
    std::fs::remove_file(f.dir.path().join("schedules/r_to_u.toml")).unwrap();
    let mut d = Daemon::start(&f, &[]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("r_to_u.toml"), "{stderr}");

    // The excitation needs no schedules.
    let mut d = Daemon::start(&f, &["--mode", "excite", "--duration", "0.5"]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "{stderr}");
    let log = read_log(&f.log_files()[0]).unwrap();
    // --duration 0.5 stops at deadline 1000: the last sample is at most one deadline before.
    let t_last = log.states.last().unwrap().t;
    assert!((0.49..0.5).contains(&t_last), "{t_last}");
    assert_eq!(log.modes[0].reason, "start: excitation");
    // The excitation is logged as its own mode, q = 4, p = 0 (not κ0's q = 0).
    assert!(log.states.iter().all(|s| (s.q, s.p) == (4, 0)));
    assert!(log.states.iter().skip(1).any(|s| s.u != 0.0));
    assert!(log.states.iter().all(|s| s.u.abs() <= 1.0));
}

#[test]
fn an_unwritable_log_directory_refuses_to_start() {
    let _turn = turn();
    let f = Fixture::new();
    // A path below a regular file cannot be a directory, even for root.
    let file = f.dir.path().join("not-a-dir");
    std::fs::write(&file, b"x").unwrap();
    let bad = file.join("logs");
    let mut d = Daemon::start_in(&f, &bad, &[]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("refusing to start"), "{stderr}");
    assert!(stderr.contains("not-a-dir"), "{stderr}");
    assert!(!d.seen.iter().any(|m| m == "READY=1"));
    assert!(f.log_files().is_empty());
}

#[test]
fn a_refused_real_time_setup_with_require_realtime_exits_3_naming_what_failed() {
    let _turn = turn();
    let f = Fixture::new();
    // No machine has cpu 4095 in its affinity mask: the pinning step is refused.
    let mut d = Daemon::start(
        &f,
        &["--set", "rt.require_realtime=true", "--set", "rt.cpu=4095"],
    );
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("rt.require_realtime = true"), "{stderr}");
    assert!(stderr.contains("cannot pin to cpu 4095"), "{stderr}");
    assert!(
        f.log_files().is_empty(),
        "no log file before the loop can run"
    );
    assert!(!d.seen.iter().any(|m| m == "READY=1"));
}

/// A Quanser board whose library does not exist, its motor limited to `torque_limit_nm`.
pub(crate) fn missing_library_board(torque_limit_nm: f64) -> String {
    format!(
        r#"kind = "quanser-hil"

[board.quanser_hil]
library = "/nonexistent/libhil.so"
card_type = "q8_usb"
card_id = "pendubotd-test-missing-library"
analog_channel = 0

[board.joint1]
encoder_channel = 0
counts_per_rev = 4096
sign = 1

[board.joint2]
encoder_channel = 1
counts_per_rev = 4096
sign = 1

[board.motor]
torque_to_volts = 1.0
dac_range_v = 10.0
torque_limit_nm = {torque_limit_nm:?}"#
    )
}

#[test]
fn a_hardware_board_whose_library_is_missing_exits_3_through_the_shared_opener() {
    let _turn = turn();
    let f = Fixture::new();
    // 10 N·m: what the repository's throws are designed for (a lower limit is refused at load,
    // before the opener: a_rig_below_the_throws_torque_limit_is_refused_at_load).
    f.edit("kind = \"sim\"", &missing_library_board(10.0));
    let mut d = Daemon::start(&f, &[]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("cannot open the Quanser board: cannot load the quanser hil library")
            && stderr.contains("/nonexistent/libhil.so"),
        "{stderr}"
    );
    assert!(!d.seen.iter().any(|m| m == "READY=1"));
    assert!(f.log_files().is_empty(), "no log file without a board");
}

/// Issue 20: docs/hardware.md's rigs (1.5 N·m) loaded silently against throws designed for
/// 10 N·m, and the arm was thrown every 1.5 s for ever.
#[test]
fn a_rig_below_the_throws_torque_limit_is_refused_at_load() {
    let _turn = turn();
    let f = Fixture::new();
    f.edit("kind = \"sim\"", &missing_library_board(1.5));
    let mut d = Daemon::start(&f, &[]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(2), "{stderr}");
    for part in [
        "r_to_u.toml",
        "designed for a torque limit of 10 N·m",
        "board.motor.torque_limit_nm = 1.5 N·m",
        "pendubot design throws --write",
    ] {
        assert!(stderr.contains(part), "{part:?} missing: {stderr}");
    }
    assert!(
        !stderr.contains("cannot open"),
        "refused before the opener: {stderr}"
    );
    assert!(!d.seen.iter().any(|m| m == "READY=1"));
    // The excitation plays no throw: it passes the load and reaches the opener (exit 3 here,
    // the library being missing).
    let mut d = Daemon::start(&f, &["--mode", "excite", "--duration", "0.5"]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(stderr.contains("/nonexistent/libhil.so"), "{stderr}");
}

// ---- Regression tests of issue 13 ("Hardening"), each named after what broke. ----

/// Waits until process `pid` catches SIGTERM (bit 15 of `SigCgt` in /proc/PID/status).
pub(crate) fn wait_sigterm_caught(pid: u32) {
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let caught = status
            .lines()
            .find_map(|l| l.strip_prefix("SigCgt:"))
            .and_then(|h| u64::from_str_radix(h.trim(), 16).ok())
            .unwrap_or(0);
        if caught & (1 << (libc::SIGTERM - 1)) != 0 {
            return;
        }
        assert!(
            Instant::now() < deadline,
            "pendubotd never installed its SIGTERM handler"
        );
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// The `/log` messages of a log.
pub(crate) fn log_lines(path: &std::path::Path) -> Vec<String> {
    read_log(path)
        .unwrap()
        .logs
        .into_iter()
        .map(|l| l.message)
        .collect()
}

#[test]
fn sighup_sigquit_give_the_safe_stop_and_sigusr1_usr2_are_ignored() {
    // Row 12: SIGHUP, SIGQUIT, SIGUSR1 took their default action: the daemon died at once,
    // with no zero-torque path and the log unfinished.
    let _turn = turn();
    for stop in [Signal::SIGHUP, Signal::SIGQUIT] {
        let f = Fixture::new();
        let mut d = Daemon::start(&f, &[]);
        d.wait_note("READY=1");
        d.signal(Signal::SIGUSR1);
        d.signal(Signal::SIGUSR2);
        std::thread::sleep(Duration::from_millis(300));
        assert!(
            d.child.try_wait().unwrap().is_none(),
            "SIGUSR1/SIGUSR2 ended the daemon"
        );
        d.signal(stop);
        let (code, stderr) = d.wait();
        assert_eq!(code, Some(0), "{stop:?}: {stderr}");
        let files = f.log_files();
        let log = read_log(&files[0]).unwrap();
        assert!(log.summary_present, "{stop:?}");
        let lines = log_lines(&files[0]);
        assert!(lines.iter().any(|m| m == "stop requested"), "{lines:?}");
    }
}

#[test]
fn a_stop_of_the_process_for_longer_than_max_gap_is_a_stall_fault() {
    // Row 13: SIGSTOP for 2 s, then SIGCONT: the loop resumed with a 2 s jump and no fault.
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &["--set", "rt.max_gap_ms=50"]);
    d.wait_note("READY=1");
    d.signal(Signal::SIGSTOP);
    std::thread::sleep(Duration::from_millis(500));
    d.signal(Signal::SIGCONT);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("stall"), "{stderr}");
    let files = f.log_files();
    let lines = log_lines(&files[0]);
    assert!(
        lines.iter().any(|m| m.starts_with("fault: stall")),
        "{lines:?}"
    );
    // The cause is printed once.
    assert_eq!(stderr.matches("stopped on a fault").count(), 1, "{stderr}");
}

#[test]
fn duration_0_and_a_sigterm_in_the_first_milliseconds_leave_a_readable_log() {
    // Row 11: `--duration 0`, or SIGTERM 8–12 ms after start, exited 0 with a log that
    // `log info` rejected, strict or tolerant.
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &["--duration", "0"]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "{stderr}");
    for delay_ms in [0u64, 4, 8, 10, 12, 16] {
        let f2 = Fixture::new();
        let mut d = Daemon::start(&f2, &[]);
        // From the moment the handler is installed (the first thing `main` does; before it the
        // kernel's default action applies to any process), the stop is safe.
        wait_sigterm_caught(d.child.id());
        std::thread::sleep(Duration::from_millis(delay_ms));
        d.signal(Signal::SIGTERM);
        let (code, stderr) = d.wait();
        assert_eq!(code, Some(0), "SIGTERM after {delay_ms} ms: {stderr}");
        for p in f2.log_files() {
            let log = read_log(&p).unwrap_or_else(|e| panic!("after {delay_ms} ms: {e}"));
            assert!(log.summary_present);
        }
    }
    let files = f.log_files();
    assert_eq!(files.len(), 1);
    let log = read_log(&files[0]).unwrap();
    assert!(log.states.is_empty() && log.summary_present);
    // `pendubot log info` reads it too (the CLI's own test checks the binary).
    let _ = read_log_with(&files[0], ReadOptions { tolerant: true }).unwrap();
}

#[test]
fn a_second_daemon_on_the_same_log_dir_refuses_naming_the_first_pid() {
    // Row 18: two daemons on one log dir (or one rig) both ran.
    let _turn = turn();
    let f = Fixture::new();
    let mut first = Daemon::start(&f, &[]);
    first.wait_note("READY=1");
    let mut second = Daemon::start(&f, &[]);
    let (code, stderr) = second.wait();
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains(&format!("pid {}", first.child.id())),
        "{stderr}"
    );
    first.signal(Signal::SIGTERM);
    assert_eq!(first.wait().0, Some(0));
    assert_eq!(f.log_files().len(), 1, "the second daemon wrote a log");
}

#[test]
fn bench_latency_out_of_range_blames_bench_latency_with_exit_2() {
    // Row 15: `--bench-latency=-1` blamed `--duration`.
    let f = Fixture::new();
    for (arg, name) in [
        ("--bench-latency=-1", "--bench-latency"),
        ("--duration=1e308", "--duration"),
    ] {
        let mut d = Daemon::start(&f, &[arg]);
        let (code, stderr) = d.wait();
        assert_eq!(code, Some(2), "{arg}: {stderr}");
        assert!(stderr.contains(name), "{arg}: {stderr}");
        if name == "--bench-latency" {
            assert!(!stderr.contains("--duration"), "{stderr}");
        }
    }
}

#[test]
fn stderr_on_dev_full_is_no_panic_and_a_bad_argument_exits_2() {
    // Row 2: `pendubotd … 2>/dev/full` panicked at start-up; a completed run exited 101.
    // Row 14: exit codes are 0/1/2/3 in every binary; clap's usage errors exit 2.
    let f = Fixture::new();
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let status = Command::new(BIN)
        .arg("--config")
        .arg(f.config())
        .args(["--duration", "0.2", "--log-dir"])
        .arg(f.logs())
        .stderr(full)
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert_eq!(status.code(), Some(0));
    let out = Command::new(BIN).args(["--no-such-flag"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Issue 12: from a fresh checkout (a `config/` folder and no `logs/` beside it), the default
/// `log.dir = "../logs"` is created (mode 0750) and the run writes its MCAP file there.
#[test]
fn a_fresh_checkout_creates_its_log_directory() {
    let _g = crate::shared();
    let root = tempfile::tempdir().unwrap();
    let f = Fixture::new();
    let config = root.path().join("config");
    std::fs::create_dir(&config).unwrap();
    for entry in std::fs::read_dir(f.dir.path()).unwrap() {
        let p = entry.unwrap().path();
        if p.is_file() {
            std::fs::copy(&p, config.join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::create_dir(config.join("schedules")).unwrap();
    for entry in std::fs::read_dir(f.dir.path().join("schedules")).unwrap() {
        let p = entry.unwrap().path();
        std::fs::copy(&p, config.join("schedules").join(p.file_name().unwrap())).unwrap();
    }
    let logs = root.path().join("logs");
    assert!(!logs.exists());
    let out = Command::new(BIN)
        .arg("--config")
        .arg(config.join("pendubot.toml"))
        .args(["--set", "rt.require_realtime=false"])
        .args(["--set", "live.enabled=false"])
        // A loaded test machine may stall a non-RT loop; the stall rule is not under test here.
        .args(["--set", "rt.max_gap_ms=1000"])
        .args(["--set", "rt.max_consecutive_overruns=100000"])
        .args(["--duration", "2"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&logs).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode, 0o750);
    let files: Vec<_> = std::fs::read_dir(&logs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let log = read_log(&files[0]).unwrap();
    assert!(log.states.len() > 2000, "{} states", log.states.len());
}

/// The PM QoS request now in force, µs, if this process may read the device (root).
fn cpu_dma_latency_now() -> Option<i32> {
    use std::io::Read;
    let mut f = std::fs::File::open(pendubot_rt::setup::CPU_DMA_LATENCY).ok()?;
    let mut buf = [0u8; 4];
    f.read_exact(&mut buf).ok()?;
    Some(i32::from_ne_bytes(buf))
}

#[test]
fn the_daemon_holds_the_cpu_wake_up_latency_while_it_runs() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &["--set", "rt.cpu_dma_latency_us=7"]);
    d.wait_note("READY=1");
    let during = cpu_dma_latency_now();
    d.signal(Signal::SIGTERM);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "{stderr}");
    match during {
        // Root: the request is in force while the daemon runs (no other holder asks for less
        // than 7 µs during the tests; cyclictest would ask for 0).
        Some(us) => {
            assert!(us <= 7, "cpu_dma_latency {us} µs while the daemon ran");
            assert!(
                stderr.contains("holding the CPU wake-up latency"),
                "{stderr}"
            );
            let after = cpu_dma_latency_now().unwrap();
            assert!(
                after > 7 || after == us,
                "{after} µs after the daemon ended"
            );
        }
        // Not root: the device is refused, and the daemon says so and carries on.
        None => assert!(
            stderr.contains("/dev/cpu_dma_latency") && stderr.contains("degraded"),
            "{stderr}"
        ),
    }
}

/// Issue 20, item 4: the planner thread dies (a panic injected after two cycles); the loop
/// sees it, logs it on `/log`, counts it, systemd's STATUS shows it, and the controller
/// swings up on the paper's path without waiting for plans.
#[test]
fn a_dead_planner_thread_is_logged_counted_in_status_and_the_paper_path_swings_up() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &["--duration", "4", "--test-kill-planner-after", "2"]);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "{stderr}");
    assert!(
        d.seen
            .iter()
            .any(|m| m.starts_with("STATUS=") && m.contains("planner died (1x), paper's path only")),
        "{:?}",
        d.seen
    );
    assert!(stderr.contains("the planner thread died"), "{stderr}");
    let files = f.log_files();
    let log = read_log(&files[0]).unwrap();
    let died = log
        .logs
        .iter()
        .find(|l| {
            l.message
                .contains(pendubot_runner::runtime::PLANNER_LOST_MESSAGE)
        })
        .unwrap_or_else(|| panic!("no /log line: {:?}", log.logs));
    assert!(died.message.ends_with(" 1"), "{}", died.message);
    // After the death the supervisor went on: it caught the arm upright and held it.
    let last = log.modes.last().expect("no mode change");
    assert_eq!(last.to_q, -3, "{:?}", log.modes);
}
