//! The hardware backends against the stand-in vendor libraries (`crates/standin-hil`,
//! `crates/standin-comedi`), loaded through the same `libloading` path as the real ones.
//!
//! # How the stand-ins are found
//!
//! If `PENDUBOT_STANDIN_DIR` is set, `libhil.so` and `libcomedi.so` are taken from there.
//! Otherwise the first test to need them runs `cargo build -p pendubot-standin-hil -p
//! pendubot-standin-comedi --target-dir <workspace>/target/standin` (once per test process) and
//! uses `target/standin/debug/`. The separate target directory is what keeps this from waiting
//! forever on the build-directory lock that the outer `cargo test` holds; it works the same under
//! `cargo test` and `cargo test --release`, and on a clean checkout.

use pendubot_daq::calibration::RawEncoders;
use pendubot_daq::check::{CalibrateError, board_check, calibrate_zero};
use pendubot_daq::comedi::ComediBoard;
use pendubot_daq::config::{
    ComediConfig, CounterEncoding, EnableLine, JointCalibration, MotorConfig, QuanserHilConfig,
    RigCalibration,
};
use pendubot_daq::quanser::QuanserBoard;
use pendubot_daq::{Board, BoardError, DaqError, ErrorKind};
use std::f64::consts::{PI, TAU};
use std::ffi::{CString, c_char, c_int};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::Duration;

const TS: Duration = Duration::from_micros(500);
const Q: f64 = TAU / 4096.0; // one count

fn standin_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        if let Some(d) = std::env::var_os("PENDUBOT_STANDIN_DIR") {
            return PathBuf::from(d);
        }
        let ws = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let target = ws.join("target/standin");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args([
                "build",
                "--quiet",
                "-p",
                "pendubot-standin-hil",
                "-p",
                "pendubot-standin-comedi",
            ])
            .arg("--target-dir")
            .arg(&target)
            .current_dir(&ws)
            .status()
            .expect("run cargo to build the stand-in libraries");
        assert!(status.success(), "building the stand-in libraries failed");
        target.join("debug")
    })
}

fn hil_path() -> String {
    standin_dir()
        .join("libhil.so")
        .to_string_lossy()
        .into_owned()
}

fn comedi_path() -> String {
    standin_dir()
        .join("libcomedi.so")
        .to_string_lossy()
        .into_owned()
}

/// The stand-in's inspection functions, looked up by name.
struct Standin {
    lib: libloading::Library,
}

impl Standin {
    fn open(path: &str) -> Standin {
        // SAFETY: the stand-in has no unusual initialisers.
        Standin {
            lib: unsafe { libloading::Library::new(path) }.unwrap(),
        }
    }

    fn f<T: Copy>(&self, name: &str) -> T {
        // SAFETY: each caller states the stand-in's signature.
        unsafe { *self.lib.get::<T>(name).unwrap() }
    }
}

fn hil() -> Standin {
    Standin::open(&hil_path())
}

fn comedi() -> Standin {
    Standin::open(&comedi_path())
}

fn c(s: &str) -> CString {
    CString::new(s).unwrap()
}

type SetStr = unsafe extern "C" fn(*const c_char, *const c_char);
type SetState = unsafe extern "C" fn(*const c_char, f64, f64, f64, f64);
type SetEnc = unsafe extern "C" fn(*const c_char, i64, i64, f64);
type Inject = unsafe extern "C" fn(*const c_char, *const c_char, c_int, i64);
type GetF = unsafe extern "C" fn(*const c_char, u32) -> f64;
type GetI = unsafe extern "C" fn(*const c_char, u32) -> c_int;
type GetU = unsafe extern "C" fn(*const c_char) -> u32;
type Wd = unsafe extern "C" fn(*const c_char, *mut c_int, *mut f64, *mut u64, *mut c_int);
type Events = unsafe extern "C" fn(*const c_char, *mut c_char, usize) -> usize;
type AoCode = unsafe extern "C" fn(*const c_char, u32) -> i64;

/// One simulated HIL card, named by its card id.
struct Card {
    s: Standin,
    id: CString,
}

