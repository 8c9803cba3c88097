//! Handles on the stand-in vendor libraries (`pendubot-standin-hil`, `pendubot-standin-comedi`)
//! for the tests of the hardware backends and of the tools that use them: it finds (or builds)
//! the libraries and inspects and steers their simulated cards and devices.
//!
//! # How the stand-ins are found
//!
//! If `PENDUBOT_STANDIN_DIR` is set, `libhil.so` and `libcomedi.so` are taken from there.
//! Otherwise the first test to need them runs `cargo build -p pendubot-standin-hil -p
//! pendubot-standin-comedi --target-dir <workspace>/target/standin` (once per test process) and
//! uses `target/standin/debug/`. The separate target directory is what keeps this from waiting
//! forever on the build-directory lock that the outer `cargo test` holds; it works the same under
//! `cargo test` and `cargo test --release`, and on a clean checkout.
//!
//! Only for tests (a dev-dependency); it panics on any failure, as a test should.

use std::ffi::{CString, c_char, c_int};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use pendubot_daq::config::{
    ComediConfig, CounterEncoding, EnableLine, JointCalibration, MotorConfig, QuanserHilConfig,
    RigCalibration,
};

/// The directory with `libhil.so` and `libcomedi.so` (built on first use, see the crate docs).
pub fn standin_dir() -> &'static Path {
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

/// The stand-in HIL library's path.
pub fn hil_path() -> String {
    standin_dir()
        .join("libhil.so")
        .to_string_lossy()
        .into_owned()
}

