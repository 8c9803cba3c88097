//! The Quanser HIL backend against the stand-in HIL library (`crates/standin-hil`), loaded
//! through the same `libloading` path as the real one (found or built by
//! `pendubot-standin-probe`).

use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::config::EnableLine;
use pendubot_daq::{Board, BoardError, DaqError, ErrorKind};
use pendubot_quanser::QuanserBoard;
use pendubot_standin_probe::{Card, hil_at_rest, hil_cfg, rig};
use std::f64::consts::{PI, TAU};
use std::time::Duration;

const TS: Duration = Duration::from_micros(500);
const Q: f64 = TAU / 4096.0; // one count

fn open_hil(id: &str, rest: (i64, i64)) -> (Card, QuanserBoard) {
    let (card, cfg, rig) = hil_at_rest(id, rest);
    (card, QuanserBoard::open(&cfg, &rig, TS).unwrap())
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn hil_encoders_scale_into_the_model_convention() {
    let (card, mut b) = open_hil("scale", (1000, -200));
    let a = b.read_angles().unwrap();
    assert_eq!((a.phi1, a.phi2), (PI, 0.0), "at rest: A_r");
    card.set_state([PI + 0.3, 0.0, -0.2, 0.0]);
    let a = b.read_angles().unwrap();
    assert!(
        close(a.phi1, PI + 0.3, Q) && close(a.phi2, -0.2, Q),
        "{a:?}"
    );
}

#[test]
fn hil_unwraps_across_the_32_bit_counter_wrap() {
    let top = i64::from(i32::MAX) - 50;
    let (card, mut b) = open_hil("wrap32", (top, -i64::from(i32::MAX)));
    assert_eq!(b.read_angles().unwrap().phi1, PI);
    // +0.5 rad is +326 counts: past i32::MAX, the raw count wraps negative
    card.set_state([PI + 0.5, 0.0, -0.5, 0.0]);
    let raw = b.read_raw_counts().unwrap();
    assert!(
        raw[0] < 0 && raw[1] > 0,
        "the stand-in's counters wrapped: {raw:?}"
    );
    card.set_state([PI + 0.5, 0.0, -0.5, 0.0]);
    let a = b.read_angles().unwrap();
    assert!(
        close(a.phi1, PI + 0.5, Q) && close(a.phi2, -0.5, Q),
        "{a:?}"
    );
    // several turns the other way
    for k in 1..=8 {
        card.set_state([PI + 0.5 - 0.4 * f64::from(k), 0.0, 0.0, 0.0]);
        b.read_angles().unwrap();
    }
    card.set_state([PI - 2.7, 0.0, 0.0, 0.0]);
    assert!(close(b.read_angles().unwrap().phi1, PI - 2.7, Q));
}

#[test]
fn hil_torque_saturates_then_scales_then_clamps_to_the_dac_range() {
    let (card, mut b) = open_hil("volts", (0, 0));
    b.set_amplifier(true).unwrap();
    assert_eq!(card.digital(0), 1);
    b.write_torque(0.4).unwrap();
    assert!(close(card.analog(0), 0.8, 1e-12));
    b.write_torque(1.0).unwrap();
    assert!(close(card.analog(0), 2.0, 1e-12));
    b.write_torque(100.0).unwrap();
    assert_eq!(
        card.analog(0),
        2.5,
        "1.5 N·m → 3 V, clamped to the 2.5 V range"
    );
    b.write_torque(-100.0).unwrap();
    assert_eq!(card.analog(0), -2.5);
    let e = b.write_torque(f64::NAN).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::OutOfRange);
    assert_eq!(card.analog(0), 0.0);
    b.write_torque(0.1).unwrap();
    assert!(
        close(card.analog(0), 0.2, 1e-12),
        "a non-finite command does not latch"
    );
}

