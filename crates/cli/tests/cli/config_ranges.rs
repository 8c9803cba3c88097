//! Regression tests of issue 23, rows 8, 12 and 13, through `pendubot`: the configuration's
//! physical ranges, the errors of two keys together, and included files. The library's own
//! tests (`pendubot_config`'s `range_tests`) cover every key; these check what a user sees.

use crate::common::{config, pendubot, stderr};

#[test]
fn sim_refuses_a_one_count_encoder_and_a_1e308_gain_naming_the_key_and_the_set() {
    // Row 8: both ran to the end (exit 0), never upright.
    let c = config();
    for (set, key) in [
        (
            "sim.encoder_counts_per_rev=1",
            "key `sim.encoder_counts_per_rev`",
        ),
        ("gains.upright.k=[1e308,0,0,0]", "key `upright.k.0`"),
        ("gains.bootstrap.lambda=1e308", "key `bootstrap.lambda`"),
        ("sets.c_hat_u=1e308", "key `c_hat_u`"),
    ] {
        let o = pendubot(&["sim", "--config", &c, "--duration", "0.1", "--set", set]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(key), "{set}: {err}");
        assert!(err.contains(&format!("--set {set}")), "{set}: {err}");
    }
}

#[test]
fn bench_grid_refuses_a_scale_outside_the_plants_range_before_any_run() {
    // Row 8: `bench grid --scales 1e308` ran every cell, never upright.
    let o = pendubot(&[
        "bench",
        "grid",
        "--config",
        &config(),
        "--runs",
        "1",
        "--duration",
        "1",
        "--scales",
        "1e308",
    ]);
    let err = stderr(&o);
    // A usage error (issue 23, row 6): exit 2.
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--scales") && err.contains("θ1 × 1e308"),
        "{err}"
    );
    assert!(err.contains("(0, 1000]"), "{err}");
    // No cell ran: no grid table, no summary line.
    assert!(
        !String::from_utf8_lossy(&o.stdout).contains("upright"),
        "{err}"
    );
}

#[test]
fn a_set_refused_because_of_another_keys_default_names_both_keys_and_the_set() {
    // Row 13: `pendubot.toml:65: key planner.min_horizon_s: must not exceed … got 0.2`, with
    // no `--set` named.
    let o = pendubot(&[
        "sim",
        "--config",
        &config(),
        "--duration",
        "0.1",
        "--set",
        "planner.horizon_s=5.0",
    ]);
    // (The repository's file sets planner.min_horizon_s since issue 24; max_horizon_s is left
    // at its default.)
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("key `planner.horizon_s`")
            && err.contains("planner.max_horizon_s = 3 s (the default)")
            && err.contains("--set planner.horizon_s=5.0"),
        "{err}"
    );
    assert!(!err.contains("pendubot.toml:65"), "{err}");
}

#[test]
fn an_included_proc_file_or_the_main_file_is_refused_naming_its_files_key() {
    // Row 12: `/proc/self/status:1: invalid TOML…` with no key named.
    let c = config();
    for (set, named, why) in [
        (
            "files.schedule_r_to_u=/proc/self/status",
            "key `files.schedule_r_to_u`",
            "procfs",
        ),
        (
            "files.sets=pendubot.toml",
            "key `files.sets`",
            "the main configuration file itself",
        ),
    ] {
        let o = pendubot(&["sim", "--config", &c, "--duration", "0.1", "--set", set]);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{set}: {err}");
        assert!(err.contains(named) && err.contains(why), "{set}: {err}");
    }
}
