//! Integration tests of `pendubot bench`: on small N, the JSON keys of the contract,
//! determinism for a seed whatever `--jobs`, failures listed with a `pendubot sim …` command
//! that reproduces them (run through the binary), the plots, and clear errors for bad
//! arguments.

use crate::common::{Png, ok, pendubot};
use serde_json::Value;
use std::path::Path;

/// Runs a bench with `--jobs jobs --json`, returns the parsed report.
fn report(dir: &Path, args: &[&str], jobs: usize) -> Value {
    let name: String = args[1..]
        .join("_")
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .take(120)
        .collect();
    let json = dir.join(format!("{name}-jobs{jobs}.json"));
    let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    a.extend([
        "--jobs".into(),
        jobs.to_string(),
        "--json".into(),
        json.display().to_string(),
    ]);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

/// The report without the keys that depend on the invocation (command, jobs, wall time).
fn invariant(v: &Value) -> Value {
    let mut v = v.clone();
    for k in ["command", "jobs", "wall_s"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

/// The report of `args` with `--jobs 1`, checked equal (but for the wall time and the command
/// line) to the one with `--jobs 2`, with the keys every report has.
fn same_for_one_and_two_jobs(dir: &Path, args: &[&str], seed: u64) -> Value {
    let one = report(dir, args, 1);
    let two = report(dir, args, 2);
    assert_eq!(invariant(&one), invariant(&two));
    assert_common_keys(&one, seed, 1);
    one
}

fn assert_common_keys(v: &Value, seed: u64, jobs: u64) {
    assert!(v["command"].as_str().unwrap().contains("bench"), "{v}");
    let sha = v["config_sha256"].as_str().unwrap();
    assert_eq!(sha.len(), 64);
    assert!(sha.chars().all(|c| c.is_ascii_hexdigit()));
    assert_eq!(v["seed"].as_u64(), Some(seed));
    assert_eq!(v["jobs"].as_u64(), Some(jobs));
    assert!(v["wall_s"].as_f64().unwrap() > 0.0);
    assert!(v["config"].as_str().unwrap().contains("[sim]"));
}

/// Splits a command printed by the bench into words (single quotes as the bench writes them).
fn words(command: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    let mut any = false;
    for c in command.chars() {
        match c {
            '\'' => {
                quoted = !quoted;
                any = true;
            }
            ' ' if !quoted => {
                if any {
                    out.push(std::mem::take(&mut cur));
                    any = false;
                }
            }
            c => {
                cur.push(c);
                any = true;
            }
        }
    }
    if any {
        out.push(cur);
    }
    out
}

/// Runs a failure's `pendubot sim …` command and returns its JSON summary.
fn reproduce(command: &str) -> Value {
    let w = words(command);
    assert_eq!(&w[..2], ["pendubot", "sim"], "{command}");
    let mut args: Vec<&str> = w[1..].iter().map(String::as_str).collect();
    args.extend(["--summary", "-"]);
    serde_json::from_str(&ok(&args)).expect("sim --summary - prints JSON")
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn global_reports_the_contract_keys_the_same_for_any_jobs_and_failures_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    // Runs as long as the median swing-up time plus the one second `upright` needs: about
    // half of them end upright and half do not, whatever the controller's speed.
    let long = report(
        dir.path(),
        &[
            "bench",
            "global",
            "--runs",
            "12",
            "--duration",
            "30",
            "--seed",
            "4",
        ],
        2,
    );
    let median = long["upright_since_s"]["median"].as_f64().unwrap();
    let duration = format!("{:.3}", median + 1.0);
    let args = [
        "bench",
        "global",
        "--runs",
        "12",
        "--duration",
        &duration,
        "--seed",
        "4",
    ];
    let one = same_for_one_and_two_jobs(dir.path(), &args, 4);
    assert_eq!(one["runs"].as_u64(), Some(12));
    let succeeded = one["succeeded"].as_u64().unwrap();
    assert!((one["success_rate"].as_f64().unwrap() - succeeded as f64 / 12.0).abs() < 1e-12);
    for k in ["median", "p95", "p99", "max"] {
        assert!(one["upright_since_s"][k].is_f64(), "{k}: {one}");
    }
    assert!(one["throws"]["attempted"].as_u64().unwrap() >= succeeded);
    assert!(one["throws"]["timed_out"].is_u64());
    let failures = one["failures"].as_array().unwrap();
    assert_eq!(failures.len() as u64, 12 - succeeded);
    assert!(
        !failures.is_empty() && succeeded > 0,
        "the test needs both outcomes: {one}"
    );
    for f in failures.iter().take(2) {
        let command = f["command"].as_str().unwrap();
        assert!(
            command.contains(&format!("--seed {}", f["seed"])),
            "{command}"
        );
        let s = reproduce(command);
        assert_eq!(s["upright"], Value::Bool(false), "{command}");
        assert_eq!(
            floats(&s["final_state"]),
            floats(&f["final_state"]),
            "{command}"
        );
    }
    // A different seed gives different runs.
    let other = report(
        dir.path(),
        &[
            "bench",
            "global",
            "--runs",
            "12",
            "--duration",
            &duration,
            "--seed",
            "5",
        ],
        2,
    );
    assert_ne!(other["failures"], one["failures"]);
}

#[test]
fn robustness_scores_every_criterion_the_same_for_any_jobs_and_failures_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "bench",
        "robustness",
        "--values",
        "3",
        "--noise-runs",
        "3",
        "--perturbation-runs",
        "3",
        "--seed",
        "2",
    ];
    let one = same_for_one_and_two_jobs(dir.path(), &args, 2);
    let names = [
        "model",
        "measurement_noise",
        "torque_noise",
        "motor_response",
        "delay",
        "perturbation",
    ];
    let mut mean = 0.0;
    for n in names {
        let c = &one["criteria"][n];
        let cases = c["cases"].as_array().unwrap();
        let passed = cases
            .iter()
            .filter(|c| c["success"] == Value::Bool(true))
            .count();
        let score = c["score"].as_f64().unwrap();
        assert!(
            (score - passed as f64 / cases.len() as f64).abs() < 1e-12,
            "{n}"
        );
        for case in cases {
            assert!(
                case["parameter"].is_string() && case["value"].is_f64(),
                "{case}"
            );
        }
        mean += score / 6.0;
    }
    assert!((one["overall"].as_f64().unwrap() - mean).abs() < 1e-12);
    // The model cases name θ1..θ7 and the Coulomb frictions, 3 values each; a θ's value is a
    // scale factor, Coulomb friction's is N·m.
    let model = one["criteria"]["model"]["cases"].as_array().unwrap();
    let params: Vec<&str> = model
        .iter()
        .map(|c| c["parameter"].as_str().unwrap())
        .collect();
    for p in [
        "theta1", "theta2", "theta3", "theta4", "theta5", "theta6", "theta7", "coulomb1",
        "coulomb2",
    ] {
        assert_eq!(params.iter().filter(|q| **q == p).count(), 3, "{p}");
    }
    let values = |p: &str| -> Vec<f64> {
        model
            .iter()
            .filter(|c| c["parameter"] == p)
            .map(|c| c["value"].as_f64().unwrap())
            .collect()
    };
    assert_eq!(values("theta1"), vec![0.75, 1.0, 1.25]);
    assert_eq!(values("theta6"), vec![0.0, 1.0, 2.0]);
    assert_eq!(values("coulomb2"), vec![0.0, 0.1, 0.2]);
    let noise = one["criteria"]["measurement_noise"]["cases"]
        .as_array()
        .unwrap();
    assert_eq!(noise.len(), 3);
    assert!(noise.iter().all(|c| c["runs"].as_u64() == Some(3)));
    // The nominal plant at rest swings up within 10 s.
    let nominal = model
        .iter()
        .find(|c| c["parameter"] == "theta1" && c["value"] == 1.0);
    assert_eq!(nominal.unwrap()["success"], Value::Bool(true));
    // Failures (the open-loop throws miss on a 25 % heavier link 1) reproduce, including a
    // perturbation run with its Gaussian pulses when there is one.
    let failures = one["failures"].as_array().unwrap();
    assert!(!failures.is_empty());
    let mut picked: Vec<&Value> = failures.iter().take(1).collect();
    if let Some(p) = failures
        .iter()
        .find(|f| f["command"].as_str().unwrap().contains("--gauss"))
    {
        picked.push(p);
    }
    for f in picked {
        let command = f["command"].as_str().unwrap();
        let s = reproduce(command);
        assert_eq!(
            floats(&s["final_state"]),
            floats(&f["final_state"]),
            "{command}"
        );
    }
}

#[test]
fn knockdown_scores_uptime_the_same_for_any_jobs_and_episodes_reproduce() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("knockdown.png");
    let args = [
        "bench",
        "knockdown",
        "--runs",
        "2",
        "--seed",
        "3",
        "--plot",
        plot.to_str().unwrap(),
    ];
    let one = same_for_one_and_two_jobs(dir.path(), &args, 3);
    assert_eq!(one["runs"].as_u64(), Some(2));
    let episodes = one["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 2);
    let mut score = 0.0;
    let mut uptime = 0.0;
    for e in episodes {
        assert!(e["seed"].is_u64());
        let u = e["uptime_s"].as_f64().unwrap();
        assert!((e["score"].as_f64().unwrap() - u / 60.0).abs() < 1e-12);
        // From rest the arm is thrown up at once, so every episode has some uptime.
        assert!(u > 0.0 && u < 60.0, "{e}");
        score += e["score"].as_f64().unwrap() / 2.0;
        uptime += u / 2.0;
    }
    assert!((one["score"].as_f64().unwrap() - score).abs() < 1e-12);
    assert!((one["uptime_s"].as_f64().unwrap() - uptime).abs() < 1e-9);
    assert!(one["swingups"].as_u64().unwrap() >= 2);
    assert_eq!(floats(&one["link_lengths_m"]), vec![0.2, 0.2]);
    // An episode's command, with its 15 resets, ends where the bench's episode ended.
    let command = episodes[0]["command"].as_str().unwrap();
    assert_eq!(command.matches("--reset ").count(), 15, "{command}");
    let s = reproduce(command);
    assert_eq!(
        floats(&s["final_state"]),
        floats(&episodes[0]["final_state"])
    );
    let img = Png::open(&plot);
    assert_eq!(img.dimensions(), (1400, 900));
}

#[test]
fn global_plot_is_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let plot = dir.path().join("g.png");
    ok(&[
        "bench",
        "global",
        "--runs",
        "4",
        "--duration",
        "8",
        "--plot",
        plot.to_str().unwrap(),
    ]);
    let img = Png::open(&plot);
    assert_eq!(img.dimensions(), (1000, 600));
}

