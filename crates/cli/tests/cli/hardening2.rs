//! Regression tests of issue 23 ("Hardening, second round"), the command line's rows: usage
//! errors exit 2 before any run (6, with a proptest over `bench` and `sim` argument vectors),
//! `bench --duration` has `sim`'s range (7), image and write errors name the file once and the
//! cause once (9, 10), `-` is stdout or refused (11), and `--live` against `live.enabled`
//! (16). Each test is named after its row.

use crate::common::{
    config, first_line_then_close, pendubot, pendubot_in, pendubot_within, short_log, stderr,
};
use proptest::prelude::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// How long a usage error may take: generous (it takes milliseconds), and a regression that
/// starts a run fails at this deadline instead of hanging the suite.
const DEADLINE: Duration = Duration::from_secs(30);

/// A usage error: exit 2, an `error:` on stderr naming `named`, nothing on stdout.
fn assert_usage_error(args: &[&str], named: &str) {
    let (code, out, err, _) = pendubot_within(args, DEADLINE);
    assert_eq!(code, Some(2), "{args:?}: {err}");
    assert!(
        err.contains("error") && err.contains(named),
        "{args:?}: {err}"
    );
    assert!(out.is_empty(), "{args:?} printed on stdout: {out}");
    for debug_text in ["ImageError", "Unsupported", "Custom {", "Os {"] {
        assert!(!err.contains(debug_text), "{args:?}: {err}");
    }
}

#[test]
fn row6_argument_checks_of_bench_and_model_exit_2_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let png_dir = dir.path().join("d.png");
    std::fs::create_dir(&png_dir).unwrap();
    let x_jpg = dir.path().join("x.jpg");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["bench", "global", "--runs", "0"], "--runs"),
        (vec!["bench", "global", "--jobs", "0"], "--jobs"),
        (vec!["bench", "knockdown", "--jobs", "5000"], "--jobs"),
        (vec!["bench", "grid", "--scales", "0"], "--scales"),
        (vec!["bench", "grid", "--scales", "1.1,nan"], "--scales"),
        (vec!["bench", "grid", "--thetas", "8"], "--thetas"),
        (vec!["bench", "robustness", "--values", "1"], "--values"),
        (
            vec!["bench", "robustness", "--noise-runs", "0"],
            "--noise-runs",
        ),
        (
            vec!["bench", "global", "--plot", x_jpg.to_str().unwrap()],
            "x.jpg",
        ),
        (
            vec!["bench", "global", "--plot", png_dir.to_str().unwrap()],
            "d.png",
        ),
        (vec!["model", "linearize", "--at", "bogus"], "bogus"),
        (
            vec!["plot", "a.mcap", "-o", "a.png", "--width", "10"],
            "--width",
        ),
        // A product of in-range counts beyond the seeds' stride (run i is seed·10⁶ + i).
        (
            vec![
                "bench", "grid", "--runs", "1000000", "--thetas", "1,2", "--scales", "1.1",
            ],
            "--runs",
        ),
    ];
    for (args, named) in cases {
        assert_usage_error(&args, named);
    }
    assert!(!x_jpg.exists());
}

/// The flags of one command for the proptest: cheap valid values (a run would be short if
/// the bad item were accepted, and would write into the case's folder `{tmp}`).
#[derive(Debug)]
struct Cmd {
    words: &'static [&'static str],
    valid: &'static [(&'static str, &'static str)],
}

const BENCH_COMMON: &[(&str, &str)] = &[
    ("--seed", "3"),
    ("--jobs", "1"),
    ("--json", "{tmp}/r.json"),
    ("--plot", "{tmp}/p.png"),
];

const COMMANDS: &[Cmd] = &[
    Cmd {
        words: &["bench", "global"],
        valid: &[("--runs", "1"), ("--duration", "0.5")],
    },
    Cmd {
        words: &["bench", "grid"],
        valid: &[
            ("--runs", "1"),
            ("--duration", "0.5"),
            ("--scales", "1.1"),
            ("--thetas", "1"),
        ],
    },
    Cmd {
        words: &["bench", "robustness"],
        valid: &[
            ("--values", "2"),
            ("--noise-runs", "1"),
            ("--perturbation-runs", "1"),
        ],
    },
    Cmd {
        words: &["bench", "knockdown"],
        valid: &[("--runs", "1")],
    },
    Cmd {
        words: &["sim"],
        valid: &[
            ("--duration", "0.5"),
            ("--seed", "3"),
            ("--log", "{tmp}/l.mcap"),
            ("--summary", "{tmp}/s.json"),
        ],
    },
];

