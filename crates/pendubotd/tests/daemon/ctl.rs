//! The daemon's control socket, end to end (issue 21): the real binary on the simulated board
//! in real time, driven through its socket with the protocol `pendubot ctl` speaks (one JSON
//! request line, one JSON reply line; `crates/cli/tests/cli/ctl.rs` checks the CLI's side of
//! it). Waits have generous timeouts that only guard against a hang.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::time::{Duration, Instant};

use pendubot_log::{EventRecord, read_log};
use pendubot_runner::runtime::STOPPED_MESSAGE;
use serde_json::{Value, json};

use super::Fixture;
use super::process::{Daemon, turn};

/// One request to the daemon at `socket`, its reply.
pub(super) fn call(socket: &Path, request: &Value) -> Value {
    let s = UnixStream::connect(socket).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
    writeln!(&s, "{request}").unwrap();
    let mut line = String::new();
    BufReader::new(s).read_line(&mut line).unwrap();
    serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line:?}"))
}

pub(super) fn cmd(socket: &Path, name: &str) -> Value {
    call(socket, &json!({"command": name}))
}

fn ok(r: &Value) -> bool {
    r["ok"] == json!(true)
}

/// Polls `status` until `pred` holds (hang guard 60 s); the last status.
fn wait_status(socket: &Path, what: &str, pred: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let s = cmd(socket, "status");
        if pred(&s) {
            return s;
        }
        assert!(Instant::now() < deadline, "never {what}: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A disarmed daemon (the default start) on the fixture, READY.
fn disarmed(f: &Fixture, extra: &[&str]) -> Daemon {
    let mut args = vec!["--set", "daemon.start=\"disarmed\""];
    args.extend_from_slice(extra);
    let mut d = Daemon::start(f, &args);
    d.wait_note("READY=1");
    d
}

fn events(log: &pendubot_log::LogContents) -> Vec<&EventRecord> {
    log.events.iter().collect()
}

#[test]
fn disarmed_at_start_then_swing_up_catches_disarm_zeroes_and_stop_exits_cleanly() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let mut d = disarmed(&f, &[]);
    // Two seconds disarmed: no torque, amplifier off, the observer and the log running.
    std::thread::sleep(Duration::from_secs(2));
    let s = cmd(&sock, "status");
    assert_eq!(s["state"], "disarmed", "{s}");
    assert!(s["periods"].as_u64().unwrap() > 1000, "{s}");
    assert!(s["log_file"].as_str().unwrap().ends_with(".mcap"), "{s}");

    let r = cmd(&sock, "swing-up");
    assert!(ok(&r), "{r}");
    assert_eq!(r["state"], "armed");
    let t_armed = r["t"].as_f64().unwrap();
    assert!(t_armed >= 2.0, "{r}");
    let s = wait_status(&sock, "caught upright", |s| s["mode"]["q"] == json!(-3));
    assert_eq!(s["goal"], "swing-up", "{s}");

    let r = cmd(&sock, "disarm");
    assert!(ok(&r), "{r}");
    let t_disarmed = r["t"].as_f64().unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let r = cmd(&sock, "stop");
    assert!(ok(&r), "{r}");
    assert_eq!(r["state"], "stopping");
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    // Run by hand, it says what it did, as `pendubot sim` does.
    assert!(stderr.contains("daemon armed (swing-up)"), "{stderr}");
    assert!(stderr.contains("mode q = -3, p = 1"), "{stderr}");
    assert!(stderr.contains("end at "), "{stderr}");

    let files = f.log_files();
    let log = read_log(&files[0]).unwrap();
    assert!(log.summary_present, "{:?}", log.damage);
    assert!(
        log.logs
            .iter()
            .any(|l| l.message.starts_with(STOPPED_MESSAGE))
    );
    let eps = 1e-9;
    // Zero torque before the swing-up was asked for, and from the period that took the
    // disarm on.
    let before: Vec<_> = log.states.iter().filter(|s| s.t < t_armed - eps).collect();
    assert!(before.len() > 3000, "{}", before.len());
    assert!(before.iter().all(|s| s.u == 0.0));
    let after: Vec<_> = log
        .states
        .iter()
        .filter(|s| s.t >= t_disarmed - eps)
        .collect();
    assert!(after.len() > 500, "{}", after.len());
    assert!(after.iter().all(|s| s.u == 0.0), "torque after the disarm");
    // The same period: the state's t comes from the log time in whole nanoseconds, the mode
    // change's from the loop's f64 (2.9995 against 2.9995000000000003, seen once).
    assert!(
        (after[0].t - t_disarmed).abs() < eps,
        "the disarm's own period is logged at zero: {} vs {t_disarmed}",
        after[0].t
    );
    assert!(log.states.iter().any(|s| s.u != 0.0));
    // Every transition is on /pendubot/event and /log, with who asked.
    let ev = events(&log);
    let transitions: Vec<(&str, &str, &str, &str)> = ev
        .iter()
        .filter(|e| e.kind == "state")
        .map(|e| {
            (
                e.from.as_str(),
                e.to.as_str(),
                e.command.as_str(),
                e.source.as_str(),
            )
        })
        .collect();
    assert_eq!(
        transitions,
        [
            ("disarmed", "armed", "swing-up", "ctl"),
            ("armed", "disarmed", "disarm", "ctl"),
            ("disarmed", "stopping", "stop", "ctl"),
        ]
    );
    assert!(
        log.logs
            .iter()
            .any(|l| l.message == "daemon: disarmed -> armed (swing-up, from ctl): swing-up"),
        "{:?}",
        log.logs
    );
    // The mode log has the disarm's jump back to recovery.
    assert!(
        log.modes
            .iter()
            .any(|m| m.reason == "disarmed: zero torque")
    );
}

#[test]
fn bad_requests_get_clear_errors_and_refusals_their_reason() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let mut d = disarmed(&f, &[]);
    let r = cmd(&sock, "launch");
    assert_eq!(r["kind"], "usage", "{r}");
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("unknown command \"launch\""),
        "{r}"
    );
    let set = |arg: &str| call(&sock, &json!({"command": "set", "arg": arg}));
    let get = |key: &str| call(&sock, &json!({"command": "get", "key": key}));
    let r = set("planner.no_such=1");
    assert_eq!(r["kind"], "usage", "{r}");
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("unknown key planner.no_such"),
        "{r}"
    );
    let r = set("rt.period_us=1000");
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("read-only while the daemon runs"),
        "{r}"
    );
    let r = set("planner.max_misses=0");
    assert!(
        r["error"].as_str().unwrap().contains("in [1, 1000], got 0"),
        "{r}"
    );
    let r = set("throw.family_retries=11");
    assert!(
        r["error"]
            .as_str()
            .unwrap()
            .contains("throw.family_retries"),
        "{r}"
    );
    let r = cmd(&sock, "reset");
    assert_eq!(r["kind"], "refused", "{r}");
    assert!(r["error"].as_str().unwrap().contains("not faulted"), "{r}");
    // A live key: set, read back, in the log.
    let r = set("planner.enabled=false");
    assert!(ok(&r), "{r}");
    assert_eq!(get("planner.enabled")["value"], "false");
    assert_eq!(get("rt.period_us")["value"], "500");
    assert_eq!(get("rt.period_us")["live"], false);
    let r = set("throw.family_retries=2");
    assert!(ok(&r), "{r}");
    let r = cmd(&sock, "arm");
    assert!(ok(&r), "{r}");
    let r = cmd(&sock, "arm");
    assert!(
        r["error"].as_str().unwrap().contains("already armed"),
        "{r}"
    );
    assert!(ok(&cmd(&sock, "stop")));
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    let log = read_log(&f.log_files()[0]).unwrap();
    let params: Vec<(&str, f64)> = log
        .events
        .iter()
        .filter(|e| e.kind == "parameter")
        .map(|e| (e.command.as_str(), e.value))
        .collect();
    assert_eq!(
        params,
        [("planner.enabled", 0.0), ("throw.family_retries", 2.0)]
    );
    let refused: Vec<&str> = log
        .events
        .iter()
        .filter(|e| e.kind == "refused")
        .map(|e| e.command.as_str())
        .collect();
    assert_eq!(refused, ["reset", "arm"]);
}

