//! The interactive board tools (`pendubot::board_check`, behind `pendubot board check` and
//! `calibrate-zero`) on a Quanser backend against the stand-in HIL library (found or built by
//! `pendubot-standin-probe`).

use pendubot::board_check::{CalibrateError, board_check, calibrate_zero};
use pendubot_quanser::QuanserBoard;
use pendubot_standin_probe::{Card, hil_at_rest};
use std::f64::consts::{PI, TAU};
use std::time::Duration;

const TS: Duration = Duration::from_micros(500);
const Q: f64 = TAU / 4096.0; // one count

fn open_hil(id: &str, rest: (i64, i64)) -> (Card, QuanserBoard) {
    let (card, cfg, rig) = hil_at_rest(id, rest);
    (card, QuanserBoard::open(&cfg, &rig, TS).unwrap())
}

#[test]
fn board_check_reports_angles_with_the_amplifier_off() {
    let (card, mut b) = open_hil("check", (0, 0));
    card.set_state([PI + 0.1, 0.0, 0.0, 0.0]);
    let mut out = Vec::new();
    let rep = board_check(&mut b, Duration::from_millis(250), &mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(rep.ok(), "{rep:?}\n{text}");
    assert!(rep.reads > 20, "{rep:?}");
    assert!(
        text.contains("quanser hil card q8_usb")
            && text.contains("phi1=")
            && text.contains("all checks passed"),
        "{text}"
    );
    assert_eq!(card.digital(0), 0);
    assert_eq!(card.analog(0), 0.0);
    assert!(!card.watchdog().3, "the watchdog was kept alive");
    let (lo, hi) = rep.phi1_range.unwrap();
    assert!(
        lo < PI + 0.1 + Q && hi > PI + 0.1 - Q,
        "it swung from π+0.1: {lo}..{hi}"
    );

    card.inject("hil_read_encoder", -14, -1);
    let rep = board_check(&mut b, Duration::from_millis(20), &mut Vec::new()).unwrap();
    assert!(!rep.ok() && rep.read_errors > 0);
    assert!(rep.first_error.unwrap().contains("timed out"));
}

#[test]
fn calibrate_zero_records_the_counts_at_rest_and_refuses_a_swinging_arm() {
    let (_card, mut b) = open_hil("calibrate", (1234, -77));
    let z = calibrate_zero(&mut b).unwrap();
    assert_eq!((z.joint1, z.joint2), (1234, -77));
    assert!(z.to_toml().contains("zero_offset_counts = 1234"));
    let (card, mut b) = open_hil("calibrate-swinging", (0, 0));
    card.set_state([PI + 0.5, 0.0, 0.0, 0.0]);
    match calibrate_zero(&mut b) {
        Err(CalibrateError::Moving {
            joint: 1,
            spread_counts,
        }) => assert!(spread_counts > 2),
        r => panic!("expected a moving-arm error, got {r:?}"),
    }
}