/// A count that no count flag takes: ≤ 0, a fraction, too large, not a number.
fn bad_count(max: u64) -> BoxedStrategy<String> {
    prop_oneof![
        (i64::MIN..=0).prop_map(|v| v.to_string()),
        ((max + 1)..u64::MAX).prop_map(|v| v.to_string()),
        "[0-9]{1,3}\\.[0-9]{1,3}",
        "[a-z]{1,6}",
        Just(String::new()),
        Just("99999999999999999999999".to_string()),
    ]
    .boxed()
}

/// A duration neither `sim` nor a bench takes: ≤ 0, beyond 86 400 s, not finite, not a number.
fn bad_duration() -> BoxedStrategy<String> {
    prop_oneof![
        (-1e9..=0.0f64).prop_map(|v| v.to_string()),
        (86_400.001..1e300f64).prop_map(|v| v.to_string()),
        Just("inf".to_string()),
        Just("NaN".to_string()),
        Just("1e308".to_string()),
        "[a-z]{1,6}",
    ]
    .boxed()
}

/// A bad value for `flag` of a bench or of `sim`.
fn bad_value(flag: &'static str) -> BoxedStrategy<String> {
    let s = |v: &[&str]| {
        let v: Vec<String> = v.iter().map(|x| x.to_string()).collect();
        proptest::sample::select(v).boxed()
    };
    match flag {
        "--runs" | "--noise-runs" | "--perturbation-runs" => bad_count(1_000_000),
        "--jobs" => bad_count(1024),
        "--values" => prop_oneof![Just("1".to_string()), bad_count(1000)].boxed(),
        "--thetas" => prop_oneof![(8u64..1000).prop_map(|v| v.to_string()), bad_count(7)].boxed(),
        "--duration" => bad_duration(),
        "--scales" => prop_oneof![
            (-1e9..=0.0f64).prop_map(|v| v.to_string()),
            s(&["inf", "nan", "1.1,x", "abc"]),
        ]
        .boxed(),
        "--seed" => s(&["-1", "abc", "1.5", "18446744073709551616"]),
        "--plot" => prop_oneof![
            "\\{tmp\\}/[a-z]{1,6}\\.(jpg|gif|txt)",
            "\\{tmp\\}/[a-z]{1,6}",
            "\\{tmp\\}/no/[a-z]{1,5}\\.png",
            s(&["-", "{tmp}", "{tmp}/d.png", ""]),
        ]
        .boxed(),
        "--json" => prop_oneof![
            "\\{tmp\\}/no/[a-z]{1,5}\\.json",
            s(&["{tmp}", "{tmp}/d.png", ""]),
        ]
        .boxed(),
        "--log" => prop_oneof![
            "\\{tmp\\}/no/[a-z]{1,5}\\.(mcap|csv)",
            s(&["-", "{tmp}", "{tmp}/exists.mcap", "{tmp}/d.png"]),
        ]
        .boxed(),
        "--summary" => prop_oneof![
            "\\{tmp\\}/no/[a-z]{1,5}\\.json",
            s(&["{tmp}", "{tmp}/d.png"]),
        ]
        .boxed(),
        "--x0" => s(&["1,2", "a,b,c,d", "1,2,3,inf"]),
        "--start" => "(sideways|up|down|[a-z]{8})".boxed(),
        "--disturb" => s(&["1:3:1:1", "x", "1:1:1:0"]),
        "--gauss" => s(&["1:1:1:0", "1:3:1:0.1", "1:1:inf:0.1"]),
        "--reset" => s(&["-1:0.2:1:1", "1:0:1:1", "1:0.2:1"]),
        "--mode" => s(&["fast", ""]),
        "--planner-driver" => s(&["bogus", ""]),
        "--set" => s(&[
            "sim.substeps=4294967295",
            "sets=5",
            "log.queue_capacity=1000000000",
            "nokey",
        ]),
        "--config" => Just("{tmp}/missing.toml".to_string()).boxed(),
        other => unreachable!("no bad values for {other}"),
    }
}

/// The bad item of a case: a flag of the command (or one both take) with a bad value, or an
/// argument the command does not know.
fn bad_item(cmd: &'static Cmd) -> BoxedStrategy<Vec<String>> {
    let mut flags: Vec<&'static str> = cmd.valid.iter().map(|(f, _)| *f).collect();
    if cmd.words[0] == "bench" {
        flags.extend(BENCH_COMMON.iter().map(|(f, _)| *f));
        flags.push("--planner-driver");
    } else {
        flags.extend([
            "--x0",
            "--start",
            "--disturb",
            "--gauss",
            "--reset",
            "--mode",
        ]);
    }
    flags.extend(["--set", "--config"]);
    let flag_and_value = proptest::sample::select(flags)
        .prop_flat_map(|f| bad_value(f).prop_map(move |v| vec![f.to_string(), v]));
    prop_oneof![
        4 => flag_and_value,
        1 => "--zz[a-z]{1,6}".prop_map(|f| vec![f]),
        1 => "[a-z]{3,6}".prop_map(|w| vec![w]),
    ]
    .boxed()
}