#[test]
fn a_client_flooding_commands_does_not_move_the_overruns() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let mut d = disarmed(&f, &[]);
    assert!(ok(&cmd(&sock, "swing-up")));
    let overruns = || cmd(&sock, "status")["overruns"].as_u64().unwrap();
    // The same length of time without and with the flood (a timing window closes each 1 s).
    let quiet = Duration::from_secs(4);
    std::thread::sleep(Duration::from_secs(1));
    let o0 = overruns();
    std::thread::sleep(quiet);
    let o1 = overruns();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flood = {
        let (sock, stop) = (sock.clone(), std::sync::Arc::clone(&stop));
        std::thread::spawn(move || {
            let s = UnixStream::connect(&sock).unwrap();
            let mut r = BufReader::new(s.try_clone().unwrap());
            let mut n = 0u64;
            let mut line = String::new();
            let reqs = [
                json!({"command": "hold"}),
                json!({"command": "swing-up"}),
                json!({"command": "set", "arg": "throw.family_retries=1"}),
                json!({"command": "arm"}),
            ];
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                writeln!(&s, "{}", reqs[(n % 4) as usize]).unwrap();
                line.clear();
                r.read_line(&mut line).unwrap();
                n += 1;
            }
            n
        })
    };
    std::thread::sleep(quiet);
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let sent = flood.join().unwrap();
    std::thread::sleep(Duration::from_millis(1100));
    let o2 = overruns();
    assert!(ok(&cmd(&sock, "stop")));
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    let (base, flooded) = (o1 - o0, o2 - o1);
    println!("overruns: {base} in {quiet:?} quiet, {flooded} with {sent} commands");
    // Each command waits for the period that answers it: a few hundred a second.
    assert!(sent >= 400, "the client sent only {sent} commands");
    // Generous: this 2-core VM overruns now and then whatever the flood does.
    assert!(
        flooded <= 2 * base + 20,
        "{flooded} overruns flooded, {base} quiet"
    );
}

