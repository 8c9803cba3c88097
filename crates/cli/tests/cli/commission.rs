//! `pendubot commission` on the simulated board with a hidden true plant (issue 22): bad input
//! writes nothing, and a run killed in the middle of its design step goes on with `--resume`
//! from that step, keeping the excitation and identification it had.

use crate::common::{config, pendubot, root, stderr};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The hidden plant: θ4 and θ5 of the paper's plant 8 % and 6 % heavier.
const HIDDEN: [&str; 2] = ["sim.plant.theta4=0.1947", "sim.plant.theta5=0.0672"];

fn state_done(dir: &Path) -> Vec<String> {
    let Ok(text) = std::fs::read_to_string(dir.join("commission/state.json")) else {
        return Vec::new();
    };
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["done"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), target).unwrap();
        }
    }
}

fn plant_theta(dir: &Path, key: &str) -> f64 {
    let t: toml::Table =
        toml::from_str(&std::fs::read_to_string(dir.join("pendubot.toml")).unwrap()).unwrap();
    t["plant"][key].as_float().unwrap()
}

#[test]
fn bad_input_is_refused_and_writes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    // A base with no [board] (a copy of config/ without it).
    let base_dir = tmp.path().join("base");
    copy_dir(&root().join("config"), &base_dir);
    let base = base_dir.join("pendubot.toml");
    let text = std::fs::read_to_string(&base).unwrap();
    let no_board: String = text
        .lines()
        .filter(|l| !l.starts_with("[board]") && !l.starts_with("kind = "))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&base, no_board).unwrap();
    let out_dir = tmp.path().join("rig");
    let o = pendubot(&[
        "commission",
        "--config",
        base.to_str().unwrap(),
        "--out",
        out_dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("no [board] table"), "{}", stderr(&o));
    assert!(!out_dir.exists());

    // An --out that exists and is not a commissioning: refused, untouched.
    let other = tmp.path().join("other");
    std::fs::create_dir(&other).unwrap();
    std::fs::write(other.join("notes.txt"), "mine").unwrap();
    let c = config();
    for extra in [&[][..], &["--resume"][..], &["--from", "design"][..]] {
        let mut args = vec![
            "commission",
            "--config",
            &c,
            "--out",
            other.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = pendubot(&args);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        let names: Vec<_> = std::fs::read_dir(&other).unwrap().collect();
        assert_eq!(names.len(), 1, "{extra:?} wrote into {}", other.display());
    }
    let o = pendubot(&["commission", "--out", "x", "--from", "nowhere"]);
    assert_eq!(o.status.code(), Some(2));
}

/// The base that knows only the board and the torque limit (`config/commission-base.toml`).
fn minimal_base() -> String {
    root()
        .join("config/commission-base.toml")
        .display()
        .to_string()
}

#[test]
fn a_bad_key_in_a_base_that_knows_only_the_board_is_named_and_nothing_is_written() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rig");
    let o = pendubot(&[
        "commission",
        "--config",
        &minimal_base(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "sim.torque_limit_nm=-1",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("sim.torque_limit_nm") && err.contains("commission-base.toml"),
        "{err}"
    );
    assert!(!out.exists(), "wrote {}", out.display());
}

#[test]
fn an_excitation_with_too_little_motion_or_a_safety_trip_fails_and_identifies_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let weak = tmp.path().join("weak");
    let o = pendubot(&[
        "commission",
        "--config",
        &minimal_base(),
        "--out",
        weak.to_str().unwrap(),
        "--set",
        "excite.u_min=-0.0005",
        "--set",
        "excite.u_max=0.0005",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("too little motion in the excitation") && err.contains("nothing written"),
        "{err}"
    );
    // No identification was written: no identify.json, the model still the starting one.
    assert!(!weak.join("commission/identify.json").exists());
    assert_eq!(plant_theta(&weak, "theta4"), 0.1803);
    assert_eq!(state_done(&weak), ["wiring"]);

    // A monitor the excitation trips at once: the step fails saying why.
    let base = tmp.path().join("trip.toml");
    std::fs::write(
        &base,
        "[board]\nkind = \"sim\"\n\n[safety]\nmax_joint_speed_rad_s = 100.0\nspeed_limit_rad_s = 0.5\n",
    )
    .unwrap();
    let trip = tmp.path().join("trip");
    let o = pendubot(&[
        "commission",
        "--config",
        base.to_str().unwrap(),
        "--out",
        trip.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("commission step identify") && err.contains("safety monitor tripped"),
        "{err}"
    );
    assert!(!trip.join("commission/identify.json").exists());
    assert_eq!(state_done(&trip), ["wiring"]);
}

#[test]
fn a_run_killed_in_its_design_step_resumes_from_it_and_commissions_the_hidden_plant() {
    // From the base that knows only the board and the torque limit: the model, gains, sets and
    // schedules are all the command's.
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("rig");
    let mut args: Vec<String> = vec![
        "commission".into(),
        "--quick".into(),
        "--config".into(),
        minimal_base(),
        "--out".into(),
        dir.display().to_string(),
    ];
    for s in HIDDEN {
        args.push("--set".into());
        args.push(s.into());
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_pendubot"))
        .args(&args)
        .current_dir(root())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait for the identification to be saved, then kill it while it designs.
    let start = Instant::now();
    while !state_done(&dir).contains(&"identify".to_string()) {
        assert!(
            child.try_wait().unwrap().is_none(),
            "commission ended before its design step"
        );
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "no identification"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(state_done(&dir), ["wiring", "identify"]);
    let excite = dir.join("commission/excite.mcap");
    let before = std::fs::read(&excite).unwrap();
    let theta4 = plant_theta(&dir, "theta4");

    let o = pendubot(&["commission", "--out", dir.to_str().unwrap(), "--resume"]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{text}\n{}", stderr(&o));
    assert!(text.contains("[1/5] wiring: done earlier"), "{text}");
    assert!(text.contains("[2/5] identify: done earlier"), "{text}");
    assert!(text.contains("[3/5] design: "), "{text}");
    assert!(text.contains("[5/5] report: wrote"), "{text}");
    assert!(text.contains("not an acceptance"), "{text}");
    // The excitation and the identified θ are the ones from before the kill.
    assert_eq!(std::fs::read(&excite).unwrap(), before);
    assert_eq!(plant_theta(&dir, "theta4"), theta4);
    assert_eq!(
        state_done(&dir),
        ["wiring", "identify", "design", "validate", "report"]
    );
    // θ identified within 3 % of the hidden plant.
    for (key, truth) in [("theta4", 0.1947), ("theta5", 0.0672), ("theta1", 0.0266)] {
        let got = plant_theta(&dir, key);
        assert!((got / truth - 1.0).abs() < 0.03, "{key}: {got} vs {truth}");
    }
    // κ_u's friction compensation is designed for the identified friction: the gains file
    // has it as `lqr.coulomb_nm` (negative fits clamped to 0) and `design lqr`'s amplitudes.
    let id: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("commission/identify.json")).unwrap(),
    )
    .unwrap();
    let gains: toml::Table =
        toml::from_str(&std::fs::read_to_string(dir.join("gains.toml")).unwrap()).unwrap();
    for j in 0..2 {
        let identified = id["coulomb_nm"][j].as_f64().unwrap().max(0.0);
        let written = gains["lqr"]["coulomb_nm"][j].as_float().unwrap();
        assert_eq!(written, identified, "joint {}", j + 1);
        assert!(gains["upright"]["friction_nm"][j].as_float().is_some());
    }
    // The rig's configuration stands on its own: `sim` runs on it and swings up.
    let rig = dir.join("pendubot.toml");
    let mut sim = vec!["sim", "--config", rig.to_str().unwrap(), "--summary", "-"];
    for s in HIDDEN {
        sim.push("--set");
        sim.push(s);
    }
    let o = pendubot(&sim);
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(summary["upright"], true, "{summary}");
    for f in [
        "report.md",
        "report/excite.png",
        "report/fit.png",
        "report/basins.png",
        "report/grid.png",
        "report/swingup.png",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // --from redoes a step and those after it.
    let o = pendubot(&[
        "commission",
        "--out",
        dir.to_str().unwrap(),
        "--from",
        "report",
    ]);
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{text}");
    assert!(text.contains("[4/5] validate: done earlier"), "{text}");
    assert!(text.contains("[5/5] report: wrote"), "{text}");
}
