//! `pendubot ctl` against a scripted stand-in for the daemon's socket: what it sends for each
//! command, what it prints, and its exit codes (the daemon's own side, on the real binary, is
//! `crates/pendubotd/tests/daemon/ctl.rs`).

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixListener;
use std::path::Path;

use serde_json::{Value, json};

use super::common::pendubot;

/// Serves one connection at `path`: each request line is recorded and answered with
/// `reply(request)`.
fn stand_in(
    path: &Path,
    reply: impl Fn(&Value) -> Value + Send + 'static,
) -> std::thread::JoinHandle<Vec<Value>> {
    let l = UnixListener::bind(path).unwrap();
    std::thread::spawn(move || {
        let (s, _) = l.accept().unwrap();
        let mut got = Vec::new();
        let mut r = BufReader::new(s.try_clone().unwrap());
        let mut line = String::new();
        while r.read_line(&mut line).unwrap() > 0 {
            let req: Value = serde_json::from_str(line.trim()).unwrap();
            writeln!(&s, "{}", reply(&req)).unwrap();
            got.push(req);
            line.clear();
        }
        got
    })
}

fn run(
    sock: &Path,
    args: &[&str],
    reply: impl Fn(&Value) -> Value + Send + 'static,
) -> (Option<i32>, String, String, Vec<Value>) {
    let server = stand_in(sock, reply);
    let mut a = vec!["ctl", "--socket", sock.to_str().unwrap()];
    a.extend_from_slice(args);
    let o = pendubot(&a);
    let got = server.join().unwrap();
    let _ = std::fs::remove_file(sock);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        got,
    )
}

#[test]
fn each_command_is_one_request_and_the_reply_is_printed() {
    let d = tempfile::tempdir().unwrap();
    let sock = d.path().join("c.sock");
    for (args, request) in [
        (vec!["arm"], json!({"command": "arm"})),
        (vec!["swing-up"], json!({"command": "swing-up"})),
        (vec!["disarm"], json!({"command": "disarm"})),
        (vec!["hold"], json!({"command": "hold"})),
        (vec!["excite"], json!({"command": "excite"})),
        (vec!["stop"], json!({"command": "stop"})),
        (vec!["reset"], json!({"command": "reset"})),
        (
            vec!["get", "planner.enabled"],
            json!({"command": "get", "key": "planner.enabled"}),
        ),
        (
            vec!["set", "planner.enabled=false"],
            json!({"command": "set", "arg": "planner.enabled=false"}),
        ),
    ] {
        let (code, out, err, got) = run(
            &sock,
            &args,
            |r| json!({"ok": true, "state": "armed", "message": format!("did {}", r["command"].as_str().unwrap()), "key": r["key"], "value": "false", "live": true}),
        );
        assert_eq!(code, Some(0), "{args:?}: {err}");
        assert_eq!(got, [request], "{args:?}");
        if args[0] == "get" {
            assert_eq!(out.trim(), "planner.enabled = false (live)");
        } else {
            assert_eq!(out.trim(), format!("armed: did {}", args[0]));
        }
    }
}

#[test]
fn status_prints_every_field_and_json_prints_the_reply() {
    let d = tempfile::tempdir().unwrap();
    let sock = d.path().join("c.sock");
    let status = json!({"ok": true, "state": "armed", "goal": "swing-up",
        "mode": {"q": -3, "p": 1, "name": "catch upright (kappa_u)"}, "uptime_s": 12.25,
        "periods": 24500, "overruns": 2, "skipped": 1, "drops": 0, "latency_p99_us": 14.5,
        "planner": "running", "log_file": "/var/log/pendubot/x.mcap"});
    let s2 = status.clone();
    let (code, out, err, _) = run(&sock, &["status"], move |_| s2.clone());
    assert_eq!(code, Some(0), "{err}");
    for want in [
        "state: armed (swing-up)",
        "mode: q = -3, p = 1 (catch upright (kappa_u))",
        "uptime: 12.2 s (24500 periods)",
        "overruns: 2, skipped: 1, log drops: 0",
        "latency p99: 14.5 µs",
        "planner: running",
        "log file: /var/log/pendubot/x.mcap",
    ] {
        assert!(out.contains(want), "{want:?} missing from:\n{out}");
    }
    let s2 = status.clone();
    let (code, out, _, _) = run(&sock, &["status", "--json"], move |_| s2.clone());
    assert_eq!(code, Some(0));
    assert_eq!(serde_json::from_str::<Value>(out.trim()).unwrap(), status);
}

#[test]
fn refusals_exit_1_bad_requests_2_and_no_daemon_3() {
    let d = tempfile::tempdir().unwrap();
    let sock = d.path().join("c.sock");
    let (code, _, err, _) = run(
        &sock,
        &["excite"],
        |_| json!({"ok": false, "kind": "refused", "state": "armed", "error": "excite refused: armed in a throw"}),
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("excite refused: armed in a throw"), "{err}");
    let (code, _, err, _) = run(
        &sock,
        &["set", "rt.period_us=1"],
        |_| json!({"ok": false, "kind": "usage", "state": "armed", "error": "rt.period_us is read-only while the daemon runs"}),
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("read-only"), "{err}");
    // No daemon: exit 3, naming the socket.
    let missing = d.path().join("none.sock");
    let o = pendubot(&["ctl", "--socket", missing.to_str().unwrap(), "status"]);
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("none.sock") && err.contains("no pendubotd"),
        "{err}"
    );
    // An unknown command is clap's usage error.
    let o = pendubot(&["ctl", "--socket", missing.to_str().unwrap(), "launch"]);
    assert_eq!(o.status.code(), Some(2));
}