#[test]
fn excite_runs_from_rest_and_its_log_identifies_theta() {
    let _turn = turn();
    let f = Fixture::new();
    let sock = f.socket();
    let mut d = disarmed(&f, &[]);
    std::thread::sleep(Duration::from_millis(500));
    let r = cmd(&sock, "excite");
    assert!(ok(&r), "{r}");
    assert_eq!(r["message"], "excite");
    // The excitation ends by itself and disarms.
    wait_status(&sock, "disarmed after the excitation", |s| {
        s["state"] == "disarmed" && s["periods"].as_u64().unwrap() > 30_000
    });
    let r = cmd(&sock, "stop");
    assert!(ok(&r), "{r}");
    let (code, stderr) = d.wait();
    assert_eq!(code, Some(0), "stderr:\n{stderr}");
    let cfg = f.load(&[]);
    let log = read_log(&f.log_files()[0]).unwrap();
    assert!(
        log.events
            .iter()
            .any(|e| e.kind == "state" && e.to == "disarmed" && e.detail == "excitation done")
    );
    // The excitation's samples (q = 4), cut at every gap (a deadline this loaded VM skipped):
    // the identification takes the windows of each gap-free stretch.
    let ex: Vec<_> = log.states.iter().filter(|s| s.q == 4).copied().collect();
    assert!(ex.len() > 15_000, "{}", ex.len());
    let mut stretches = Vec::new();
    let mut start = 0;
    for i in 1..=ex.len() {
        if i == ex.len() || (ex[i].t - ex[i - 1].t - super::TS).abs() > 1e-6 {
            let run = &ex[start..i];
            stretches.push(pendubot_identify::Recording {
                t: run.iter().map(|s| s.t).collect(),
                phi1: run.iter().map(|s| s.phi_meas[0]).collect(),
                phi2: run.iter().map(|s| s.phi_meas[1]).collect(),
                u: run.iter().map(|s| s.u).collect(),
                velocities: None,
            });
            start = i;
        }
    }
    println!("{} gap-free stretches", stretches.len());
    // Windows of 0.3-0.6 s between hold centres (2 s by default): on this loaded VM a
    // gap-free stretch is often shorter than a second.
    let opts = pendubot_identify::IdentifyOptions {
        velocity: pendubot_identify::VelocitySource::Smoothed,
        windows: pendubot_identify::Windows::HoldCenters {
            min_length_s: 0.3,
            max_length_s: 0.6,
        },
        ..pendubot_identify::IdentifyOptions::default()
    };
    let id = pendubot_identify::identify_stretches(&stretches, &opts).unwrap();
    let truth = cfg.plant.to_array();
    println!("{} windows", id.rows);
    for (i, (got, want)) in id.theta.to_array().iter().zip(truth).enumerate() {
        let e = (got - want) / want;
        println!("θ{}: {got} (true {want}, {:+.2} %)", i + 1, 100.0 * e);
        let tol = if i < 5 { 0.02 } else { 0.10 };
        assert!(
            e.abs() <= tol,
            "θ{} = {got}, true {want}: {:+.2} %",
            i + 1,
            100.0 * e
        );
    }
}
