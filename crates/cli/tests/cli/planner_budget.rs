//! Issue 23, row 2: planner settings whose cycle cannot fit its replanning period are refused
//! at load, naming the keys, and any accepted settings finish, their cycles bounded by the
//! budget counted in virtual time.

use crate::common::{config, pendubot, stderr};

/// HEAVY of issue 23, with `every_periods` given.
fn heavy(every_periods: &str) -> Vec<String> {
    [
        "planner.dt_s=0.0005",
        "planner.horizon_s=10",
        "planner.max_horizon_s=10",
        "planner.iterations=1000",
        every_periods,
    ]
    .iter()
    .flat_map(|s| ["--set".to_string(), s.to_string()])
    .collect()
}

fn sim(extra: &[String]) -> std::process::Output {
    let c = config();
    let mut args = vec![
        "sim",
        "--config",
        &c,
        "--start",
        "random",
        "--seed",
        "7",
        "--duration",
        "2",
        "--summary",
        "-",
    ];
    args.extend(extra.iter().map(String::as_str));
    pendubot(&args)
}

#[test]
fn row2_heavy_planner_settings_are_refused_at_load_naming_the_keys_and_the_set() {
    let out = sim(&heavy("planner.every_periods=1"));
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    for k in [
        "planner.max_horizon_s",
        "planner.dt_s",
        "planner.every_periods",
        "--set",
    ] {
        assert!(err.contains(k), "{k} not named:\n{err}");
    }
    assert!(out.stdout.is_empty(), "a refused run printed a summary");
}

#[test]
fn row2_heavy_plans_in_an_accepted_replanning_period_finish_within_their_budget() {
    // The shortest replanning period the check accepts for HEAVY's 20 000-knot plans: every
    // cycle ends at its budget of work (the run took minutes without one).
    let out = sim(&heavy("planner.every_periods=80"));
    assert!(out.status.success(), "{}", stderr(&out));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).expect("summary JSON");
    assert!(
        summary["duration_s"].as_f64().is_some_and(|d| d >= 1.99),
        "{summary}"
    );
}
