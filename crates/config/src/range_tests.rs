//! Tests of the ranges table, the errors of two keys together and of included files (issue 23,
//! rows 8, 12 and 13), and of `docs/configuration.md` against the code's ranges.

use super::*;
use crate::ranges::{RANGES, Range};
use crate::tests::Fixture;

/// A value just outside `r`'s lower or upper bound, written as `--set` takes it (None: the
/// bound is infinite).
fn outside(r: &Range, upper: bool) -> Option<f64> {
    let v = if upper {
        if r.hi.is_infinite() {
            return None;
        }
        match (r.hi_open, r.hi.fract() == 0.0) {
            (true, _) => r.hi,
            (false, true) => r.hi + 1.0,
            (false, false) => r.hi * 2.0,
        }
    } else {
        match (r.lo_open, r.lo.fract() == 0.0) {
            (true, _) => r.lo,
            (false, true) if r.lo == 0.0 => -1.0,
            (false, true) => r.lo - 1.0,
            (false, false) => r.lo / 2.0,
        }
    };
    // -1 is rt.cpu_dma_latency_us's "leave power management alone".
    Some(if r.or.is_some() && v == -1.0 { -2.0 } else { v })
}

/// `key=VALUE` with `v` in the key's shape: a scalar, or `v` first in an array or matrix of the
/// key's size (the other elements in range).
fn set_arg(key: &str, v: f64) -> String {
    let v = if v.fract() == 0.0 && v.abs() < 1e15 {
        format!("{}", v as i64)
    } else {
        format!("{v:?}")
    };
    let value = match key {
        "sim.coulomb_friction_nm" | "sim.atan_friction_nm" | "throw.design_coulomb_nm" => {
            format!("[{v}, 0]")
        }
        "gains.lqr.q" | "gains.upright.k" | "gains.rest.k" => format!("[{v}, 1, 1, 1]"),
        "gains.upright.p" | "gains.rest.p" => {
            format!("[[{v}, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]")
        }
        "gains.observer.l" | "gains.observer.l_throw" => {
            format!("[[{v}, 0], [0, 0], [0, 0], [0, 0]]")
        }
        _ => v,
    };
    format!("{key}={value}")
}

#[test]
fn every_range_of_the_table_is_enforced_naming_its_key_and_the_set() {
    // Regression (issue 23, row 8): gains, ĉ and λ had no range. Every key of the table, just
    // outside each bound, is refused naming that key (its element) and the `--set`.
    let f = Fixture::new();
    for r in RANGES {
        for upper in [false, true] {
            let Some(v) = outside(r, upper) else {
                continue;
            };
            let arg = set_arg(r.key, v);
            let e = f
                .load(&[&arg])
                .expect_err(&format!("{arg} loaded ({})", r.text()));
            let k = r.file_key().join(".");
            assert!(
                e.key.as_deref().is_some_and(|ek| ek.starts_with(&k)),
                "{arg}: {e}"
            );
            assert!(e.file.contains(&format!("--set {arg}")), "{arg}: {e}");
            // Below 0 an unsigned key is refused by its type, the rest by the range.
            let interval = Range { or: None, ..*r }.text();
            assert!(
                e.message.contains(&interval) || e.message.contains("invalid value"),
                "{arg}: {e}"
            );
        }
    }
}

