//! Issue 23, row 1: a planner cycle cannot outlive a stop. HEAVY is the in-range
//! planner settings whose one cycle took 16–22 s; with the cycle budget and the stop's cancel
//! the daemon exits within 100 ms of its loop's stop.

use crate::Fixture;
use crate::process::{Daemon, turn};
use nix::sys::signal::Signal;
use std::time::{Duration, Instant};

/// HEAVY of issue 23, as `--set` arguments.
const HEAVY: [&str; 10] = [
    "--set",
    "planner.dt_s=0.0005",
    "--set",
    "planner.horizon_s=10",
    "--set",
    "planner.max_horizon_s=10",
    "--set",
    "planner.iterations=1000",
    "--set",
    "planner.every_periods=1",
];

#[test]
fn row1_heavy_planner_settings_are_refused_at_load_naming_the_keys() {
    let _turn = turn();
    let f = Fixture::new();
    let mut d = Daemon::start(&f, &HEAVY);
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(2), "stderr:\n{stderr}");
    for k in [
        "planner.max_horizon_s",
        "planner.dt_s",
        "planner.every_periods",
    ] {
        assert!(stderr.contains(k), "{k} not named:\n{stderr}");
    }
    assert!(f.log_files().is_empty(), "a refused start wrote a log");
}

#[test]
fn row1_with_heavy_planner_settings_the_daemon_exits_within_100_ms_of_its_loops_stop() {
    let _turn = turn();
    let f = Fixture::new();
    // HEAVY with the shortest replanning period the load check accepts for its 20 000-knot
    // plans (row 2); a knock at 1.5 s keeps the planner busy from then on.
    let mut args = HEAVY.to_vec();
    args[9] = "planner.every_periods=80";
    args.extend(["--disturb", "1.5:1:3:0.2"]);
    let mut d = Daemon::start(&f, &args);
    d.wait_note("READY=1");
    std::thread::sleep(Duration::from_secs(3));
    d.signal(Signal::SIGTERM);
    let stopping = d.wait_note_at("STOPPING=1");
    let exited = loop {
        if d.child.try_wait().unwrap().is_some() {
            break Instant::now();
        }
        assert!(stopping.elapsed() < Duration::from_secs(30), "no exit");
        std::thread::sleep(Duration::from_millis(1));
    };
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    let after = exited - stopping;
    eprintln!("exit {:.1} ms after STOPPING=1", after.as_secs_f64() * 1e3);
    assert!(
        after <= Duration::from_millis(100),
        "the daemon exited {after:?} after its loop's stop\n{stderr}"
    );
    // The planner was at work: its thread reports the cycles it ran.
    let cycles: u64 = stderr
        .lines()
        .find(|l| l.contains("planner thread stopped"))
        .and_then(|l| l.split("cycles=").nth(1))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no planner statistics:\n{stderr}"));
    assert!(cycles > 0, "{stderr}");
}