impl Card {
    fn new(id: &str) -> Card {
        Card {
            s: hil(),
            id: c(id),
        }
    }
    fn set_type(&self, t: &str) {
        unsafe { self.s.f::<SetStr>("standin_hil_set_card_type")(self.id.as_ptr(), c(t).as_ptr()) }
    }
    fn set_state(&self, x: [f64; 4]) {
        unsafe {
            self.s.f::<SetState>("standin_hil_set_state")(self.id.as_ptr(), x[0], x[1], x[2], x[3])
        }
    }
    fn set_encoders(&self, rest1: i64, rest2: i64) {
        unsafe {
            self.s.f::<SetEnc>("standin_hil_set_encoders")(self.id.as_ptr(), rest1, rest2, 4096.0)
        }
    }
    fn inject(&self, function: &str, code: i32, times: i64) {
        unsafe {
            self.s.f::<Inject>("standin_hil_inject_error")(
                self.id.as_ptr(),
                c(function).as_ptr(),
                code,
                times,
            )
        }
    }
    fn analog(&self, ch: u32) -> f64 {
        unsafe { self.s.f::<GetF>("standin_hil_analog")(self.id.as_ptr(), ch) }
    }
    fn digital(&self, line: u32) -> c_int {
        unsafe { self.s.f::<GetI>("standin_hil_digital")(self.id.as_ptr(), line) }
    }
    fn watchdog(&self) -> (bool, f64, u64, bool) {
        let (mut a, mut t, mut r, mut e) = (0, 0.0, 0, 0);
        unsafe {
            self.s.f::<Wd>("standin_hil_watchdog")(self.id.as_ptr(), &mut a, &mut t, &mut r, &mut e)
        };
        (a != 0, t, r, e != 0)
    }
    /// (times opened, open now)
    fn opened(&self) -> (u32, bool) {
        let v = unsafe { self.s.f::<GetU>("standin_hil_open_count")(self.id.as_ptr()) };
        (v & 0x7fff_ffff, v >> 31 == 1)
    }
    fn output_writes(&self) -> u32 {
        unsafe { self.s.f::<GetU>("standin_hil_output_writes")(self.id.as_ptr()) }
    }
    fn events(&self) -> Vec<String> {
        let mut buf = vec![0 as c_char; 1 << 16];
        unsafe {
            self.s.f::<Events>("standin_hil_events")(self.id.as_ptr(), buf.as_mut_ptr(), buf.len())
        };
        let s = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) };
        s.to_string_lossy().lines().map(str::to_string).collect()
    }
}

fn joint(ch: u32, zero: i64, bits: u32, enc: CounterEncoding) -> JointCalibration {
    JointCalibration {
        encoder_channel: ch,
        counts_per_rev: 4096,
        sign: 1,
        zero_offset_counts: zero,
        counter_bits: bits,
        counter_encoding: enc,
    }
}

fn rig(zero1: i64, zero2: i64) -> RigCalibration {
    RigCalibration {
        joint1: joint(0, zero1, 32, CounterEncoding::TwosComplement),
        joint2: joint(1, zero2, 32, CounterEncoding::TwosComplement),
        motor: MotorConfig {
            torque_to_volts: 2.0,
            dac_range_v: 2.5,
            torque_limit_nm: 1.5,
        },
    }
}

fn hil_cfg(id: &str) -> QuanserHilConfig {
    QuanserHilConfig {
        library: Some(hil_path()),
        message_library: None,
        card_type: "q8_usb".into(),
        card_id: id.into(),
        watchdog_periods: 10,
        analog_channel: 0,
        enable_line: Some(EnableLine {
            channel: 0,
            active_high: true,
        }),
        zero_encoders_at_open: false,
    }
}