#[test]
fn hil_opens_disabled_and_activate_arms_the_watchdog_then_enables_and_heartbeat_reloads() {
    let (card, mut b) = open_hil("watchdog", (0, 0));
    // Open: amplifier off, 0 V, the expiry states set, no watchdog running yet.
    let (armed, _, reloads, expired) = card.watchdog();
    assert!(!armed && !expired, "no watchdog before activation");
    assert_eq!(reloads, 0);
    assert_eq!(card.digital(0), 0, "amplifier disabled at open");
    assert!(close(b.watchdog_timeout_s(), 0.005, 1e-12));
    b.read_angles().unwrap();
    b.activate().unwrap();
    let (armed, timeout, _, expired) = card.watchdog();
    assert!(armed && !expired);
    assert!(close(timeout, 10.0 * 0.0005, 1e-12));
    assert_eq!(card.digital(0), 1, "activate enables the amplifier");
    let ev = card.events();
    let pos = |p: &str| {
        ev.iter()
            .position(|e| e.starts_with(p))
            .unwrap_or_else(|| panic!("no {p:?} in {ev:?}"))
    };
    assert!(pos("quadrature 0 4") < pos("watchdog start"));
    assert!(pos("output line 0") < pos("digital 0 0"));
    assert!(
        pos("digital 0 0") < pos("analog 0 0"),
        "amplifier disabled before the first DAC write"
    );
    assert!(pos("watchdog analog 0 0") < pos("watchdog start"));
    assert!(
        pos("watchdog digital 0 0") < pos("watchdog start"),
        "expiry disables the amplifier"
    );
    assert!(
        pos("watchdog start") < pos("digital 0 1"),
        "the watchdog runs before the amplifier is enabled"
    );
    for _ in 0..25 {
        b.read_angles().unwrap();
        b.write_torque(0.2).unwrap();
        b.heartbeat().unwrap();
    }
    assert_eq!(card.watchdog().2, 25);
    assert!(!card.watchdog().3, "reloaded every period: never expires");
    // Deactivate: 0 V, the amplifier off, the watchdog stopped; it can be activated again.
    b.deactivate().unwrap();
    assert_eq!((card.analog(0), card.digital(0)), (0.0, 0));
    assert!(!card.watchdog().0, "watchdog stopped by deactivate");
    b.activate().unwrap();
    assert!(card.watchdog().0 && card.digital(0) == 1);
}

#[test]
fn hil_watchdog_expiry_is_a_fault_with_zero_volts_and_the_amplifier_off() {
    let (card, mut b) = open_hil("expiry", (0, 0));
    b.activate().unwrap();
    b.write_torque(0.5).unwrap();
    assert_eq!(card.analog(0), 1.0);
    for _ in 0..11 {
        b.read_angles().unwrap(); // the loop "hangs": no heartbeat
    }
    assert!(card.watchdog().3, "expired");
    assert_eq!(card.analog(0), 0.0);
    assert_eq!(card.digital(0), 0);
    let e = b.heartbeat().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Fault);
    assert!(e.to_string().contains("watchdog expired"), "{e}");
    assert_eq!(b.write_torque(0.5).unwrap_err().kind(), ErrorKind::Fault);
    assert!(b.set_amplifier(true).is_err());
    assert_eq!(card.analog(0), 0.0);
}

#[test]
fn hil_error_codes_become_readable_errors_and_latch_a_fault() {
    let (card, mut b) = open_hil("errors", (0, 0));
    b.set_amplifier(true).unwrap();
    b.write_torque(0.5).unwrap();
    card.inject("hil_read_encoder", -14, 1);
    let e: DaqError = b.read_angles().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Timeout);
    assert_eq!(e.code(), Some(-14));
    let msg = e.to_string();
    assert!(
        msg.contains("hil_read_encoder") && msg.contains("The operation timed out."),
        "{msg}"
    );
    // latched: 0 V, amplifier off, and it stays so
    assert_eq!(card.analog(0), 0.0);
    assert_eq!(card.digital(0), 0);
    let again = b.write_torque(0.5).unwrap_err();
    assert_eq!(again.kind(), ErrorKind::Fault);
    assert!(
        again.to_string().contains("timed out"),
        "names the first cause: {again}"
    );
    assert_eq!(card.analog(0), 0.0);
    assert!(b.set_amplifier(true).is_err());
    assert_eq!(card.digital(0), 0);
    assert!(b.read_angles().is_ok(), "reading still works for logging");

    let (card, mut b) = open_hil("errors-write", (0, 0));
    card.inject("hil_write_analog", -88, 1);
    let e = b.write_torque(0.3).unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert!(e.to_string().contains("invalid card handle"), "{e}");
}

#[test]
fn hil_drop_and_safe_stop_leave_zero_volts_and_the_amplifier_off() {
    let (card, mut b) = open_hil("drop", (0, 0));
    b.set_amplifier(true).unwrap();
    b.write_torque(0.5).unwrap();
    b.safe_stop().unwrap();
    assert_eq!((card.analog(0), card.digital(0)), (0.0, 0));
    b.set_amplifier(true).unwrap();
    b.write_torque(-0.5).unwrap();
    assert_eq!((card.analog(0), card.digital(0)), (-1.0, 1));
    drop(b);
    assert_eq!((card.analog(0), card.digital(0)), (0.0, 0));
    let (armed, ..) = card.watchdog();
    assert!(!armed, "watchdog stopped");
    assert_eq!(card.opened(), (1, false), "closed");
}

#[test]
fn hil_active_low_enable_line() {
    let id = "active-low";
    let card = Card::new(id);
    let mut cfg = hil_cfg(id);
    cfg.enable_line = Some(EnableLine {
        channel: 3,
        active_high: false,
    });
    let mut b = QuanserBoard::open(&cfg, &rig(0, 0), TS).unwrap();
    assert_eq!(card.digital(3), 1, "disabled = high");
    b.set_amplifier(true).unwrap();
    assert_eq!(card.digital(3), 0);
    drop(b);
    assert_eq!(card.digital(3), 1);
}

