//! The real `pendubotd` binary on the stand-in vendor libraries (issue 20, item 3): a Quanser
//! card through the stand-in HIL library and a MultiQ-3 through the stand-in comedilib, each
//! with an amplifier enable line, active high and active low. The stand-ins write what the
//! daemon did to the board into a trace file when the board is closed
//! (`pendubot_standin_probe::TRACE_DIR_ENV`), with the final output and enable level.
//!
//! Each test asserts: the amplifier is enabled only after a good read and never before the
//! first period; torque reaches the stand-in's motor while the loop runs; and after the way
//! out (SIGTERM, a board fault, a panic in the loop) the output is zero volts and the
//! amplifier disabled.

use nix::sys::signal::Signal;

use super::Fixture;
use super::process::{Daemon, turn};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Hil,
    Comedi,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum End {
    Sigterm,
    BoardFault,
    Panic,
}

/// The `[board]` tables of a stand-in rig named `name` with its enable line.
fn board_toml(kind: Kind, name: &str, active_high: bool) -> String {
    let joints = |bits: u32, encoding: &str| {
        format!(
            r#"[board.joint1]
encoder_channel = 0
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = {bits}
counter_encoding = "{encoding}"

[board.joint2]
encoder_channel = 1
counts_per_rev = 4096
sign = 1
zero_offset_counts = 0
counter_bits = {bits}
counter_encoding = "{encoding}"
"#
        )
    };
    match kind {
        Kind::Hil => format!(
            r#"kind = "quanser-hil"

[board.quanser_hil]
library = "{lib}"
card_type = "q8_usb"
card_id = "{name}"
watchdog_periods = 200
analog_channel = 0
enable_line = {{ channel = 0, active_high = {active_high} }}

{joints}
[board.motor]
torque_to_volts = 1.0
dac_range_v = 10.0
torque_limit_nm = 10.0"#,
            lib = pendubot_standin_probe::hil_path(),
            joints = joints(32, "twos_complement"),
        ),
        Kind::Comedi => format!(
            r#"kind = "comedi"

[board.comedi]
library = "{lib}"
device = "/dev/{name}"
encoder_subdevice = 4
dac_subdevice = 1
dac_channel = 0
dac_range_index = 0
aref = 0
dio_subdevice = 3
enable_line = {{ channel = 0, active_high = {active_high} }}

{joints}
[board.motor]
torque_to_volts = 0.5
dac_range_v = 5.0
torque_limit_nm = 10.0"#,
            lib = pendubot_standin_probe::comedi_path(),
            joints = joints(24, "offset_binary"),
        ),
    }
}

/// Runs the daemon on the stand-in `kind` until `end`; returns the trace lines and the exit
/// code.
fn run(kind: Kind, active_high: bool, end: End) -> (Vec<String>, Option<i32>, String) {
    let _turn = turn();
    let f = Fixture::new();
    let name = format!(
        "pendubotd-{kind:?}-{}-{end:?}",
        if active_high { "high" } else { "low" }
    )
    .to_lowercase();
    f.edit("kind = \"sim\"", &board_toml(kind, &name, active_high));
    let trace = tempfile::tempdir().unwrap();
    let trace_dir = trace.path().to_str().unwrap().to_string();
    let fault = match kind {
        Kind::Hil => "hil_read_encoder:-14:3000",
        Kind::Comedi => "comedi_data_read:-5:6000",
    };
    let mut env = vec![(pendubot_standin_probe::TRACE_DIR_ENV, trace_dir.as_str())];
    if !active_high {
        env.push((pendubot_standin_probe::ACTIVE_LOW_ENV, "1"));
    }
    if end == End::BoardFault {
        env.push((pendubot_standin_probe::FAIL_ENV, fault));
    }
    let mut extra = vec![];
    if end == End::Panic {
        extra.extend(["--test-panic-at", "1000"]);
    }
    let mut d = Daemon::start_with_env(&f, &f.logs(), &extra, &env);
    d.wait_note("READY=1");
    if end == End::Sigterm {
        std::thread::sleep(std::time::Duration::from_millis(1500));
        d.signal(Signal::SIGTERM);
    }
    let (code, stderr) = d.wait();
    let file = match kind {
        Kind::Hil => trace.path().join(format!("{name}.events")),
        Kind::Comedi => trace.path().join(format!("_dev_{name}.events")),
    };
    let text = std::fs::read_to_string(&file).unwrap_or_else(|e| {
        panic!(
            "no stand-in trace {}: {e}; stderr:\n{stderr}",
            file.display()
        )
    });
    (text.lines().map(str::to_string).collect(), code, stderr)
}