fn open_hil(id: &str, rest: (i64, i64)) -> (Card, QuanserBoard) {
    let card = Card::new(id);
    card.set_encoders(rest.0, rest.1);
    let b = QuanserBoard::open(&hil_cfg(id), &rig(rest.0, rest.1), TS).unwrap();
    (card, b)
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
fn hil_watchdog_is_armed_at_zero_volts_before_any_torque_and_reloaded_by_heartbeat() {
    let (card, mut b) = open_hil("watchdog", (0, 0));
    let (armed, timeout, reloads, expired) = card.watchdog();
    assert!(armed && !expired);
    assert!(close(timeout, 10.0 * 0.0005, 1e-12));
    assert_eq!(reloads, 0);
    assert!(close(b.watchdog_timeout_s(), 0.005, 1e-12));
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
    for _ in 0..25 {
        b.read_angles().unwrap();
        b.write_torque(0.2).unwrap();
        b.heartbeat().unwrap();
    }
    assert_eq!(card.watchdog().2, 25);
    assert!(!card.watchdog().3, "reloaded every period: never expires");
}

#[test]
fn hil_watchdog_expiry_is_a_fault_with_zero_volts_and_the_amplifier_off() {
    let (card, mut b) = open_hil("expiry", (0, 0));
    b.set_amplifier(true).unwrap();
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
    let f: unsafe extern "C" fn(*const c_char, u32, u32, u32) =
        card.s.f("standin_hil_report_channels");
    unsafe { f(card.id.as_ptr(), 8, 4, 8) };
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

// ---- comedi (a MultiQ-3) ----

struct Dev {
    s: Standin,
    name: CString,
}

impl Dev {
    fn new(name: &str) -> Dev {
        Dev {
            s: comedi(),
            name: c(name),
        }
    }
    fn set_state(&self, x: [f64; 4]) {
        unsafe {
            self.s.f::<SetState>("standin_comedi_set_state")(
                self.name.as_ptr(),
                x[0],
                x[1],
                x[2],
                x[3],
            )
        }
    }
    fn set_encoders(&self, rest1: i64, rest2: i64) {
        unsafe {
            self.s.f::<SetEnc>("standin_comedi_set_encoders")(
                self.name.as_ptr(),
                rest1,
                rest2,
                4096.0,
            )
        }
    }
    fn inject(&self, function: &str, errno: i32, times: i64) {
        unsafe {
            self.s.f::<Inject>("standin_comedi_inject_error")(
                self.name.as_ptr(),
                c(function).as_ptr(),
                errno,
                times,
            )
        }
    }
    fn ao_code(&self) -> i64 {
        unsafe { self.s.f::<AoCode>("standin_comedi_ao_code")(self.name.as_ptr(), 0) }
    }
    fn do_line(&self) -> c_int {
        unsafe { self.s.f::<GetI>("standin_comedi_do")(self.name.as_ptr(), 0) }
    }
    fn opened(&self) -> (u32, bool) {
        let v = unsafe { self.s.f::<GetU>("standin_comedi_open_count")(self.name.as_ptr()) };
        (v & 0x7fff_ffff, v >> 31 == 1)
    }
    fn output_writes(&self) -> u32 {
        unsafe { self.s.f::<GetU>("standin_comedi_output_writes")(self.name.as_ptr()) }
    }
}

fn multiq3_rig(zero1: i64, zero2: i64) -> RigCalibration {
    RigCalibration {
        joint1: joint(0, zero1, 24, CounterEncoding::OffsetBinary),
        joint2: joint(1, zero2, 24, CounterEncoding::OffsetBinary),
        motor: MotorConfig {
            torque_to_volts: 2.0,
            dac_range_v: 5.0,
            torque_limit_nm: 2.0,
        },
    }
}

fn multiq3_cfg(device: &str) -> ComediConfig {
    ComediConfig {
        library: Some(comedi_path()),
        device: device.into(),
        encoder_subdevice: 4,
        dac_subdevice: 1,
        dac_channel: 0,
        dac_range_index: 0,
        aref: 0,
        dio_subdevice: Some(3),
        enable_line: Some(EnableLine {
            channel: 0,
            active_high: true,
        }),
    }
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

#[test]
fn the_configurations_in_docs_hardware_md_parse_and_validate() {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Top {
        board: pendubot_daq::config::BoardConfig,
        safety: Option<pendubot_daq::safety::SafetyConfig>,
    }
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/hardware.md");
    let doc = std::fs::read_to_string(path).unwrap();
    let blocks: Vec<&str> = doc
        .split("```toml")
        .skip(1)
        .map(|b| b.split("```").next().unwrap())
        .collect();
    assert_eq!(blocks.len(), 2, "a Q8-USB and a MultiQ-3 example");
    let mut kinds = Vec::new();
    for b in blocks {
        let t: Top = toml::from_str(b).unwrap_or_else(|e| panic!("{e}\n{b}"));
        t.board.validate().unwrap_or_else(|e| panic!("{e}\n{b}"));
        if let Some(s) = t.safety {
            s.validate().unwrap();
        }
        kinds.push(t.board.kind);
    }
    use pendubot_daq::config::BoardKind;
    assert_eq!(kinds, [BoardKind::QuanserHil, BoardKind::Comedi]);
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