#[test]
fn bad_arguments_give_a_clear_error() {
    let cases: [(&[&str], &str); 7] = [
        (&["bench", "global", "--runs", "0"], "--runs"),
        (&["bench", "global", "--duration", "0"], "--duration"),
        (&["bench", "knockdown", "--jobs", "0"], "--jobs"),
        (&["bench", "global", "--plot", "out.jpg"], "PNG"),
        (
            &["bench", "global", "--json", "/no/such/folder/r.json"],
            "/no/such/folder",
        ),
        (
            &["bench", "robustness", "--set", "sim.motor_response=5"],
            "sim.motor_response",
        ),
        (&["bench", "robustness", "--values", "1"], "--values"),
    ];
    for (args, expect) in cases {
        let out = pendubot(args);
        // Usage and configuration errors alike: exit 2 (issue 23 row 6; they exited 1).
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    // A bad key in the configuration is a configuration error: exit code 2.
    let out = pendubot(&["bench", "global", "--set", "sim.torque_noise_nm=-1"]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn limit_reports_the_bound_ours_and_their_ratio_the_same_for_any_jobs() {
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "bench",
        "limit",
        "--runs",
        "4",
        "--duration",
        "5",
        "--seed",
        "2",
    ];
    let one = same_for_one_and_two_jobs(dir.path(), &args, 2);
    assert_eq!(one["runs"].as_u64(), Some(4));
    assert_eq!(one["torque_limit_nm"].as_f64(), Some(10.0));
    let results = one["results"].as_array().unwrap();
    assert_eq!(results.len(), 4);
    for r in results {
        let (b, o) = (r["bound_s"].as_f64(), r["ours_s"].as_f64());
        // Every one of these starts swings up under 10 N·m, and the bound is below ours.
        let (b, o) = (b.expect("a bound"), o.expect("upright"));
        assert!(b > 0.0 && b <= o, "{r}");
        assert!((r["ratio"].as_f64().unwrap() - o / b).abs() < 1e-12, "{r}");
    }
    for k in ["median", "p95", "max"] {
        assert!(one["ratio"][k].as_f64().unwrap() >= 1.0, "{k}: {one}");
    }
    assert!(one["worst"]["seed"].is_u64(), "{one}");
    assert_eq!(one["unreachable"].as_array().map(Vec::len), Some(0));
    // A plant 10 N·m cannot swing up within 0.3 s (links 25 and 30 times heavier): every start
    // says so, none gets a number.
    let weak = report(
        dir.path(),
        &[
            "bench",
            "limit",
            "--runs",
            "2",
            "--duration",
            "2",
            "--t-max",
            "0.3",
            "--set",
            "sim.plant.theta4=5.0",
            "--set",
            "sim.plant.theta5=2.0",
        ],
        2,
    );
    assert_eq!(
        weak["unreachable"].as_array().map(Vec::len),
        Some(2),
        "{weak}"
    );
    assert!(weak["results"][0]["bound_s"].is_null());
    assert!(weak["ratio"]["median"].is_null());
}

#[test]
fn ended_near_upright_counts_the_benchmarks_tolerance_which_a_creep_under_stiction_fails() {
    let dir = tempfile::tempdir().unwrap();
    let run = |set: &str| {
        let mut args = vec![
            "bench",
            "global",
            "--runs",
            "3",
            "--duration",
            "10",
            "--seed",
            "5",
        ];
        if !set.is_empty() {
            args.extend(["--set", set]);
        }
        report(dir.path(), &args, 2)
    };
    // On the design plant every run ends at A_u, by either criterion.
    let nominal = run("");
    assert_eq!(nominal["succeeded"].as_u64(), Some(3), "{nominal}");
    assert_eq!(nominal["ended_near_upright"].as_u64(), Some(3), "{nominal}");
    // Coulomb friction on the unactuated joint 2: κ_u keeps V_u under ĉ_u (upright by the
    // summary) while the arm creeps to a tilted balance far outside the benchmark's 0.35 rad.
    let creep = run("sim.coulomb_friction_nm=[0.0, 0.02]");
    assert_eq!(creep["succeeded"].as_u64(), Some(3), "{creep}");
    assert_eq!(creep["ended_near_upright"].as_u64(), Some(0), "{creep}");
}

#[test]
fn kappa_us_friction_compensation_from_design_lqr_holds_the_arm_upright_under_coulomb_friction() {
    // Issue 22: 0.05 / 0.03 N·m of Coulomb friction on the paper's plant. The paper's κ_u
    // loses every catch (the creep along φ1 = −φ2 leaves ĉ_u); with the compensation that
    // `design lqr` designs for that friction every run is caught, held and ends within the
    // benchmark's 0.35 rad / 1 rad/s of A_u.
    let designed: Value = serde_json::from_str(&ok(&[
        "design",
        "lqr",
        "--json",
        "--set",
        "gains.lqr.coulomb_nm=[0.05, 0.03]",
    ]))
    .unwrap();
    let a = &designed["upright"]["friction_nm"];
    let (a1, a2) = (a[0].as_f64().unwrap(), a[1].as_f64().unwrap());
    // a1 is more than ĉ1 (the observer's offset), a2 far more than ĉ2 (the target's move).
    assert!(a1 > 0.1 && a2 > 1.0, "{designed}");
    let dir = tempfile::tempdir().unwrap();
    let friction = "sim.coulomb_friction_nm=[0.05, 0.03]";
    let compensation = format!("gains.upright.friction_nm=[{a1}, {a2}]");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "global",
            "--runs",
            "6",
            "--duration",
            "10",
            "--seed",
            "5",
            "--set",
            friction,
        ];
        for e in extra {
            args.extend(["--set", e]);
        }
        report(dir.path(), &args, 2)
    };
    let plain = run(&[]);
    assert!(plain["succeeded"].as_u64().unwrap() < 6, "{plain}");
    let compensated = run(&[&compensation]);
    assert_eq!(compensated["succeeded"].as_u64(), Some(6), "{compensated}");
    assert_eq!(
        compensated["ended_near_upright"].as_u64(),
        Some(6),
        "{compensated}"
    );
}