/// The enable line's level (as written) for `on`.
fn level(on: bool, active_high: bool) -> u8 {
    u8::from(on == active_high)
}

fn check(kind: Kind, active_high: bool, end: End) {
    let (ev, code, stderr) = run(kind, active_high, end);
    let expected = if end == End::Sigterm { 0 } else { 1 };
    assert_eq!(code, Some(expected), "{stderr}");
    let (enable_prefix, out_prefix, zero_out) = match kind {
        Kind::Hil => ("digital 0 ", "analog 0 ", "analog 0 0"),
        Kind::Comedi => ("do 0 ", "ao 0 ", "ao 0 2048"),
    };
    let on = format!("{enable_prefix}{}", level(true, active_high));
    let off = format!("{enable_prefix}{}", level(false, active_high));
    let pos = |pred: &dyn Fn(&str) -> bool| ev.iter().position(|e| pred(e));
    let first_on = pos(&|e| e == on).unwrap_or_else(|| panic!("never enabled: {ev:?}"));
    let first_read = pos(&|e| e == "read").expect("never read");
    let first_off = pos(&|e| e == off).expect("never disabled at open");
    assert!(first_off < first_read, "disabled at open, before any read");
    assert!(
        first_read < first_on,
        "the amplifier was enabled before a good read: {:?}",
        &ev[..=first_on]
    );
    // Nothing but zero on the motor before it was enabled.
    assert!(
        ev[..first_on]
            .iter()
            .filter(|e| e.starts_with(out_prefix))
            .all(|e| e == zero_out),
        "torque before the amplifier was enabled: {:?}",
        &ev[..first_on]
    );
    if kind == Kind::Hil {
        let wd = pos(&|e| e.starts_with("watchdog start")).expect("watchdog never started");
        assert!(
            first_read < wd && wd < first_on,
            "watchdog armed at activation: {ev:?}"
        );
    }
    // Torque reached the motor while enabled.
    let last_off = ev.iter().rposition(|e| *e == off).unwrap();
    assert!(last_off > first_on, "never disabled after the run");
    let driven = ev[first_on..last_off]
        .iter()
        .filter(|e| e.starts_with(out_prefix) && *e != zero_out)
        .count();
    assert!(
        driven > 100,
        "only {driven} non-zero commands reached the motor"
    );
    // The way out: zero, amplifier off, then closed.
    let last = |p: &str| ev.iter().rev().find(|e| e.starts_with(p)).cloned();
    assert_eq!(
        last("final amplifier volts").as_deref(),
        Some("final amplifier volts 0"),
        "{ev:?}"
    );
    assert_eq!(
        last(out_prefix).as_deref(),
        Some(zero_out),
        "last output not zero"
    );
    assert_eq!(
        last(enable_prefix).as_deref(),
        Some(off.as_str()),
        "amplifier left on"
    );
    if kind == Kind::Hil {
        let level = level(false, active_high);
        assert_eq!(
            last("final digital 0").unwrap(),
            format!("final digital 0 {level}")
        );
    }
    match end {
        End::Sigterm => assert!(!stderr.contains("fault"), "{stderr}"),
        End::BoardFault => assert!(stderr.contains("board error"), "{stderr}"),
        End::Panic => assert!(stderr.contains("--test-panic-at"), "{stderr}"),
    }
}

#[test]
fn quanser_hil_active_high_sigterm() {
    check(Kind::Hil, true, End::Sigterm);
}

#[test]
fn quanser_hil_active_low_sigterm() {
    check(Kind::Hil, false, End::Sigterm);
}

#[test]
fn quanser_hil_board_fault() {
    check(Kind::Hil, true, End::BoardFault);
}

#[test]
fn quanser_hil_active_low_panic_in_the_loop() {
    check(Kind::Hil, false, End::Panic);
}

#[test]
fn comedi_active_high_sigterm() {
    check(Kind::Comedi, true, End::Sigterm);
}

#[test]
fn comedi_active_low_sigterm() {
    check(Kind::Comedi, false, End::Sigterm);
}

#[test]
fn comedi_active_low_board_fault() {
    check(Kind::Comedi, false, End::BoardFault);
}

#[test]
fn comedi_panic_in_the_loop() {
    check(Kind::Comedi, true, End::Panic);
}
