//! The field's benchmark protocols (issue 19): `bench robustness --protocol dfki-v2` and
//! `bench knockdown --protocol icra2025-sim` on small grids — the criteria under the
//! benchmark's names, the model cases named after the physical parameter (or θ in the θ-form),
//! results independent of `--jobs`, and an unknown protocol refused listing the known ones.

use crate::common::{ok, pendubot, root};
use serde_json::Value;

fn json(args: &[&str], jobs: usize, name: &str) -> Value {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join(format!("{name}.json"));
    let mut a: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    a.extend([
        "--jobs".into(),
        jobs.to_string(),
        "--json".into(),
        path.display().to_string(),
    ]);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    for k in ["command", "jobs", "wall_s"] {
        v.as_object_mut().unwrap().remove(k);
    }
    v
}

const SMALL: [&str; 8] = [
    "--values",
    "2",
    "--noise-runs",
    "1",
    "--perturbation-runs",
    "1",
    "--seed",
    "3",
];

#[test]
fn dfki_v2_names_the_benchmarks_criteria_and_does_not_depend_on_jobs() {
    let mut args = vec!["bench", "robustness", "--protocol", "dfki-v2"];
    args.extend(SMALL);
    let one = json(&args, 1, "one");
    let two = json(&args, 2, "two");
    assert_eq!(one, two);
    assert_eq!(one["protocol"], "dfki-v2");
    assert_eq!(one["model_form"], "theta");
    let mut mean = 0.0;
    for n in [
        "model",
        "velocity_noise",
        "torque_noise",
        "motor_response",
        "delay",
        "perturbation",
    ] {
        mean += one["criteria"][n]["score"].as_f64().unwrap() / 6.0;
    }
    assert!((one["overall"].as_f64().unwrap() - mean).abs() < 1e-12);
    assert!(one["angle_noise"]["score"].is_f64());
    // θ-form: θ1…θ5 scaled, b and cf absolute (an even --values gets one more, as the
    // benchmark's get_par_list does).
    let model = one["criteria"]["model"]["cases"].as_array().unwrap();
    for p in ["theta1", "theta5", "b1", "b2", "cf1", "cf2"] {
        let cases: Vec<&Value> = model.iter().filter(|c| c["parameter"] == p).collect();
        assert_eq!(cases.len(), 3, "{p}");
        if p.starts_with("cf") {
            let v: Vec<f64> = cases.iter().map(|c| c["value"].as_f64().unwrap()).collect();
            assert_eq!(v, [-0.2, 0.0, 0.2], "{p}");
        }
        if p.starts_with("theta") {
            assert_eq!(cases[1]["scale"].as_f64(), Some(1.0), "{p}");
        }
    }
    let delays: Vec<f64> = one["criteria"]["delay"]["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["value"].as_f64().unwrap())
        .collect();
    assert_eq!(delays, [0.0, 0.04]);
}

#[test]
fn dfki_v2_on_the_physical_rig_names_the_physical_parameters() {
    let config = root().join("config/rigs/dfki-c1/pendubot.toml");
    let mut args = vec![
        "bench",
        "robustness",
        "--protocol",
        "dfki-v2",
        "--config",
        config.to_str().unwrap(),
    ];
    args.extend(SMALL);
    let v = json(&args, 2, "rig");
    assert_eq!(v["model_form"], "physical");
    let model = v["criteria"]["model"]["cases"].as_array().unwrap();
    let names: Vec<&str> = model
        .iter()
        .map(|c| c["parameter"].as_str().unwrap())
        .collect();
    for p in [
        "Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2", "I2", "b2", "cf2",
    ] {
        assert_eq!(names.iter().filter(|n| **n == p).count(), 3, "{p}");
    }
    let m2: Vec<&Value> = model.iter().filter(|c| c["parameter"] == "m2").collect();
    let nominal = m2[1]["nominal"].as_f64().unwrap();
    assert!((nominal - 0.6255677234174437).abs() < 1e-12);
    assert!((m2[0]["value"].as_f64().unwrap() - 0.75 * nominal).abs() < 1e-12);
}

#[test]
fn icra2025_knockdown_runs_its_pid_resets_the_same_for_any_jobs() {
    let args = [
        "bench",
        "knockdown",
        "--protocol",
        "icra2025-sim",
        "--runs",
        "2",
        "--seed",
        "4",
    ];
    let one = json(&args, 1, "k1");
    let two = json(&args, 2, "k2");
    assert_eq!(one, two);
    assert_eq!(one["protocol"], "icra2025-sim");
    let cmd = one["episodes"][0]["command"].as_str().unwrap();
    assert!(cmd.contains("--reset-law icra2025"), "{cmd}");
    let s = one["score"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&s));
}

#[test]
fn an_unknown_protocol_is_a_usage_error_listing_the_known_ones() {
    for (bench, known) in [
        ("robustness", ["pendubot", "dfki-v2"]),
        ("knockdown", ["pendubot", "icra2025-sim"]),
    ] {
        let out = pendubot(&["bench", bench, "--protocol", "dfki-v9"]);
        assert_eq!(out.status.code(), Some(2), "{bench}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("dfki-v9"), "{err}");
        for k in known {
            assert!(err.contains(k), "{bench}: {err}");
        }
    }
}