/// A case: the command, its valid flags (all but the bad one, in a shuffled order) with the
/// bad item at a random place among them.
fn case() -> impl Strategy<Value = Vec<String>> {
    (0..COMMANDS.len())
        .prop_flat_map(|i| {
            let cmd = &COMMANDS[i];
            (Just(cmd), bad_item(cmd), any::<u64>(), 0usize..16)
        })
        .prop_map(|(cmd, bad, shuffle, at)| {
            let mut valid: Vec<(&str, &str)> = cmd.valid.to_vec();
            if cmd.words[0] == "bench" {
                valid.extend_from_slice(BENCH_COMMON);
            }
            valid.retain(|(f, _)| *f != bad[0]);
            fastrand::Rng::with_seed(shuffle).shuffle(&mut valid);
            let mut items: Vec<Vec<String>> = valid
                .iter()
                .map(|(f, v)| vec![f.to_string(), v.to_string()])
                .collect();
            items.insert(at % (items.len() + 1), bad);
            let mut args: Vec<String> = cmd.words.iter().map(|w| w.to_string()).collect();
            args.extend(items.into_iter().flatten());
            args
        })
}

/// The case's folder: a `d.png` folder and an `exists.mcap` file, nothing else.
fn case_folder() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir(dir.path().join("d.png")).unwrap();
    std::fs::write(dir.path().join("exists.mcap"), b"keep").unwrap();
    dir
}

