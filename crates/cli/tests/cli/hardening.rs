//! Regression tests of issue 13 ("Hardening"): the `pendubot` binary against a closed or full
//! stdout, bad arguments, a runaway simulation, damaged logs and empty ones. Each test is named
//! after what broke; the row of the table is in its first comment.

use crate::common::{config, dev_full, first_line_then_close, pendubot, root, short_log, stderr};
use std::process::Command;

#[test]
fn a_closed_stdout_is_a_quiet_end_with_exit_0_not_a_broken_pipe_panic() {
    // Row 1: `sim | head -1`, `log info X | head -1`, `identify X --json | head` panicked
    // with `failed printing to stdout: Broken pipe`, exit 101.
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    for args in [
        vec!["sim", "--config", &config(), "--duration", "20"],
        vec!["log", "info", log.to_str().unwrap()],
    ] {
        let (code, line, err) = first_line_then_close(&args);
        assert!(!line.is_empty(), "{args:?}");
        assert_eq!(code, Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(!err.contains("Broken pipe"), "{args:?}: {err}");
    }
}

#[test]
fn a_full_stdout_is_an_error_with_exit_1_not_a_panic() {
    // Row 1: `--summary - > /dev/full` panicked.
    let o = Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args([
            "sim",
            "--config",
            &config(),
            "--duration",
            "1",
            "--summary",
            "-",
        ])
        .current_dir(root())
        .stdout(dev_full())
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("cannot write to stdout"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_runaway_simulation_is_a_fault_with_exit_1_a_fault_record_and_a_summary_saying_so() {
    // Row 7: `sim --disturb 0.5:1:1e6:0.2 --log x.mcap` exited 0, `final_state` all null, and
    // the log was marked complete with 0.5 s of a 5 s run.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("x.mcap");
    let summary = dir.path().join("s.json");
    for extra in [
        vec!["--disturb", "0.5:1:1e6:0.2"],
        vec!["--x0", "0,1e6,0,1e6"],
    ] {
        let _ = std::fs::remove_file(&log);
        let mut args = vec![
            "sim",
            "--config",
            &*config(),
            "--duration",
            "5",
            "--log",
            log.to_str().unwrap(),
            "--summary",
            summary.to_str().unwrap(),
        ]
        .into_iter()
        .map(String::from)
        .collect::<Vec<_>>();
        args.extend(extra.iter().map(|s| s.to_string()));
        let o = pendubot(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{extra:?}: {err}");
        assert!(err.contains("fault"), "{err}");
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
        assert!(s["fault"].as_str().is_some(), "{s}");
        assert!(s["steps"].as_u64().unwrap() < 10_000, "{s}");
        let read = pendubot_log::read_log(&log).unwrap();
        assert!(
            read.logs.iter().any(|l| l.message.starts_with("fault:")),
            "{extra:?}: no fault record"
        );
        assert_eq!(read.states.len() as u64, s["steps"].as_u64().unwrap());
    }
}

#[test]
fn excite_mode_writes_the_summary_file() {
    // Row 10: `sim --mode excite --summary s.json` wrote no file and exited 0.
    let dir = tempfile::tempdir().unwrap();
    let summary = dir.path().join("s.json");
    let o = pendubot(&[
        "sim",
        "--config",
        &config(),
        "--mode",
        "excite",
        "--duration",
        "1",
        "--summary",
        summary.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).unwrap()).unwrap();
    assert_eq!(s["steps"].as_u64(), Some(2000), "{s}");
    assert!(s["fault"].is_null());
    assert!(s["max_abs_u"].as_f64().unwrap() > 0.0);
    // The excitation is its own mode (q = 4, p = 0), not the paper's κ0 (q = 0).
    assert_eq!(s["final_mode"], serde_json::json!({"q": 4, "p": 0}), "{s}");
}

#[test]
fn project_argument_errors_exit_2_like_clap_and_name_the_argument() {
    // Row 14: the project's own argument checks exited 1, clap's 2. Row 16: `sim --duration
    // 1e308` was accepted and ran for ever. Row 15: `plot -o DIR` printed a Debug ImageError.
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let c = config();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["sim", "--config", &c, "--duration", "1e308"],
            "--duration",
        ),
        (vec!["sim", "--config", &c, "--x0", "1,2"], "--x0"),
        (
            vec!["sim", "--config", &c, "--disturb", "1:3:1:1"],
            "--disturb",
        ),
        (
            vec!["sim", "--config", &c, "--start", "sideways"],
            "--start",
        ),
        (vec!["sim", "--no-such-flag"], "--no-such-flag"),
        (vec!["sim", "--config", &c, "--set", "sets=5"], "sets"),
        (
            vec![
                "sim",
                "--config",
                &c,
                "--set",
                "log.queue_capacity=1000000000",
            ],
            "log.queue_capacity",
        ),
        (
            vec!["sim", "--config", &c, "--set", "sim.substeps=4294967295"],
            "sim.substeps",
        ),
        (
            vec![
                "plot",
                log.to_str().unwrap(),
                "-o",
                dir.path().to_str().unwrap(),
            ],
            "is a directory",
        ),
    ];
    for (args, named) in cases {
        let o = pendubot(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
        assert!(!err.contains("ImageError"), "{err}");
    }
}

#[test]
fn a_refused_queue_capacity_leaves_no_empty_log_file() {
    // Row 3: `sim --log` with `log.queue_capacity=1000000000` aborted and left a 0-byte file.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("x.mcap");
    let o = pendubot(&[
        "sim",
        "--config",
        &config(),
        "--set",
        "log.queue_capacity=1000000000",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!log.exists());
}

#[test]
fn design_basins_with_zero_samples_is_refused_and_writes_nothing() {
    // Row 9: `design basins --samples 0 --write` exited 0 and set c_u 9050 -> 750.
    let dir = tempfile::tempdir().unwrap();
    for f in ["pendubot.toml", "gains.toml", "sets.toml"] {
        std::fs::copy(root().join("config").join(f), dir.path().join(f)).unwrap();
    }
    let before = std::fs::read_to_string(dir.path().join("sets.toml")).unwrap();
    let cfg = dir.path().join("pendubot.toml");
    let o = pendubot(&[
        "design",
        "basins",
        "--config",
        cfg.to_str().unwrap(),
        "--samples",
        "0",
        "--write",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--samples"));
    let after = std::fs::read_to_string(dir.path().join("sets.toml")).unwrap();
    assert_eq!(before, after);
}

#[test]
fn a_flipped_bit_in_a_chunk_fails_log_info_naming_the_offset_and_tolerant_skips_it() {
    // Row 6: strict `log info/export`, `plot` and `identify` exited 0 with changed values.
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let mut bytes = std::fs::read(&log).unwrap();
    let chunk = pendubot_log::integrity::check(&bytes).chunk_ranges[0].clone();
    bytes[chunk.start + chunk.len() / 2] ^= 0x04;
    std::fs::write(&log, &bytes).unwrap();
    let p = log.to_str().unwrap();
    for args in [
        vec!["log", "info", p],
        vec!["identify", p, "--json"],
        vec!["plot", p, "-o", dir.path().join("f.png").to_str().unwrap()],
    ] {
        let o = pendubot(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(&format!("byte offset {}", chunk.start)),
            "{err}"
        );
    }
    let o = pendubot(&["log", "info", "--tolerant", p]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.contains("skipped 1 damaged chunk"), "{out}");
}

#[test]
fn log_info_reads_a_log_with_no_state_and_refuses_a_fifo() {
    // Row 11 (CLI side): `log info` rejected the log of `pendubotd --duration 0`, which holds
    // no state. Row 5: a FIFO as LOG blocked for ever.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("empty.mcap");
    let (handle, sink) =
        pendubot_log::spawn_writer(&log, pendubot_log::WriterOptions::default()).unwrap();
    drop(sink);
    handle.join().unwrap();
    let o = pendubot(&["log", "info", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("complete"));

    let fifo = dir.path().join("fifo.mcap");
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    let o = pendubot(&["log", "info", fifo.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a regular file"), "{}", stderr(&o));
}

#[test]
fn identify_write_into_a_device_is_refused_not_blocked() {
    // Row 5: `identify … --write /dev/full` blocked or failed unclearly.
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("excite.mcap");
    let o = pendubot(&[
        "sim",
        "--config",
        &config(),
        "--mode",
        "excite",
        "--duration",
        "15",
        "--log",
        log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = pendubot(&["identify", log.to_str().unwrap(), "--write", "/dev/full"]);
    // A bad `--write` target is a usage error: exit 2, like a bad configuration file.
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a regular file"), "{}", stderr(&o));
}