#[test]
fn a_one_count_encoder_a_1e308_gain_and_huge_levels_are_refused() {
    // Regression (issue 23, row 8): `sim --set sim.encoder_counts_per_rev=1` and
    // `--set 'gains.upright.k=[1e308,0,0,0]'` ran, never upright.
    let f = Fixture::new();
    let e = f.load(&["sim.encoder_counts_per_rev=1"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("sim.encoder_counts_per_rev"), "{e}");
    assert!(e.message.contains("[64, 16777216]"), "{e}");
    f.load(&["sim.encoder_counts_per_rev=64"]).unwrap();
    f.load(&["sim.encoder_counts_per_rev=0"]).unwrap();

    let e = f.load(&["gains.upright.k=[1e308,0,0,0]"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("upright.k.0"), "{e}");
    assert!(e.file.contains("gains.toml"), "{e}");

    // In the file: its line.
    let g = Fixture::new();
    g.set_key("gains.toml", "lambda", "1e308");
    let e = g.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("bootstrap.lambda"), "{e}");
    assert_eq!(
        e.line,
        Some(g.line_of("gains.toml", "lambda = 1e308")),
        "{e}"
    );

    // ĉ_u so large that {V_u ≤ ĉ_u} wraps around an angle; an energy level above the plant's.
    let e = f.load(&["sets.c_hat_u=1e7"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("c_hat_u"), "{e}");
    assert!(e.message.contains("±π"), "{e}");
    f.load(&["sets.c_hat_u=100000"]).unwrap();
    let e = f.load(&["sets.c_r_to_u=10"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("c_r_to_u"), "{e}");
    assert!(e.message.contains("2γ(θ4 + θ5) = 4.7"), "{e}");
}

#[test]
fn an_in_range_value_refused_by_another_keys_default_names_both_keys_and_the_set() {
    // Regression (issue 23, row 13): `--set planner.horizon_s=0.05` blamed the default of
    // planner.min_horizon_s on pendubot.toml:65 and named no `--set`.
    let f = Fixture::new();
    let e = f.load(&["planner.horizon_s=0.05"]).unwrap_err();
    let text = e.to_string();
    assert_eq!(e.key.as_deref(), Some("planner.horizon_s"), "{text}");
    assert!(e.file.contains("--set planner.horizon_s=0.05"), "{text}");
    assert!(
        e.message
            .contains("planner.min_horizon_s = 0.2 s (the default) must not exceed"),
        "{text}"
    );
    assert!(
        e.message.contains("set planner.min_horizon_s too"),
        "{text}"
    );
    f.load(&["planner.horizon_s=0.05", "planner.min_horizon_s=0.05"])
        .unwrap();

    // The partner written in the file: its line is named, the `--set` is blamed.
    let g = Fixture::new();
    g.edit(
        "pendubot.toml",
        "[planner]\nenabled = true",
        "[planner]\nenabled = true\nmin_horizon_s = 0.5",
    );
    let line = g.line_of("pendubot.toml", "min_horizon_s = 0.5");
    let e = g.load(&["planner.horizon_s=0.3"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.horizon_s"), "{e}");
    assert!(e.message.contains(&format!("pendubot.toml:{line})")), "{e}");
    assert!(!e.message.contains("too"), "{e}");

    // Two `--set`s: both named, each with its `--set`.
    let e = f
        .load(&["planner.min_horizon_s=1", "planner.horizon_s=0.5"])
        .unwrap_err();
    assert_eq!(e.key.as_deref(), Some("planner.min_horizon_s"), "{e}");
    assert!(
        e.message.contains("from --set planner.min_horizon_s=1")
            && e.message.contains("from --set planner.horizon_s=0.5"),
        "{e}"
    );

    // In another file, and a relation of two units.
    let e = f.load(&["sets.c_hat_u=100"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("c_hat_u"), "{e}");
    assert!(e.message.contains("sets.c_u = 9050 ("), "{e}");
    assert!(e.message.contains("sets.toml:"), "{e}");
    let e = f.load(&["rt.period_us=20000"]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("rt.period_us"), "{e}");
    assert!(
        e.message.contains("rt.max_gap_ms = 20 ms (the default)")
            && e.message.contains("set rt.max_gap_ms too"),
        "{e}"
    );
}

#[test]
fn an_error_in_an_included_file_names_the_files_key_that_included_it() {
    // Regression (issue 23, row 12): `files.sets = "pendubot.toml"` gave an error of
    // pendubot.toml with no word of files.sets.
    let f = Fixture::new();
    f.set_key("pendubot.toml", "sets", "\"pendubot.toml\"");
    let e = f.load(&[]).unwrap_err();
    assert_eq!(e.key.as_deref(), Some("files.sets"), "{e}");
    assert!(e.message.contains("main configuration file itself"), "{e}");

    // The gains file named as the sets file: the error is the gains file's, and says so.
    let f = Fixture::new();
    f.set_key("pendubot.toml", "sets", "\"gains.toml\"");
    let files_line = f.line_of("pendubot.toml", "sets = \"gains.toml\"");
    let e = f.load(&[]).unwrap_err();
    assert!(e.file.ends_with("gains.toml"), "{e}");
    assert!(
        e.message.contains(&format!(
            "this file is files.sets, named at {}:{files_line}",
            f.path("pendubot.toml").display()
        )),
        "{e}"
    );

    // A syntax error and a bad value keep their own file and line, and name the key too.
    let f = Fixture::new();
    f.set_key("sets.toml", "c_u", "[");
    let e = f.load(&[]).unwrap_err();
    assert!(e.file.ends_with("sets.toml") && e.line.is_some(), "{e}");
    assert!(e.message.contains("files.sets"), "{e}");
    let f = Fixture::new();
    f.write_schedule("r_to_u", 0.001, &[0.1; 4]);
    let e = f.load(&[]).unwrap_err();
    assert!(e.message.contains("files.schedule_r_to_u"), "{e}");
}

#[test]
fn a_proc_or_sys_file_is_refused_naming_the_key_even_through_a_symlink() {
    // Regression (issue 23, row 12): `files.schedule_r_to_u = "/proc/self/status"` passed the
    // regular-file check and was parsed as TOML.
    for (key, target, fs) in [
        ("schedule_r_to_u", "/proc/self/status", "procfs"),
        ("gains", "/sys/devices/system/cpu/online", "sysfs"),
    ] {
        let f = Fixture::new();
        f.set_key("pendubot.toml", key, &format!("\"{target}\""));
        let e = f.load(&[]).unwrap_err();
        assert_eq!(
            e.key.as_deref(),
            Some(format!("files.{key}").as_str()),
            "{e}"
        );
        assert!(e.message.contains(fs) && e.message.contains(target), "{e}");

        let f = Fixture::new();
        std::os::unix::fs::symlink(target, f.path("innocent.toml")).unwrap();
        f.set_key("pendubot.toml", key, "\"innocent.toml\"");
        let e = f.load(&[]).unwrap_err();
        assert_eq!(
            e.key.as_deref(),
            Some(format!("files.{key}").as_str()),
            "{e}"
        );
        assert!(e.message.contains(fs), "{e}");
    }
    assert!(read_bounded(Path::new("/proc/self/status"), 1 << 20).is_err());
    assert!(read_bounded(&Fixture::new().path("sets.toml"), 1 << 20).is_ok());
}

/// The range cells of `docs/configuration.md`: (the key as `--set` names it, the cell), from
/// every table with a `key` and a `range` column; bare keys take their section's table.
fn documented_ranges() -> Vec<(String, String, bool)> {
    let text = include_str!("../../../docs/configuration.md");
    let mut out = Vec::new();
    let mut section = "";
    let mut columns: Option<(usize, usize)> = None;
    for line in text.lines() {
        if let Some(h) = line.strip_prefix("## ") {
            section = h;
            columns = None;
            continue;
        }
        if !line.starts_with('|') {
            columns = None;
            continue;
        }
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        let Some((k, r)) = columns else {
            let find = |name: &str| cells.iter().position(|c| *c == name);
            columns = find("key").zip(find("range"));
            continue;
        };
        if cells.iter().all(|c| c.starts_with("---")) {
            continue;
        }
        let Some(name) = cells[k].split('`').nth(1) else {
            continue;
        };
        let prefix = match section {
            s if s.starts_with("The simulated board") => "sim.",
            s if s.starts_with("Throws") => "throw.",
            s if s.starts_with("The online planner") => "planner.",
            _ => "",
        };
        let full = if name.contains('.') || prefix.is_empty() {
            name.to_string()
        } else {
            format!("{prefix}{name}")
        };
        out.push((full, cells[r].to_string(), section == "Ranges"));
    }
    out
}

#[test]
fn docs_configuration_md_ranges_are_the_binarys() {
    // Regression (issue 23, row 13): the documented ranges differed from the checks.
    let documented = documented_ranges();
    assert!(documented.len() > RANGES.len(), "{documented:?}");
    for (key, cell, _) in &documented {
        if let Some(r) = RANGES.iter().find(|r| r.key == key) {
            let text = r.text();
            let rest = cell.strip_prefix(&text);
            assert!(
                rest.is_some_and(|t| t.is_empty() || t.starts_with([' ', ';', ','])),
                "docs/configuration.md says {key} is {cell:?}; the code checks {text}"
            );
        }
    }
    let tables = [
        "plant.", "sim.", "rt.", "log.", "live.", "excite.", "throw.", "planner.", "gains.",
        "sets.",
    ];
    for (key, cell, in_ranges) in &documented {
        if *in_ranges && tables.iter().any(|t| key.starts_with(t)) {
            assert!(
                RANGES.iter().any(|r| r.key == key),
                "docs/configuration.md gives {key} the range {cell:?}, the code has none"
            );
        }
    }
    for r in RANGES {
        assert!(
            documented
                .iter()
                .any(|(k, _, in_ranges)| *in_ranges && k == r.key),
            "{} ({}) is missing from docs/configuration.md's Ranges table",
            r.key,
            r.text()
        );
    }
}

#[test]
fn the_model_checks_theta_with_the_tables_ranges() {
    // θ is checked by pendubot-model (also for `bench grid`); the table documents it.
    let plant: Vec<&Range> = RANGES
        .iter()
        .filter(|r| r.key.starts_with("plant."))
        .collect();
    assert_eq!(plant.len(), 8);
    for r in plant {
        let name = r.key.trim_start_matches("plant.");
        let mut t = pendubot_model::Theta::PAPER;
        let set = |t: &mut pendubot_model::Theta, v: f64| match name {
            "gravity" => t.gravity = v,
            _ => {
                let i: usize = name[5..].parse().unwrap();
                let mut a = t.to_array();
                a[i - 1] = v;
                *t = pendubot_model::Theta::from_array(a, t.gravity);
            }
        };
        for upper in [false, true] {
            let v = outside(r, upper).unwrap();
            set(&mut t, v);
            let e = t.check_range().unwrap_err();
            assert!(e.message.contains(&r.text()), "{name} = {v}: {e}");
            // A closed bound is allowed (θ3 = 1000 makes N singular, θ1, θ2 → 0 too).
            let bound = if upper { r.hi } else { r.lo };
            let closed = if upper { !r.hi_open } else { !r.lo_open };
            if closed && name != "theta3" {
                set(&mut t, bound);
                t.check_range()
                    .unwrap_or_else(|e| panic!("{name} = {bound}: {e}"));
            }
            t = pendubot_model::Theta::PAPER;
        }
    }
}
