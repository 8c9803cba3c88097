//! `pendubot commission` on a hardware board: the stand-in HIL library's simulated Q8-USB, the
//! whole binary run on it (issue 22). The stand-in writes what the process did to the card into
//! a trace when the card is closed (`pendubot_standin_probe::TRACE_DIR_ENV`).
//!
//! - the rig's steps (`--until identify`: the wiring check and the excitation, in real time as
//!   the daemon's `--mode excite`) run end to end; the amplifier is enabled only while the arm
//!   is moved (twice: the pulse, the excitation), no torque reaches the motor outside those
//!   spans, and the card ends at zero volts with the amplifier off;
//! - without `--yes` and with no terminal to type the confirmation on, it refuses, saying it
//!   would move the arm, and neither writes nor opens anything;
//! - while another process holds the board's lock (as a `pendubotd` on the rig does), it
//!   refuses naming that pid, and writes and opens nothing;
//! - an excitation that trips the safety monitor stops at zero torque and says why;
//! - a reversed motor sign stops it at the wiring step, naming the key and its value, before
//!   any excitation.

use crate::common::{root, stderr};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

/// A base configuration in `dir` on the stand-in card `card` (the repository's configuration
/// with `[board]` a Q8-USB, enable line 0 active high, 1 V per N·m, ±10 V, 10 N·m, and a
/// `[safety]` monitor, which a hardware board needs).
fn base(dir: &Path, card: &str) -> PathBuf {
    for f in ["gains.toml", "sets.toml"] {
        std::fs::copy(root().join("config").join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(root().join("config/pendubot.toml")).unwrap();
    let board = format!(
        r#"kind = "quanser-hil"

[board.quanser_hil]
library = "{lib}"
card_type = "q8_usb"
card_id = "{card}"
watchdog_periods = 200
analog_channel = 0
enable_line = {{ channel = 0, active_high = true }}

[board.joint1]
encoder_channel = 0
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 32
counter_encoding = "twos_complement"

[board.joint2]
encoder_channel = 1
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = 32
counter_encoding = "twos_complement"

[board.motor]
torque_to_volts = 1.0
dac_range_v = 10.0
torque_limit_nm = 10.0"#,
        lib = pendubot_standin_probe::hil_path()
    );
    let line = text
        .lines()
        .find(|l| l.starts_with("kind = \"sim\""))
        .unwrap();
    let text = text.replace(line, &board)
        + "\n[safety]\nmax_joint_speed_rad_s = 100.0\nspeed_limit_rad_s = 50.0\n";
    let path = dir.join("pendubot.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A test's stand-in rig: its own card, base configuration, output directory and trace.
struct Rig {
    _tmp: tempfile::TempDir,
    card: String,
    cfg: PathBuf,
    out: PathBuf,
    trace: PathBuf,
}

impl Rig {
    /// A card id of this test and process alone (the board lock directory is the machine's).
    fn new(test: &str) -> Rig {
        let tmp = tempfile::tempdir().unwrap();
        let card = format!("commission-{test}-{}", std::process::id());
        let cfg = base(tmp.path(), &card);
        let out = tmp.path().join("rig");
        let trace = tmp.path().join("trace");
        std::fs::create_dir(&trace).unwrap();
        Rig {
            _tmp: tmp,
            card,
            cfg,
            out,
            trace,
        }
    }

    /// Runs `pendubot commission --out OUT ARGS` (with `--config BASE` unless resuming), stdin
    /// `stdin`, the stand-in's trace into the rig's.
    fn commission(&self, args: &[&str], stdin: Stdio) -> Output {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_pendubot"));
        cmd.arg("commission").arg("--out").arg(&self.out);
        if !args.contains(&"--resume") {
            cmd.arg("--config").arg(&self.cfg);
        }
        cmd.args(args)
            .current_dir(root())
            .env(pendubot_standin_probe::TRACE_DIR_ENV, &self.trace)
            .stdin(stdin)
            .output()
            .unwrap()
    }

    /// The trace's lines, if the card was ever closed.
    fn trace(&self) -> Option<Vec<String>> {
        let file = self.trace.join(format!("{}.events", self.card));
        let text = std::fs::read_to_string(file).ok()?;
        Some(text.lines().map(str::to_string).collect())
    }
}

impl Drop for Rig {
    /// Removes the card's board lock files (the lock directory is the machine's).
    fn drop(&mut self) {
        let name = format!("quanser-hil-q8_usb-{}", self.card);
        for p in pendubot_boards::lock::board_lock_paths(&name) {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// The overrides of a short run: a quick one (which keeps the configured excitation length, not
/// the acceptance's 60 s) of 4 s of excitation, no memory lock in a test, and the stall limit of
/// the soaks (this test is about the board's lifecycle; a loaded test machine stalls the loop
/// for tens of ms, which `rt.max_gap_ms`'s 20 ms default rightly faults on a rig).
const SHORT: [&str; 7] = [
    "--quick",
    "--set",
    "excite.duration_s=4",
    "--set",
    "rt.lock_memory=false",
    "--set",
    "rt.max_gap_ms=1000",
];

/// The non-zero commands written in each span of the amplifier enabled, from one opening of
/// the card to its close; asserts that none is written with the amplifier off, and that the
/// card ends at zero volts with the amplifier off.
fn driven_spans(ev: &[String]) -> Vec<usize> {
    assert_eq!(
        ev.iter().filter(|e| e.starts_with("open ")).count(),
        1,
        "{ev:?}"
    );
    let mut enabled = false;
    let mut spans: Vec<usize> = Vec::new();
    for e in ev {
        match e.as_str() {
            "digital 0 1" => {
                if !enabled {
                    spans.push(0);
                }
                enabled = true;
            }
            "digital 0 0" => enabled = false,
            e if e.starts_with("analog 0 ") && !zero_volts(e) => {
                assert!(enabled, "torque with the amplifier off: {e}");
                *spans.last_mut().unwrap() += 1;
            }
            _ => {}
        }
    }
    assert!(!enabled, "the amplifier was left on");
    let last = |p: &str| ev.iter().rev().find(|e| e.starts_with(p)).cloned();
    assert_eq!(
        last("final amplifier volts").as_deref(),
        Some("final amplifier volts 0")
    );
    assert!(last("analog 0 ").is_some_and(|e| zero_volts(&e)), "{ev:?}");
    spans
}

/// Whether the trace line `analog 0 V` writes zero volts (`0` or `-0`).
fn zero_volts(e: &str) -> bool {
    e.strip_prefix("analog 0 ")
        .and_then(|v| v.parse::<f64>().ok())
        .is_some_and(|v| v == 0.0)
}

#[test]
fn the_rigs_steps_run_on_the_card_with_the_amplifier_on_only_while_the_arm_moves() {
    let rig = Rig::new("ok");
    // The wiring step alone (the stand-in's card lives in the process that loads the library:
    // each step's opening is traced on its own).
    let mut args = vec!["--yes", "--until", "wiring"];
    args.extend(SHORT);
    let o = rig.commission(&args, Stdio::null());
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let err = stderr(&o);
    assert!(o.status.success(), "{text}\n{err}");
    assert!(
        err.contains("will move the arm") && err.contains("torque pulse"),
        "{err}"
    );
    assert!(text.contains("[1/5] wiring: ok"), "{text}");
    assert!(text.contains("stopped after wiring (--until)"), "{text}");
    let pulse = driven_spans(&rig.trace().expect("the card was never closed"));
    assert_eq!(pulse.len(), 1, "enabled once, for the pulse: {pulse:?}");
    assert!(pulse[0] >= 10, "the pulse drove {} periods", pulse[0]);

    // Then the excitation, resumed: the daemon's --mode excite in real time.
    let o = rig.commission(&["--yes", "--resume", "--until", "identify"], Stdio::null());
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let err = stderr(&o);
    assert!(err.contains("s of excitation"), "{err}");
    assert!(text.contains("[1/5] wiring: done earlier"), "{text}");
    if o.status.success() {
        assert!(text.contains("[2/5] identify: θ = ["), "{text}");
        assert!(text.contains("stopped after identify (--until)"), "{text}");
    } else {
        // The loop runs without real-time priority here: on a loaded machine it skips
        // deadlines, and the identification (on the log's longest gap-free stretch) may find
        // it too short. The excitation itself ran; that is what this test is about.
        assert!(
            err.contains("commission step identify: identifying θ from")
                && err.contains("recording too short"),
            "{text}\n{err}"
        );
        eprintln!("NOTE: the excitation ran, its log had too short a gap-free stretch: {err}");
    }
    assert!(rig.out.join("commission/excite.mcap").is_file());
    assert!(
        std::fs::read_to_string(rig.out.join("commission/identify.log"))
            .unwrap()
            .contains("in real time (the daemon's --mode excite)")
    );
    let excite = driven_spans(&rig.trace().unwrap());
    assert_eq!(excite.len(), 1, "enabled once, for the excitation");
    // 4 s at 2 kHz is 8000 periods; a loaded machine skips some deadlines.
    assert!(
        excite[0] > 2000,
        "the excitation drove {} periods",
        excite[0]
    );
}

#[test]
fn without_yes_and_no_terminal_it_refuses_before_writing_or_opening_anything() {
    let rig = Rig::new("unconfirmed");
    for stdin in [Stdio::null(), Stdio::piped()] {
        let o = rig.commission(&[], stdin);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(
            err.contains("will move the arm") && err.contains("torque pulse"),
            "{err}"
        );
        assert!(
            err.contains("not confirmed") && err.contains("--yes"),
            "{err}"
        );
        assert!(!rig.out.exists(), "wrote {}", rig.out.display());
        assert!(rig.trace().is_none(), "the card was opened");
    }
}

#[test]
fn while_another_process_holds_the_board_it_refuses_naming_it() {
    let rig = Rig::new("locked");
    // The lock a pendubotd on this board holds (the daemon's own lock function).
    let c = pendubot_config::load(&rig.cfg, &[], pendubot_config::ScheduleRequirement::Ignored)
        .unwrap();
    let held = pendubot_boards::lock::lock_board_of(&c.board).unwrap();
    assert!(!held.is_empty());
    let o = rig.commission(&["--yes"], Stdio::null());
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains(&format!("pid {}", std::process::id())) && err.contains(&rig.card),
        "{err}"
    );
    assert!(!rig.out.exists(), "wrote {}", rig.out.display());
    assert!(rig.trace().is_none(), "the card was opened");
    drop(held);
}

#[test]
fn an_excitation_that_trips_the_safety_monitor_stops_at_zero_torque_and_says_why() {
    let rig = Rig::new("trip");
    // A monitor whose speed limit the excitation's swings exceed at once.
    let mut args = vec!["--yes", "--set", "safety.speed_limit_rad_s=0.5"];
    args.extend(SHORT);
    let o = rig.commission(&args, Stdio::null());
    let text = String::from_utf8_lossy(&o.stdout).to_string();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{text}\n{err}");
    assert!(text.contains("[1/5] wiring: ok"), "{text}");
    assert!(
        err.contains("commission step identify")
            && err.contains("stopped on a fault, output zeroed and amplifier disabled"),
        "{err}"
    );
    // Stopped at zero torque, amplifier off (the excitation's opening of the card).
    let spans = driven_spans(&rig.trace().unwrap());
    assert_eq!(spans.len(), 1, "{spans:?}");
    let state = std::fs::read_to_string(rig.out.join("commission/state.json")).unwrap();
    assert!(!state.contains("\"identify\""), "{state}");
}

#[test]
fn a_reversed_motor_sign_stops_it_at_the_wiring_naming_the_key() {
    let rig = Rig::new("motor");
    let text = std::fs::read_to_string(&rig.cfg).unwrap();
    std::fs::write(
        &rig.cfg,
        text.replace("torque_to_volts = 1.0", "torque_to_volts = -1.0"),
    )
    .unwrap();
    let o = rig.commission(&["--yes"], Stdio::null());
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("commission step wiring")
            && err.contains("set board.motor.torque_to_volts = 1"),
        "{err}"
    );
    // Only the pulse moved the arm: one opening, one span, then zero and off.
    let spans = driven_spans(&rig.trace().unwrap());
    assert_eq!(spans.len(), 1, "{spans:?}");
    assert!(!rig.out.join("commission/excite.mcap").exists());
}
