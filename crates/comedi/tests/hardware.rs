//! The comedi backend against the stand-in comedilib (`crates/standin-comedi`) simulating a
//! MultiQ-3, loaded through the same `libloading` path as the real one (found or built by
//! `pendubot-standin-probe`).

use pendubot_comedi::ComediBoard;
use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::config::CounterEncoding;
use pendubot_daq::{Board, BoardError, ErrorKind};
use pendubot_standin_probe::{Dev, multiq3_cfg, multiq3_rig};
use std::f64::consts::{PI, TAU};

const Q: f64 = TAU / 4096.0; // one count

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

fn open_multiq3(name: &str, rest: (i64, i64)) -> (Dev, ComediBoard) {
    let d = Dev::new(name);
    d.set_encoders(rest.0, rest.1);
    let b = ComediBoard::open(&multiq3_cfg(name), &multiq3_rig(rest.0, rest.1)).unwrap();
    (d, b)
}

/// The 12-bit ±5 V code of `v`, as comedi_from_phys rounds it.
fn code(v: f64) -> i64 {
    ((v + 5.0) / 10.0 * 4095.0 + 0.5).floor() as i64
}

#[test]
fn comedi_unwraps_24_bit_offset_binary_counts_across_the_wrap() {
    // signed count just below the top of the 24-bit frame: the raw offset-binary value is 0xffffeb
    let top = 0x7f_ffff - 20;
    let (d, mut b) = open_multiq3("/dev/standin-wrap24", (top, -0x80_0000 + 5));
    let a = b.read_angles().unwrap();
    assert_eq!((a.phi1, a.phi2), (PI, 0.0));
    d.set_state([PI + 0.2, 0.0, -0.2, 0.0]);
    let raw = b.read_raw_counts().unwrap();
    assert!(raw[0] < 0 && raw[1] > 0, "both counters wrapped: {raw:?}");
    d.set_state([PI + 0.2, 0.0, -0.2, 0.0]);
    let a = b.read_angles().unwrap();
    assert!(
        close(a.phi1, PI + 0.2, Q) && close(a.phi2, -0.2, Q),
        "{a:?}"
    );
}

#[test]
fn comedi_writes_12_bit_codes_for_the_torque_and_zero_on_drop() {
    let (d, mut b) = open_multiq3("/dev/standin-volts", (0, 0));
    assert_eq!(d.ao_code(), code(0.0), "0 V written at open");
    assert_eq!(d.do_line(), 0);
    b.set_amplifier(true).unwrap();
    assert_eq!(d.do_line(), 1);
    b.write_torque(0.5).unwrap();
    assert_eq!(d.ao_code(), code(1.0));
    assert!(close(b.last_volts(), 1.0, 10.0 / 4095.0));
    b.write_torque(-9.0).unwrap();
    assert_eq!(d.ao_code(), code(-4.0), "saturated at 2 N·m → −4 V");
    drop(b);
    assert_eq!(d.ao_code(), code(0.0));
    assert_eq!(d.do_line(), 0);
    assert_eq!(d.opened(), (1, false));
}

#[test]
fn comedi_errors_carry_strerror_and_latch_zero_volts() {
    let (d, mut b) = open_multiq3("/dev/standin-errors", (0, 0));
    b.set_amplifier(true).unwrap();
    b.write_torque(1.0).unwrap();
    d.inject("comedi_data_read", 5, 1);
    let e = b.read_angles().unwrap_err();
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert!(
        e.to_string().contains("comedi_data_read") && e.to_string().contains("Input/output error"),
        "{e}"
    );
    assert_eq!(d.ao_code(), code(0.0));
    assert_eq!(d.do_line(), 0);
    assert_eq!(b.write_torque(1.0).unwrap_err().kind(), ErrorKind::Fault);
    assert_eq!(d.ao_code(), code(0.0));
}

#[test]
fn comedi_mismatches_fail_before_any_output() {
    let name = "/dev/standin-mismatch";
    let d = Dev::new(name);
    // a 32-bit calibration on the MultiQ-3's 24-bit counters
    let mut r = multiq3_rig(0, 0);
    r.joint1.counter_bits = 32;
    r.joint1.counter_encoding = CounterEncoding::TwosComplement;
    let e = ComediBoard::open(&multiq3_cfg(name), &r).err().unwrap();
    assert!(
        e.to_string().contains("board.joint1.counter_bits") && e.to_string().contains("16777215"),
        "{e}"
    );
    // a DAC channel the device does not have
    let mut cfg = multiq3_cfg(name);
    cfg.dac_channel = 8;
    let e = ComediBoard::open(&cfg, &multiq3_rig(0, 0)).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::OutOfRange);
    assert!(
        e.to_string().contains("board.comedi.dac_channel") && e.to_string().contains("channel 8"),
        "{e}"
    );
    // the encoders on a subdevice that is not a counter
    let mut cfg = multiq3_cfg(name);
    cfg.encoder_subdevice = 1;
    let e = ComediBoard::open(&cfg, &multiq3_rig(0, 0)).err().unwrap();
    assert!(
        e.to_string().contains("board.comedi.encoder_subdevice"),
        "{e}"
    );
    // a DAC range wider than ±5 V
    let mut r = multiq3_rig(0, 0);
    r.motor.dac_range_v = 10.0;
    let e = ComediBoard::open(&multiq3_cfg(name), &r).err().unwrap();
    assert!(e.to_string().contains("board.motor.dac_range_v"), "{e}");
    assert_eq!(d.output_writes(), 0, "nothing was written");
    assert_eq!(d.opened(), (4, false), "opened to check, and closed again");
}

#[test]
fn comedi_missing_library_and_device_errors_are_clear() {
    let mut cfg = multiq3_cfg("/dev/standin-missing");
    cfg.library = Some("/nonexistent/libcomedi.so.0".into());
    let e = ComediBoard::open(&cfg, &multiq3_rig(0, 0)).err().unwrap();
    assert_eq!(e.kind(), ErrorKind::Config);
    assert!(
        e.to_string().contains("comedi library")
            && e.to_string().contains("/nonexistent/libcomedi.so.0"),
        "{e}"
    );
    let d = Dev::new("/dev/standin-nodev");
    d.inject("comedi_open", 19, 1);
    let e = ComediBoard::open(&multiq3_cfg("/dev/standin-nodev"), &multiq3_rig(0, 0))
        .err()
        .unwrap();
    assert_eq!(e.kind(), ErrorKind::Disconnected);
    assert!(
        e.to_string()
            .contains("comedi_open(\"/dev/standin-nodev\")")
            && e.to_string().contains("No such device"),
        "{e}"
    );
}

// ---- the panic hook's pre-armed zero ----

#[test]
fn comedi_emergency_zero_writes_the_zero_code_and_disables_the_amplifier_then_is_inert_after_drop()
{
    let (d, mut b) = open_multiq3("/dev/standin-emergency", (0, 0));
    let ez = b
        .emergency_zero()
        .expect("the comedi board has a pre-armed zero");
    b.set_amplifier(true).unwrap();
    b.write_torque(0.5).unwrap();
    assert_eq!((d.ao_code(), d.do_line()), (code(1.0), 1));
    ez.fire();
    assert_eq!((d.ao_code(), d.do_line()), (code(0.0), 0));
    drop(b);
    let writes = d.output_writes();
    ez.fire();
    assert_eq!(
        d.output_writes(),
        writes,
        "no write after the board was dropped"
    );
}