fn entries(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn with_folder(args: &[String], dir: &Path) -> Vec<String> {
    let d = dir.to_str().unwrap();
    let mut v: Vec<String> = args.iter().map(|a| a.replace("{tmp}", d)).collect();
    // The repository's configuration, unless the case's bad item is a `--config` (given
    // twice, it would be a usage error of its own).
    if !args.iter().any(|a| a == "--config") {
        v.extend(["--config".to_string(), config()]);
    }
    v
}

#[test]
fn row6_the_proptests_valid_flags_run_and_write_their_outputs() {
    // Without the bad item each case's command line is valid (so the proptest's exit 2 is the
    // bad item's), short, and writes only into its folder.
    for cmd in COMMANDS {
        let dir = case_folder();
        let mut args: Vec<String> = cmd.words.iter().map(|w| w.to_string()).collect();
        for (f, v) in cmd.valid.iter().chain(if cmd.words[0] == "bench" {
            BENCH_COMMON
        } else {
            &[]
        }) {
            args.extend([f.to_string(), v.to_string()]);
        }
        let args = with_folder(&args, dir.path());
        let (code, _, err, _) = pendubot_within(&args, Duration::from_secs(300));
        assert_eq!(code, Some(0), "{args:?}: {err}");
        let written = entries(dir.path()).len() - 2;
        assert!(written >= 2, "{args:?} wrote {:?}", entries(dir.path()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: None,
        // A failing case may run to the deadline: shrink it a few steps only.
        max_shrink_iters: 16,
        ..ProptestConfig::default()
    })]

    #[test]
    fn row6_every_usage_error_of_bench_and_sim_exits_2_before_any_run(args in case()) {
        let dir = case_folder();
        let before = entries(dir.path());
        let args = with_folder(&args, dir.path());
        // A usage error takes milliseconds; the deadline (a kill: no exit code) only stops a
        // regression's run, which would also print its summary on stdout and write outputs.
        let (code, out, err, _) = pendubot_within(&args, DEADLINE);
        prop_assert_eq!(code, Some(2), "{:?}: {}", args, err);
        prop_assert!(err.contains("error"), "{:?}: {}", args, err);
        prop_assert!(!err.contains("panicked"), "{:?}: {}", args, err);
        prop_assert!(out.is_empty(), "{:?} printed {:?}", args, out);
        prop_assert_eq!(entries(dir.path()), before, "{:?} wrote a file", args);
    }
}

#[test]
fn row7_bench_duration_has_the_range_of_sim() {
    // `bench global --runs 2 --duration 1e308` ran for ever; sim refused it.
    let refusal = |args: &[&str]| {
        let (code, _, err, _) = pendubot_within(args, DEADLINE);
        assert_eq!(code, Some(2), "{args:?}: {err}");
        // clap's "invalid value 'V' for '--duration <DURATION>': <the range's message>"
        err.split("': ")
            .nth(1)
            .unwrap_or(err.as_str())
            .lines()
            .next()
            .unwrap()
            .to_string()
    };
    for bad in ["1e308", "86400.5", "0", "nan"] {
        let sim = refusal(&["sim", "--duration", bad]);
        assert!(sim.contains("86400"), "{sim}");
        for bench in ["global", "grid"] {
            let b = refusal(&["bench", bench, "--runs", "2", "--duration", bad]);
            assert_eq!(b, sim, "bench {bench} --duration {bad}");
        }
    }
    // The upper end itself is in range for both: the error is the other flag's.
    for (args, other) in [
        (vec!["sim", "--duration", "86400", "--x0", "1,2"], "--x0"),
        (
            vec!["bench", "global", "--duration", "86400", "--runs", "0"],
            "--runs",
        ),
    ] {
        let (_, _, err, _) = pendubot_within(&args, DEADLINE);
        assert!(!err.contains("--duration") && err.contains(other), "{err}");
    }
}

#[test]
fn row9_image_errors_are_plain_and_bench_checks_its_plot_before_the_runs() {
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let log = log.to_str().unwrap();
    let noext = dir.path().join("noext");
    let png_dir = dir.path().join("d.png");
    std::fs::create_dir(&png_dir).unwrap();
    assert_usage_error(&["plot", log, "-o", "/dev/full"], "/dev/full");
    assert_usage_error(&["plot", log, "-o", noext.to_str().unwrap()], "noext");
    assert_usage_error(&["plot", log, "-o", png_dir.to_str().unwrap()], "d.png");
    assert!(!noext.exists());
    // Before the runs: exit 2 at once, no summary line of a run on stdout.
    let args: Vec<String> = ["bench", "global", "--runs", "1000", "--plot"]
        .iter()
        .map(|s| s.to_string())
        .chain([png_dir.display().to_string()])
        .collect();
    let (code, out, err, _) = pendubot_within(&args, DEADLINE);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        out.is_empty() && err.contains("d.png") && err.contains("directory"),
        "{err}"
    );

    // A PNG whose write fails: the file named once, the I/O cause once, exit 1.
    let full = dir.path().join("full.png");
    std::os::unix::fs::symlink("/dev/full", &full).unwrap();
    let full = full.to_str().unwrap();
    for args in [
        vec!["plot", log, "-o", full],
        vec![
            "bench",
            "global",
            "--runs",
            "1",
            "--duration",
            "0.5",
            "--plot",
            full,
        ],
    ] {
        let o = pendubot(&args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert_eq!(err.matches("full.png").count(), 1, "{err}");
        assert_eq!(err.matches("No space left on device").count(), 1, "{err}");
        assert!(
            !err.contains("ImageError") && !err.contains("Custom"),
            "{err}"
        );
    }
}

/// The `error:` line of a run that must fail with exit 1.
fn write_error(o: &std::process::Output) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    err.lines()
        .find(|l| l.starts_with("error:"))
        .unwrap_or_else(|| panic!("no error line: {err}"))
        .to_string()
}

#[test]
fn row10_a_write_error_names_the_file_once_and_the_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let log = log.to_str().unwrap();
    let e = write_error(&pendubot(&["log", "export", log, "--csv", "/dev/full"]));
    assert_eq!(e.matches("/dev/full").count(), 1, "{e}");
    assert_eq!(e.matches("No space left on device").count(), 1, "{e}");

    // `sim --log X.csv` and `--summary FILE` on a full disk (X.csv a link to /dev/full).
    let csv = dir.path().join("x.csv");
    std::os::unix::fs::symlink("/dev/full", &csv).unwrap();
    let c = config();
    for (flag, path) in [("--log", csv.to_str().unwrap()), ("--summary", "/dev/full")] {
        let e = write_error(&pendubot(&[
            "sim",
            "--config",
            &c,
            "--duration",
            "0.5",
            flag,
            path,
        ]));
        assert_eq!(e.matches(path).count(), 1, "{e}");
        assert_eq!(e.matches("No space left on device").count(), 1, "{e}");
    }

    // `sim --log x.mcap` on a full disk: a file-size limit of 32 KiB (the signal it raises
    // ignored) makes the writer's writes fail as a full disk does.
    let mcap = dir.path().join("x.mcap");
    let o = Command::new("sh")
        .args(["-c", "ulimit -f 64; trap '' XFSZ; exec \"$0\" \"$@\""])
        .arg(env!("CARGO_BIN_EXE_pendubot"))
        .args(["sim", "--config", &c, "--duration", "10", "--log"])
        .arg(&mcap)
        .output()
        .unwrap();
    let e = write_error(&o);
    assert_eq!(e.matches("x.mcap").count(), 1, "{e}");
    assert_eq!(e.matches("File too large").count(), 1, "{e}");
}