#[test]
fn hil_zero_encoders_at_open_sets_the_counters_to_the_offsets() {
    let id = "zero-at-open";
    let card = Card::new(id);
    card.set_encoders(123_456, -98_765);
    let mut cfg = hil_cfg(id);
    cfg.zero_encoders_at_open = true;
    let mut b = QuanserBoard::open(&cfg, &rig(500, -500), TS).unwrap();
    assert_eq!(b.read_raw_counts().unwrap(), [500, -500]);
    let a = b.read_angles().unwrap();
    assert_eq!((a.phi1, a.phi2), (PI, 0.0));
}

#[test]
fn hil_missing_library_names_what_and_where() {
    let mut cfg = hil_cfg("missing");
    cfg.library = Some("/nonexistent/dir/libhil.so".into());
    let e = QuanserBoard::open(&cfg, &rig(0, 0), TS).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::Config);
    let m = e.to_string();
    assert!(
        m.contains("quanser hil library") && m.contains("/nonexistent/dir/libhil.so"),
        "{m}"
    );
}

#[test]
fn hil_wrong_card_type_fails_before_any_output() {
    // the card present is a Q2-USB, the configuration says Q8-USB
    let card = Card::new("wrong-type");
    card.set_type("q2_usb");
    let e = QuanserBoard::open(&hil_cfg("wrong-type"), &rig(0, 0), TS)
        .err()
        .unwrap();
    let m = e.to_string();
    assert!(
        m.contains("hil_open(\"q8_usb\", \"wrong-type\")") && m.contains("not found"),
        "{m}"
    );
    assert_eq!(card.opened(), (0, false));
    assert_eq!(card.output_writes(), 0);
    // a type nobody knows is a configuration error naming the key, before loading anything
    let mut cfg = hil_cfg("wrong-type");
    cfg.card_type = "q8usb".into();
    cfg.library = Some("/nonexistent/libhil.so".into());
    let e = QuanserBoard::open(&cfg, &rig(0, 0), TS).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(
        e.to_string().contains("board.quanser_hil.card_type")
            && e.to_string().contains("\"q8usb\""),
        "{e}"
    );
}

#[test]
fn hil_channel_out_of_range_fails_before_any_output() {
    let card = Card::new("channels");
    let mut cfg = hil_cfg("channels");
    cfg.analog_channel = 8;
    let e = QuanserBoard::open(&cfg, &rig(0, 0), TS).err().unwrap();
    assert!(
        e.to_string().contains("board.quanser_hil.analog_channel")
            && e.to_string().contains("channel 8"),
        "{e}"
    );
    let mut r = rig(0, 0);
    r.joint2.encoder_channel = 2;
    let mut cfg = hil_cfg("channels");
    cfg.card_type = "q2_usb".into();
    card.set_type("q2_usb");
    let e = QuanserBoard::open(&cfg, &r, TS).err().unwrap();
    assert!(
        e.to_string().contains("board.joint2.encoder_channel"),
        "{e}"
    );
    assert_eq!(card.opened(), (0, false));
    assert_eq!(card.output_writes(), 0);
}

#[test]
fn hil_channels_are_checked_against_what_the_card_reports_before_any_output() {
    // a card variant with fewer analog outputs than the type's data sheet says
    let card = Card::new("reported");
    card.report_channels(8, 4, 8);
    let mut cfg = hil_cfg("reported");
    cfg.analog_channel = 5;
    let e = QuanserBoard::open(&cfg, &rig(0, 0), TS).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::OutOfRange);
    assert!(
        e.to_string().contains("board.quanser_hil.analog_channel")
            && e.to_string().contains("reports 4 analog outputs"),
        "{e}"
    );
    assert_eq!(card.opened(), (1, false), "opened to ask, closed again");
    assert_eq!(card.output_writes(), 0);
    cfg.analog_channel = 3;
    QuanserBoard::open(&cfg, &rig(0, 0), TS).unwrap();
}

// ---- the panic hook's pre-armed zero ----

#[test]
fn hil_emergency_zero_writes_zero_volts_and_disables_the_amplifier_then_is_inert_after_drop() {
    let (card, mut b) = open_hil("emergency", (0, 0));
    let ez = b
        .emergency_zero()
        .expect("the HIL board has a pre-armed zero");
    b.set_amplifier(true).unwrap();
    b.write_torque(0.5).unwrap();
    assert_eq!((card.analog(0), card.digital(0)), (1.0, 1));
    // Fired while the board is still "in use" (as in a panic): no call through `b`.
    ez.fire();
    assert_eq!((card.analog(0), card.digital(0)), (0.0, 0));
    b.set_amplifier(true).unwrap();
    b.write_torque(0.5).unwrap();
    drop(b);
    let writes = card.output_writes();
    ez.fire();
    assert_eq!(
        card.output_writes(),
        writes,
        "no write after the board was dropped"
    );
}
