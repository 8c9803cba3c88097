//! `pendubot::wiring::wiring_check` on the stand-in HIL library (whose card simulates the
//! pendubot): a configuration that matches the card passes, and each way of getting it wrong is
//! detected and named, without the arm leaving the check's trip band (issue 22, step 1).

use pendubot::wiring::{Finding, Wired, WiringOptions, WiringReport, wiring_check};
use pendubot_daq::config::RigCalibration;
use pendubot_quanser::QuanserBoard;
use pendubot_standin_probe::hil_at_rest;
use std::time::Duration;

const REST: (i64, i64) = (5000, -300);
/// A quarter turn at 4096 counts per revolution.
const QUARTER: i64 = 1024;

/// Runs the check on a card resting at `REST` whose configuration `miswire` changes.
fn check(id: &str, miswire: impl FnOnce(&mut RigCalibration)) -> WiringReport {
    let (card, cfg, mut rig) = hil_at_rest(id, REST);
    miswire(&mut rig);
    let wired = Wired {
        joint_sign: [rig.joint1.sign, rig.joint2.sign],
        torque_to_volts: rig.motor.torque_to_volts,
    };
    let mut board = QuanserBoard::open(&cfg, &rig, Duration::from_micros(500)).unwrap();
    // The stand-in steps its plant on each read: no need to wait between them.
    let opts = WiringOptions {
        pace: false,
        ..WiringOptions::default()
    };
    let rep = wiring_check(&mut board, wired, &opts).unwrap();
    // Whatever it found, the arm never left the trip band and the board ended safe.
    assert!(
        rep.max_excursion_rad < opts.trip_rad,
        "{id}: moved {} rad",
        rep.max_excursion_rad
    );
    assert_eq!(card.analog(0), 0.0, "{id}: torque left on");
    assert_eq!(card.digital(0), 0, "{id}: amplifier left enabled");
    rep
}

#[test]
fn a_configuration_that_matches_the_rig_passes() {
    let rep = check("wiring-ok", |_| {});
    assert!(rep.ok(), "{:?}", rep.findings);
    let moved = rep.moved_rad.unwrap();
    assert!(moved[0] > 0.004 && moved[1] < -0.004, "{moved:?}");
    assert!(
        rep.pulse_nm > 0.0 && rep.pulse_nm <= 0.75,
        "{}",
        rep.pulse_nm
    );
}

#[test]
fn a_reversed_motor_sign_is_named_with_the_key_and_its_value() {
    let rep = check("wiring-motor", |r| {
        r.motor.torque_to_volts = -r.motor.torque_to_volts
    });
    assert_eq!(
        rep.findings,
        [Finding::MotorSign {
            torque_to_volts: 2.0
        }]
    );
    assert!(
        rep.findings[0]
            .to_string()
            .contains("set board.motor.torque_to_volts = 2")
    );
}

#[test]
fn a_reversed_encoder_sign_is_named_for_its_joint() {
    let rep = check("wiring-enc1", |r| r.joint1.sign = -1);
    assert_eq!(rep.findings, [Finding::EncoderSign { joint: 1, sign: 1 }]);
    assert!(
        rep.findings[0]
            .to_string()
            .contains("set board.joint1.sign = 1")
    );
    let rep = check("wiring-enc2", |r| r.joint2.sign = -1);
    assert_eq!(rep.findings, [Finding::EncoderSign { joint: 2, sign: 1 }]);
}

#[test]
fn a_zero_offset_a_quarter_turn_off_is_named_with_the_counts_at_rest() {
    let rep = check("wiring-zero", |r| r.joint1.zero_offset_counts += QUARTER);
    assert_eq!(
        rep.moved_rad, None,
        "no pulse on an arm that does not read A_r"
    );
    match rep.findings.as_slice() {
        [
            Finding::ZeroOffset {
                joint: 1,
                reads_rad,
                counts,
                ..
            },
        ] => {
            assert_eq!(*counts, REST.0);
            assert!(
                (reads_rad.abs() - std::f64::consts::FRAC_PI_2).abs() < 0.01,
                "{reads_rad}"
            );
        }
        f => panic!("{f:?}"),
    }
    assert!(
        rep.findings[0]
            .to_string()
            .contains("set board.joint1.zero_offset_counts = 5000")
    );
}