/// The stand-in comedilib's path.
pub fn comedi_path() -> String {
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
type ReportChannels = unsafe extern "C" fn(*const c_char, u32, u32, u32);
type AoCode = unsafe extern "C" fn(*const c_char, u32) -> i64;

/// One simulated HIL card, named by its card id.
pub struct Card {
    s: Standin,
    id: CString,
}

impl Card {
    pub fn new(id: &str) -> Card {
        Card {
            s: hil(),
            id: c(id),
        }
    }
    pub fn set_type(&self, t: &str) {
        unsafe { self.s.f::<SetStr>("standin_hil_set_card_type")(self.id.as_ptr(), c(t).as_ptr()) }
    }
    pub fn set_state(&self, x: [f64; 4]) {
        unsafe {
            self.s.f::<SetState>("standin_hil_set_state")(self.id.as_ptr(), x[0], x[1], x[2], x[3])
        }
    }
    pub fn set_encoders(&self, rest1: i64, rest2: i64) {
        unsafe {
            self.s.f::<SetEnc>("standin_hil_set_encoders")(self.id.as_ptr(), rest1, rest2, 4096.0)
        }
    }
    pub fn inject(&self, function: &str, code: i32, times: i64) {
        unsafe {
            self.s.f::<Inject>("standin_hil_inject_error")(
                self.id.as_ptr(),
                c(function).as_ptr(),
                code,
                times,
            )
        }
    }
    /// Makes the card report these channel counts (encoders, analog outputs, digital lines)
    /// instead of its type's data sheet's.
    pub fn report_channels(&self, encoders: u32, analog_outputs: u32, digital_lines: u32) {
        unsafe {
            self.s.f::<ReportChannels>("standin_hil_report_channels")(
                self.id.as_ptr(),
                encoders,
                analog_outputs,
                digital_lines,
            )
        }
    }
    pub fn analog(&self, ch: u32) -> f64 {
        unsafe { self.s.f::<GetF>("standin_hil_analog")(self.id.as_ptr(), ch) }
    }
    pub fn digital(&self, line: u32) -> c_int {
        unsafe { self.s.f::<GetI>("standin_hil_digital")(self.id.as_ptr(), line) }
    }
    pub fn watchdog(&self) -> (bool, f64, u64, bool) {
        let (mut a, mut t, mut r, mut e) = (0, 0.0, 0, 0);
        unsafe {
            self.s.f::<Wd>("standin_hil_watchdog")(self.id.as_ptr(), &mut a, &mut t, &mut r, &mut e)
        };
        (a != 0, t, r, e != 0)
    }
    /// (times opened, open now)
    pub fn opened(&self) -> (u32, bool) {
        let v = unsafe { self.s.f::<GetU>("standin_hil_open_count")(self.id.as_ptr()) };
        (v & 0x7fff_ffff, v >> 31 == 1)
    }
    pub fn output_writes(&self) -> u32 {
        unsafe { self.s.f::<GetU>("standin_hil_output_writes")(self.id.as_ptr()) }
    }
    pub fn events(&self) -> Vec<String> {
        let mut buf = vec![0 as c_char; 1 << 16];
        unsafe {
            self.s.f::<Events>("standin_hil_events")(self.id.as_ptr(), buf.as_mut_ptr(), buf.len())
        };
        let s = unsafe { std::ffi::CStr::from_ptr(buf.as_ptr()) };
        s.to_string_lossy().lines().map(str::to_string).collect()
    }
}

// ---- comedi ----

/// One simulated comedi device, named by its device file.
pub struct Dev {
    s: Standin,
    name: CString,
}

impl Dev {
    pub fn new(name: &str) -> Dev {
        Dev {
            s: comedi(),
            name: c(name),
        }
    }
    pub fn set_state(&self, x: [f64; 4]) {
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
    pub fn set_encoders(&self, rest1: i64, rest2: i64) {
        unsafe {
            self.s.f::<SetEnc>("standin_comedi_set_encoders")(
                self.name.as_ptr(),
                rest1,
                rest2,
                4096.0,
            )
        }
    }
    pub fn inject(&self, function: &str, errno: i32, times: i64) {
        unsafe {
            self.s.f::<Inject>("standin_comedi_inject_error")(
                self.name.as_ptr(),
                c(function).as_ptr(),
                errno,
                times,
            )
        }
    }
    pub fn ao_code(&self) -> i64 {
        unsafe { self.s.f::<AoCode>("standin_comedi_ao_code")(self.name.as_ptr(), 0) }
    }
    pub fn do_line(&self) -> c_int {
        unsafe { self.s.f::<GetI>("standin_comedi_do")(self.name.as_ptr(), 0) }
    }
    pub fn opened(&self) -> (u32, bool) {
        let v = unsafe { self.s.f::<GetU>("standin_comedi_open_count")(self.name.as_ptr()) };
        (v & 0x7fff_ffff, v >> 31 == 1)
    }
    pub fn output_writes(&self) -> u32 {
        unsafe { self.s.f::<GetU>("standin_comedi_output_writes")(self.name.as_ptr()) }
    }
}

// ---- the rigs of the tests ----

/// A 4096-count joint on encoder `ch`, resting at `zero`.
pub fn joint(ch: u32, zero: i64, bits: u32, enc: CounterEncoding) -> JointCalibration {
    JointCalibration {
        encoder_channel: ch,
        counts_per_rev: 4096,
        sign: 1,
        zero_offset_counts: zero,
        counter_bits: bits,
        counter_encoding: enc,
    }
}

/// The Q8-USB rig of the tests: joints on encoders 0 and 1 (32-bit), 2 V/N·m, ±2.5 V, 1.5 N·m.
pub fn rig(zero1: i64, zero2: i64) -> RigCalibration {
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

/// A Q8-USB on the stand-in HIL library, card id `id`, enable line 0 active high.
pub fn hil_cfg(id: &str) -> QuanserHilConfig {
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

/// The MultiQ-3 rig of the tests: 24-bit offset-binary counters, ±5 V, 2 N·m.
pub fn multiq3_rig(zero1: i64, zero2: i64) -> RigCalibration {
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

/// A MultiQ-3 on the stand-in comedilib at `device`.
pub fn multiq3_cfg(device: &str) -> ComediConfig {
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

/// A stand-in Q8-USB card `id` resting at the encoder counts `rest`, with the configuration and
/// rig ([`hil_cfg`], [`rig`]) that open it.
pub fn hil_at_rest(id: &str, rest: (i64, i64)) -> (Card, QuanserHilConfig, RigCalibration) {
    let card = Card::new(id);
    card.set_encoders(rest.0, rest.1);
    (card, hil_cfg(id), rig(rest.0, rest.1))
}

/// The stand-ins' process-level hooks, for tests that run a whole binary on them.
pub use pendubot_standin_common::{ACTIVE_LOW_ENV, FAIL_ENV, TRACE_DIR_ENV};