#[test]
fn row10_a_closed_pipe_behind_a_stdout_path_is_a_quiet_exit_0() {
    // `log export --csv /dev/stdout | head -1` exited 1 with "Broken pipe".
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let log = log.to_str().unwrap();
    for out in ["/dev/stdout", "-"] {
        let (code, line, err) = first_line_then_close(&["log", "export", log, "--csv", out]);
        assert!(line.starts_with("t,phi1_hat"), "{line}");
        assert_eq!(code, Some(0), "--csv {out}: {err}");
        assert!(
            !err.contains("error") && !err.contains("Broken pipe"),
            "{err}"
        );
    }
}

#[test]
fn row11_dash_is_stdout_for_csv_and_json_and_refused_for_a_log_and_a_plot() {
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let log = log.to_str().unwrap();
    let cwd = tempfile::tempdir().unwrap();
    let c = config();

    let o = pendubot_in(cwd.path(), &["log", "export", log, "--csv", "-"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("to stdout"), "{}", stderr(&o));
    let csv = String::from_utf8(o.stdout).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(lines[0].starts_with("t,phi1_hat"), "{}", lines[0]);
    // 2 s at 2 kHz: one line per period, the header first.
    assert!(lines.len() > 3000, "{} lines", lines.len());

    let o = pendubot_in(
        cwd.path(),
        &[
            "bench",
            "global",
            "--config",
            &c,
            "--runs",
            "2",
            "--duration",
            "0.5",
            "--json",
            "-",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("stdout is the JSON");
    assert_eq!(v["runs"], 2, "{v}");
    // The summary for people went to stderr.
    assert!(stderr(&o).contains("global: "), "{}", stderr(&o));

    for (args, named) in [
        (vec!["sim", "--config", &c, "--log", "-"], "--log"),
        (vec!["plot", log, "-o", "-"], "stdout"),
        (vec!["bench", "global", "--plot", "-"], "stdout"),
    ] {
        let o = pendubot_in(cwd.path(), &args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(named), "{args:?}: {}", stderr(&o));
    }
    assert!(
        std::fs::read_dir(cwd.path()).unwrap().next().is_none(),
        "a file named `-` was written"
    );
}

#[test]
fn row16_live_wins_over_live_enabled_false_with_a_warning_and_a_flag_over_its_set() {
    let c = config();
    // Port 0: any free port, so the test does not need 8765.
    let o = pendubot(&[
        "sim",
        "--config",
        &c,
        "--duration",
        "0.3",
        "--realtime",
        "--live",
        "--set",
        "live.enabled=false",
        "--set",
        "live.bind=\"127.0.0.1:0\"",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: --live wins over --set live.enabled=false"),
        "{err}"
    );
    assert!(
        err.contains("Foxglove live view on ws://127.0.0.1:"),
        "{err}"
    );

    // The same rule for `--seed` and `--set sim.seed`.
    let o = pendubot(&[
        "sim",
        "--config",
        &c,
        "--duration",
        "0.2",
        "--seed",
        "5",
        "--set",
        "sim.seed=7",
        "--summary",
        "-",
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(s["seed"], 5, "{s}");
    assert!(
        err.contains("warning: --seed 5 wins over --set sim.seed=7"),
        "{err}"
    );

    // No contradiction, no warning.
    let o = pendubot(&["sim", "--config", &c, "--duration", "0.2", "--seed", "5"]);
    assert!(
        o.status.success() && !stderr(&o).contains("warning"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn log_export_refuses_to_write_over_the_log_it_reads() {
    // Found beside row 11: `--csv` naming the log itself (or a link to it) truncated the log.
    let dir = tempfile::tempdir().unwrap();
    let log = short_log(dir.path());
    let link = dir.path().join("link.csv");
    std::os::unix::fs::symlink(&log, &link).unwrap();
    let before = std::fs::read(&log).unwrap();
    for out in [&log, &link] {
        let o = pendubot(&[
            "log",
            "export",
            log.to_str().unwrap(),
            "--csv",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("the log itself"), "{}", stderr(&o));
    }
    assert_eq!(std::fs::read(&log).unwrap(), before);
}
