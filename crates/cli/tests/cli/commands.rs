//! The command-line contract of `pendubot sim`, `model`, `design lqr` and `board` (docs/cli.md),
//! run through the built binary as a user would.

use crate::common::{ok, pendubot};
use serde_json::Value;

#[test]
fn the_readme_main_command_swings_up_and_prints_the_transitions() {
    let text = ok(&["sim"]);
    for needle in [
        "(start)",
        "catch rest",
        "throw r->u",
        "catch upright",
        "UPRIGHT",
    ] {
        assert!(text.contains(needle), "missing {needle:?} in:\n{text}");
    }
}

#[test]
fn sim_summary_has_the_documented_shape() {
    let s: Value = serde_json::from_str(&ok(&[
        "sim",
        "--start",
        "random",
        "--seed",
        "11",
        "--summary",
        "-",
    ]))
    .unwrap();
    for key in [
        "duration_s",
        "seed",
        "x0",
        "final_state",
        "final_mode",
        "upright",
        "upright_since_s",
        "transitions",
        "throws",
        "max_abs_u",
        "steps",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}: {s}");
    }
    assert_eq!(s["seed"], 11);
    assert_eq!(s["steps"], 60000);
    assert_eq!(s["transitions"][0]["reason"], "start");
    assert_eq!(s["upright"], true, "{s}");
    assert!(s["max_abs_u"].as_f64().unwrap() <= 10.0 + 1e-9);
}

#[test]
fn design_lqr_json_reproduces_the_papers_gains() {
    let v: Value = serde_json::from_str(&ok(&["design", "lqr", "--json"])).unwrap();
    let k = |node: &str, i: usize| v[node]["K"][i].as_f64().unwrap();
    for (i, p) in ["-91.7", "-15.2", "-89.1", "-10.6"].iter().enumerate() {
        assert!(
            pendubot_model::matches_printed(k("upright", i), p),
            "K_u[{i}] = {}",
            k("upright", i)
        );
    }
    for (i, p) in ["-6.68", "1.95", "-9.3", "-0.96"].iter().enumerate() {
        assert!(
            pendubot_model::matches_printed(k("rest", i), p),
            "K_r[{i}] = {}",
            k("rest", i)
        );
    }
    assert_eq!(v["upright"]["P"].as_array().unwrap().len(), 4);
}

#[test]
fn model_linearize_json_has_a_and_b() {
    let v: Value =
        serde_json::from_str(&ok(&["model", "linearize", "--at", "rest", "--json"])).unwrap();
    assert!((v["A"][1][0].as_f64().unwrap() + 61.43).abs() < 0.01, "{v}");
    assert_eq!(v["B"].as_array().unwrap().len(), 4);
    let bad = pendubot(&["model", "linearize", "--at", "sideways"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("sideways"));
}

#[test]
fn a_bad_override_exits_2_naming_the_key() {
    let out = pendubot(&["sim", "--set", "sim.torque_limit_nm=-3"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("sim.torque_limit_nm"), "{err}");
}

#[test]
fn board_check_runs_on_the_simulated_board_and_calibration_refuses_it() {
    let text = ok(&["board", "check", "--seconds", "0.2"]);
    assert!(text.contains("encoder reads"), "{text}");
    let out = pendubot(&["board", "calibrate-zero"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("needs no calibration"));
}

#[test]
fn board_tools_refuse_a_hardware_board_whose_library_is_missing_with_exit_3() {
    let mut sets = vec![
        "board.kind=\"quanser-hil\"".to_string(),
        "board.quanser_hil.library=\"/nonexistent/libhil.so\"".into(),
        "board.quanser_hil.card_type=\"q8_usb\"".into(),
        "board.quanser_hil.analog_channel=0".into(),
        "board.motor.torque_to_volts=2.0".into(),
        "board.motor.dac_range_v=10.0".into(),
        "board.motor.torque_limit_nm=1.5".into(),
    ];
    for (j, ch) in [(1, 0), (2, 1)] {
        sets.push(format!("board.joint{j}.encoder_channel={ch}"));
        sets.push(format!("board.joint{j}.counts_per_rev=4096"));
        sets.push(format!("board.joint{j}.sign=1"));
    }
    for tool in [&["check", "--seconds", "0.2"][..], &["calibrate-zero"]] {
        let mut args = vec!["board"];
        args.extend_from_slice(tool);
        for s in &sets {
            args.extend(["--set", s.as_str()]);
        }
        let out = pendubot(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{tool:?}: {err}");
        assert!(
            err.contains("cannot open the Quanser board: cannot load the")
                && err.contains("/nonexistent/libhil.so"),
            "{tool:?}: {err}"
        );
    }
}

#[test]
fn sim_says_it_runs_the_simulated_board_when_the_configuration_names_a_hardware_one() {
    // Issue 22: `sim --mode excite` ignored a hardware [board] without a word.
    let mut args: Vec<String> = ["sim", "--mode", "excite", "--duration", "0.5"]
        .map(String::from)
        .to_vec();
    for s in [
        "board.kind=\"quanser-hil\"",
        "board.quanser_hil.library=\"/nonexistent/libhil.so\"",
        "board.quanser_hil.card_type=\"q8_usb\"",
        "board.quanser_hil.analog_channel=0",
        "board.motor.torque_to_volts=1.0",
        "board.motor.dac_range_v=10.0",
        "board.motor.torque_limit_nm=10.0",
        "board.joint1.encoder_channel=0",
        "board.joint1.counts_per_rev=4096",
        "board.joint1.sign=1",
        "board.joint2.encoder_channel=1",
        "board.joint2.counts_per_rev=4096",
        "board.joint2.sign=1",
    ] {
        args.extend(["--set".to_string(), s.to_string()]);
    }
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = pendubot(&a);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("board.kind = \"quanser-hil\"")
            && err.contains("always runs the simulated board")
            && err.contains("pendubotd --mode excite"),
        "{err}"
    );
    // The simulated board's own configuration says nothing of the kind.
    let out = pendubot(&["sim", "--mode", "excite", "--duration", "0.5"]);
    assert!(!String::from_utf8_lossy(&out.stderr).contains("always runs the simulated board"));
}
