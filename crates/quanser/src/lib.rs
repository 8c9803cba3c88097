//! The Quanser HIL backend: [`QuanserBoard`] drives a Quanser card (Q8-USB, QPID-e, Q2-USB, …)
//! through the HIL C API (`hil.h`), loaded at run time so the project builds without the SDK.
//!
//! What it does with the card:
//!
//! * at open, **before any output is written**: validates the configuration (card type known,
//!   channels within the card type's), loads the library, opens the card, checks the channels
//!   against the counts the card reports (`hil_get_integer_property`, where the driver has it);
//!   then sets 4× quadrature on both encoders, makes the enable line an output and writes it
//!   inactive, writes 0 V and sets the watchdog's expiration states (0 V on the motor channel,
//!   enable line inactive): the amplifier is **off** and no watchdog runs;
//! * [`activate`](Board::activate) (the runtime, after the first good read): starts the watchdog
//!   with a timeout of `watchdog_periods` control periods, then enables the amplifier;
//!   [`deactivate`](Board::deactivate) (every way out of the loop): 0 V, the amplifier off,
//!   the watchdog stopped and cleared;
//! * per period: [`read_angles`](Board::read_angles) (`hil_read_encoder`, unwrapped and scaled,
//!   see [`pendubot_daq::calibration`]), [`write_torque`](Board::write_torque) (`hil_write_analog`),
//!   [`heartbeat`](Board::heartbeat) (`hil_watchdog_reload`);
//! * on any library error in those calls the board latches a fault: it writes 0 V, disables the
//!   amplifier and from then on writes only 0 V and refuses to enable the amplifier;
//! * on drop: 0 V, amplifier disabled, watchdog stopped and cleared, card closed.
//!
//! Library errors carry the HIL's own message (`msg_get_error_messageA`).
//!
//! # Real-time contract
//!
//! The per-period calls do not allocate unless they fail (building the error message does).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use libloading::Library;
use pendubot_daq::DaqError;
use pendubot_daq::Describe;
use pendubot_daq::calibration::{Joint, JointScale, MotorScale, RawEncoders};
use pendubot_daq::config::{QuanserHilConfig, RigCalibration};
use pendubot_daq::dynlib;
use pendubot_daq::latch::Latched;
use pendubot_daq::{Angles, Board, EmergencyZero, ErrorKind};
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};
use std::time::Duration;

/// `t_card`: an opaque card handle.
type TCard = *mut c_void;
/// `t_error`: 0 or positive on success, a negative `QERR_*` code on failure.
type TError = c_int;

type HilOpen = unsafe extern "C" fn(*const c_char, *const c_char, *mut TCard) -> TError;
type HilCard = unsafe extern "C" fn(TCard) -> TError;
type HilReadEncoder = unsafe extern "C" fn(TCard, *const u32, u32, *mut i32) -> TError;
type HilWriteAnalog = unsafe extern "C" fn(TCard, *const u32, u32, *const f64) -> TError;
type HilWriteDigital = unsafe extern "C" fn(TCard, *const u32, u32, *const c_char) -> TError;
type HilSetDigitalDirections =
    unsafe extern "C" fn(TCard, *const u32, u32, *const u32, u32) -> TError;
type HilSetEncoderCounts = unsafe extern "C" fn(TCard, *const u32, u32, *const i32) -> TError;
type HilSetQuadrature = unsafe extern "C" fn(TCard, *const u32, u32, *const c_int) -> TError;
type HilWatchdogAnalogState =
    unsafe extern "C" fn(TCard, *const c_uint, c_uint, *const f64) -> TError;
type HilWatchdogDigitalState =
    unsafe extern "C" fn(TCard, *const c_uint, c_uint, *const c_int) -> TError;
type HilWatchdogStart = unsafe extern "C" fn(TCard, f64) -> TError;
type HilGetIntegerProperty = unsafe extern "C" fn(TCard, *const c_int, u32, *mut c_int) -> TError;
type MsgGetErrorMessage = unsafe extern "C" fn(*const c_char, TError, *mut c_char, usize) -> TError;

/// `PROPERTY_INTEGER_NUMBER_OF_ENCODER_INPUTS`, `…_ANALOG_OUTPUTS`, `…_DIGITAL_OUTPUTS`.
const PROPERTY_CHANNEL_COUNTS: [c_int; 3] = [17, 20, 22];
/// `ENCODER_QUADRATURE_4X`.
const QUADRATURE_4X: c_int = 4;
/// `DIGITAL_STATE_LOW`, `DIGITAL_STATE_HIGH`.
const DIGITAL_STATE_LOW: c_int = 0;
const DIGITAL_STATE_HIGH: c_int = 1;

/// The library names tried when `board.quanser_hil.library` is not set.
pub const DEFAULT_HIL_LIBRARIES: &[&str] = &[
    "libhil.so",
    "/usr/lib/quanser/libhil.so",
    "/opt/quanser/hil_sdk/lib/libhil.so",
];
/// The library with `msg_get_error_messageA` if the HIL library does not export it.
pub const DEFAULT_MESSAGE_LIBRARIES: &[&str] = &[
    "libquanser_common.so",
    "/usr/lib/quanser/libquanser_common.so",
    "/opt/quanser/hil_sdk/lib/libquanser_common.so",
];

/// The resolved HIL functions; the libraries stay loaded as long as this lives.
struct HilApi {
    open: HilOpen,
    close: HilCard,
    read_encoder: HilReadEncoder,
    write_analog: HilWriteAnalog,
    write_digital: HilWriteDigital,
    set_digital_directions: HilSetDigitalDirections,
    set_encoder_counts: HilSetEncoderCounts,
    set_quadrature: HilSetQuadrature,
    wd_analog_state: HilWatchdogAnalogState,
    wd_digital_state: HilWatchdogDigitalState,
    wd_start: HilWatchdogStart,
    wd_reload: HilCard,
    wd_stop: HilCard,
    wd_clear: HilCard,
    get_integer_property: Option<HilGetIntegerProperty>,
    message: Option<MsgGetErrorMessage>,
    _libs: Vec<Library>,
}

const WHAT: &str = "quanser hil library";

impl HilApi {
    fn load(cfg: &QuanserHilConfig) -> Result<HilApi, DaqError> {
        let lib = dynlib::load(
            WHAT,
            &dynlib::candidates(cfg.library.as_deref(), DEFAULT_HIL_LIBRARIES),
        )?;
        // SAFETY: each type below is the signature declared in hil.h for that name.
        unsafe {
            let message =
                match dynlib::symbol::<MsgGetErrorMessage>(&lib, WHAT, "msg_get_error_messageA") {
                    Ok(f) => Some((f, None)),
                    Err(_) => dynlib::load(
                        "quanser message library",
                        &dynlib::candidates(
                            cfg.message_library.as_deref(),
                            DEFAULT_MESSAGE_LIBRARIES,
                        ),
                    )
                    .ok()
                    .and_then(|m| {
                        dynlib::symbol::<MsgGetErrorMessage>(
                            &m,
                            "quanser message library",
                            "msg_get_error_messageA",
                        )
                        .ok()
                        .map(|f| (f, Some(m)))
                    }),
                };
            let api = HilApi {
                open: dynlib::symbol(&lib, WHAT, "hil_open")?,
                close: dynlib::symbol(&lib, WHAT, "hil_close")?,
                read_encoder: dynlib::symbol(&lib, WHAT, "hil_read_encoder")?,
                write_analog: dynlib::symbol(&lib, WHAT, "hil_write_analog")?,
                write_digital: dynlib::symbol(&lib, WHAT, "hil_write_digital")?,
                set_digital_directions: dynlib::symbol(&lib, WHAT, "hil_set_digital_directions")?,
                set_encoder_counts: dynlib::symbol(&lib, WHAT, "hil_set_encoder_counts")?,
                set_quadrature: dynlib::symbol(&lib, WHAT, "hil_set_encoder_quadrature_mode")?,
                wd_analog_state: dynlib::symbol(
                    &lib,
                    WHAT,
                    "hil_watchdog_set_analog_expiration_state",
                )?,
                wd_digital_state: dynlib::symbol(
                    &lib,
                    WHAT,
                    "hil_watchdog_set_digital_expiration_state",
                )?,
                wd_start: dynlib::symbol(&lib, WHAT, "hil_watchdog_start")?,
                wd_reload: dynlib::symbol(&lib, WHAT, "hil_watchdog_reload")?,
                wd_stop: dynlib::symbol(&lib, WHAT, "hil_watchdog_stop")?,
                wd_clear: dynlib::symbol(&lib, WHAT, "hil_watchdog_clear")?,
                get_integer_property: dynlib::symbol(&lib, WHAT, "hil_get_integer_property").ok(),
                message: message.as_ref().map(|(f, _)| *f),
                _libs: {
                    let mut v = vec![lib];
                    if let Some((_, Some(m))) = message {
                        v.push(m);
                    }
                    v
                },
            };
            Ok(api)
        }
    }

    /// The HIL's own text for a (negative) error code.
    fn message(&self, code: TError) -> String {
        if let Some(f) = self.message {
            let mut buf = [0 as c_char; 512];
            // SAFETY: the buffer and its length are valid; the function NUL-terminates within it.
            let r = unsafe { f(std::ptr::null(), code, buf.as_mut_ptr(), buf.len()) };
            if r >= 0 {
                // SAFETY: NUL-terminated by the callee; the last byte is kept 0 to be sure.
                buf[buf.len() - 1] = 0;
                let s = unsafe { CStr::from_ptr(buf.as_ptr()) };
                let s = s.to_string_lossy().trim().to_string();
                if !s.is_empty() {
                    return s;
                }
            }
        }
        format!("hil error {code} (no message library)")
    }
}

/// The [`ErrorKind`] of a HIL error code (`-QERR_*`).
pub fn hil_error_kind(code: i32) -> ErrorKind {
    match -code {
        14 => ErrorKind::Timeout,                                  // TIMED_OUT
        25 | 44 | 88 | 108 | 113 | 176 => ErrorKind::Disconnected, // connection, handle, board not found
        3 | 121 | 124 | 127 | 133 | 136 | 139 | 330 => ErrorKind::OutOfRange, // channels
        107 | 109 | 179 | 15 => ErrorKind::Config, // driver, in use, unknown board type, library
        _ => ErrorKind::Other,
    }
}

/// A Quanser card behind the [`Board`] trait. See the module docs.
pub struct QuanserBoard {
    api: HilApi,
    card: TCard,
    cfg: QuanserHilConfig,
    joints: [JointScale; 2],
    encoders: [u32; 2],
    motor: MotorScale,
    watchdog_running: bool,
    watchdog_timeout_s: f64,
    fault: Option<DaqError>,
    last_volts: f64,
    /// Cleared on drop: the panic hook's handles then do nothing.
    liveness: pendubot_daq::emergency::Liveness,
}

// SAFETY: the card handle is only used through `&mut self` (one thread at a time); the HIL
// allows a card to be used from a thread other than the one that opened it.
unsafe impl Send for QuanserBoard {}

impl QuanserBoard {
    /// Opens and configures the card; `period` is the control period (the watchdog timeout is
    /// `watchdog_periods × period`). Fails before writing any output if the configuration does
    /// not fit the card.
    pub fn open(
        cfg: &QuanserHilConfig,
        rig: &RigCalibration,
        period: Duration,
    ) -> Result<QuanserBoard, DaqError> {
        rig.validate()?;
        cfg.validate_with(rig)?;
        if period.is_zero() {
            return Err(DaqError::new(
                ErrorKind::Config,
                "the control period must be positive",
            ));
        }
        let api = HilApi::load(cfg)?;
        let card_type = cstring(&cfg.card_type, "board.quanser_hil.card_type")?;
        let card_id = cstring(&cfg.card_id, "board.quanser_hil.card_id")?;
        let mut card: TCard = std::ptr::null_mut();
        // SAFETY: valid C strings and an out-pointer to a local.
        let r = unsafe { (api.open)(card_type.as_ptr(), card_id.as_ptr(), &mut card) };
        if r < 0 || card.is_null() {
            let kind = match hil_error_kind(r) {
                ErrorKind::OutOfRange | ErrorKind::Other => ErrorKind::Config,
                k => k,
            };
            let msg = api.message(r);
            return Err(DaqError::from_library(
                kind,
                &format!("hil_open(\"{}\", \"{}\")", cfg.card_type, cfg.card_id),
                r,
                &msg,
            ));
        }
        if let Err(e) = check_channel_counts(&api, card, cfg, rig) {
            // SAFETY: opened above, closed once; nothing was written.
            unsafe { (api.close)(card) };
            return Err(e);
        }
        let mut board = QuanserBoard {
            api,
            card,
            cfg: cfg.clone(),
            joints: [
                JointScale::new(Joint::One, rig.joint1.clone()),
                JointScale::new(Joint::Two, rig.joint2.clone()),
            ],
            encoders: [rig.joint1.encoder_channel, rig.joint2.encoder_channel],
            motor: MotorScale::new(rig.motor.clone()),
            watchdog_running: false,
            watchdog_timeout_s: 0.0,
            fault: None,
            last_volts: 0.0,
            liveness: Default::default(),
        };
        // From here on a failure drops `board`, which zeroes the output and closes the card.
        board.configure(period)?;
        Ok(board)
    }

    fn configure(&mut self, period: Duration) -> Result<(), DaqError> {
        let enc = self.encoders;
        let modes = [QUADRATURE_4X; 2];
        // SAFETY (all calls below): the arrays outlive the calls and their lengths are passed.
        let r = unsafe { (self.api.set_quadrature)(self.card, enc.as_ptr(), 2, modes.as_ptr()) };
        self.check(r, "hil_set_encoder_quadrature_mode")?;
        if self.cfg.zero_encoders_at_open {
            let counts = [
                self.joints[0].calibration().zero_offset_counts as i32,
                self.joints[1].calibration().zero_offset_counts as i32,
            ];
            let r = unsafe {
                (self.api.set_encoder_counts)(self.card, enc.as_ptr(), 2, counts.as_ptr())
            };
            self.check(r, "hil_set_encoder_counts")?;
        }
        if let Some(line) = self.cfg.enable_line {
            let outs = [line.channel];
            let r = unsafe {
                (self.api.set_digital_directions)(self.card, std::ptr::null(), 0, outs.as_ptr(), 1)
            };
            self.check(r, "hil_set_digital_directions")?;
        }
        self.write_enable(false)?;
        self.write_volts(0.0)?;
        let ch = [self.cfg.analog_channel as c_uint];
        let zero = [0.0f64];
        let r = unsafe { (self.api.wd_analog_state)(self.card, ch.as_ptr(), 1, zero.as_ptr()) };
        self.check(r, "hil_watchdog_set_analog_expiration_state")?;
        if let Some(line) = self.cfg.enable_line {
            let lines = [line.channel as c_uint];
            let off = [if line.active_high {
                DIGITAL_STATE_LOW
            } else {
                DIGITAL_STATE_HIGH
            }];
            let r =
                unsafe { (self.api.wd_digital_state)(self.card, lines.as_ptr(), 1, off.as_ptr()) };
            self.check(r, "hil_watchdog_set_digital_expiration_state")?;
        }
        // Started by `activate`, after the first good read: a watchdog started here would expire
        // while the daemon sets up its threads, before the first period reloads it.
        self.watchdog_timeout_s = period.as_secs_f64() * f64::from(self.cfg.watchdog_periods);
        // Anchor the unwrapping.
        self.read_angles()?;
        Ok(())
    }

    /// The hardware watchdog timeout in use, s.
    pub fn watchdog_timeout_s(&self) -> f64 {
        self.watchdog_timeout_s
    }

    /// The volts last written to the motor channel.
    pub fn last_volts(&self) -> f64 {
        self.last_volts
    }

    /// The latched fault, if the board has faulted.
    pub fn fault(&self) -> Option<&DaqError> {
        self.fault.as_ref()
    }

    fn lib_error(&self, r: TError, what: &str) -> DaqError {
        DaqError::from_library(hil_error_kind(r), what, r, &self.api.message(r))
    }

    fn check(&self, r: TError, what: &str) -> Result<(), DaqError> {
        if r < 0 {
            Err(self.lib_error(r, what))
        } else {
            Ok(())
        }
    }

    fn read_raw(&mut self) -> Result<[i32; 2], DaqError> {
        let mut buf = [0i32; 2];
        // SAFETY: two channels into two slots.
        let r = unsafe {
            (self.api.read_encoder)(self.card, self.encoders.as_ptr(), 2, buf.as_mut_ptr())
        };
        self.check(r, "hil_read_encoder")?;
        Ok(buf)
    }
}

/// Checks the channels against the counts the card itself reports, where the driver reports
/// them (`hil_get_integer_property`); a driver that does not is checked against [`HIL_CARDS`]
/// only (done in validation).
///
/// [`HIL_CARDS`]: pendubot_daq::config::HIL_CARDS
fn check_channel_counts(
    api: &HilApi,
    card: TCard,
    cfg: &QuanserHilConfig,
    rig: &RigCalibration,
) -> Result<(), DaqError> {
    let Some(get) = api.get_integer_property else {
        return Ok(());
    };
    let mut n = [0 as c_int; 3];
    // SAFETY: three properties into three slots.
    let r = unsafe { get(card, PROPERTY_CHANNEL_COUNTS.as_ptr(), 3, n.as_mut_ptr()) };
    if r < 0 {
        return Ok(());
    }
    let [encoders, analog, digital] = n.map(|v| u32::try_from(v).unwrap_or(0));
    let out_of_range = |key: &str, what: &str, ch: u32, have: u32| {
        DaqError::new(
            ErrorKind::OutOfRange,
            format!(
                "{key}: channel {ch} is out of range: the {} \"{}\" reports {have} {what}",
                cfg.card_type, cfg.card_id
            ),
        )
    };
    for (name, j) in [("joint1", &rig.joint1), ("joint2", &rig.joint2)] {
        if j.encoder_channel >= encoders {
            let key = format!("board.{name}.encoder_channel");
            return Err(out_of_range(
                &key,
                "encoder inputs",
                j.encoder_channel,
                encoders,
            ));
        }
    }
    if cfg.analog_channel >= analog {
        return Err(out_of_range(
            "board.quanser_hil.analog_channel",
            "analog outputs",
            cfg.analog_channel,
            analog,
        ));
    }
    if let Some(line) = cfg.enable_line
        && line.channel >= digital
    {
        return Err(out_of_range(
            "board.quanser_hil.enable_line.channel",
            "digital outputs",
            line.channel,
            digital,
        ));
    }
    Ok(())
}

fn cstring(s: &str, key: &str) -> Result<CString, DaqError> {
    CString::new(s).map_err(|_| {
        DaqError::new(
            ErrorKind::Config,
            format!("{key}: contains a NUL byte: {s:?}"),
        )
    })
}

impl Latched for QuanserBoard {
    fn latch(&mut self) -> &mut Option<DaqError> {
        &mut self.fault
    }

    fn latched(&self) -> Option<&DaqError> {
        self.fault.as_ref()
    }

    fn write_volts(&mut self, v: f64) -> Result<(), DaqError> {
        let ch = [self.cfg.analog_channel];
        let buf = [v];
        // SAFETY: one channel, one value.
        let r = unsafe { (self.api.write_analog)(self.card, ch.as_ptr(), 1, buf.as_ptr()) };
        self.check(r, "hil_write_analog")?;
        self.last_volts = v;
        Ok(())
    }

    fn write_enable(&mut self, enabled: bool) -> Result<(), DaqError> {
        let Some(line) = self.cfg.enable_line else {
            return Ok(());
        };
        let lines = [line.channel];
        let level = [(enabled == line.active_high) as c_char];
        // SAFETY: one line, one value.
        let r = unsafe { (self.api.write_digital)(self.card, lines.as_ptr(), 1, level.as_ptr()) };
        self.check(r, "hil_write_digital")
    }

    fn motor_scale(&self) -> &MotorScale {
        &self.motor
    }
}

impl Board for QuanserBoard {
    type Error = DaqError;

    fn read_angles(&mut self) -> Result<Angles, DaqError> {
        match self.read_raw() {
            Ok(raw) => Ok(Angles {
                phi1: self.joints[0].update_angle(raw[0] as u32),
                phi2: self.joints[1].update_angle(raw[1] as u32),
            }),
            Err(e) => Err(self.trip(e)),
        }
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), DaqError> {
        self.latched_write_torque(tau_nm)
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), DaqError> {
        self.latched_set_amplifier(enabled)
    }

    fn torque_limit_nm(&self) -> f64 {
        self.motor.torque_limit_nm()
    }

    /// The watchdog started (`hil_watchdog_start`, expiring to 0 V and the enable line off),
    /// then the amplifier enabled. Refused on a latched board.
    fn activate(&mut self) -> Result<(), DaqError> {
        if let Some(e) = self.faulted_error() {
            return Err(e);
        }
        if !self.watchdog_running {
            // SAFETY: a valid card handle.
            let r = unsafe { (self.api.wd_start)(self.card, self.watchdog_timeout_s) };
            if let Err(e) = self.check(r, "hil_watchdog_start") {
                return Err(self.trip(e));
            }
            self.watchdog_running = true;
        }
        self.latched_set_amplifier(true)
    }

    /// 0 V, then the enable line off, then the watchdog stopped and cleared (so that an
    /// `activate` can start it again).
    fn deactivate(&mut self) -> Result<(), DaqError> {
        let z = self
            .latched_write_torque(0.0)
            .or_else(|_| self.write_volts(0.0));
        let a = self.write_enable(false);
        if self.watchdog_running {
            // SAFETY: a valid card handle.
            unsafe {
                (self.api.wd_stop)(self.card);
                (self.api.wd_clear)(self.card);
            }
            self.watchdog_running = false;
        }
        z.and(a)
    }

    /// 0 V on the motor channel, then the enable line off, through the library's own function
    /// pointers and the open card: no lock, no allocation, no message.
    fn emergency_zero(&mut self) -> Option<EmergencyZero> {
        let alive = self.liveness.arm();
        let (write_analog, write_digital) = (self.api.write_analog, self.api.write_digital);
        let card = self.card;
        let ch = [self.cfg.analog_channel];
        let enable = self.cfg.enable_line;
        Some(EmergencyZero::new(move || {
            if !alive.load(std::sync::atomic::Ordering::Acquire) {
                return;
            }
            let zero = [0.0f64];
            // SAFETY: the card is open while `alive` is set (cleared in `Drop` before the close,
            // on the board's own thread, the only one that fires this); one channel, one value.
            unsafe { write_analog(card, ch.as_ptr(), 1, zero.as_ptr()) };
            if let Some(line) = enable {
                let lines = [line.channel];
                let level = [(!line.active_high) as c_char];
                // SAFETY: as above; one line, one value.
                unsafe { write_digital(card, lines.as_ptr(), 1, level.as_ptr()) };
            }
        }))
    }

    fn heartbeat(&mut self) -> Result<(), DaqError> {
        if !self.watchdog_running {
            return Ok(());
        }
        // SAFETY: a valid card handle.
        let r = unsafe { (self.api.wd_reload)(self.card) };
        if r < 0 {
            let e = self.lib_error(r, "hil_watchdog_reload");
            return Err(self.trip(e));
        }
        if r == 0 {
            let e = DaqError::new(
                ErrorKind::Fault,
                format!(
                    "the hardware watchdog expired (no reload within {} periods): the card set 0 V \
                     and disabled the amplifier",
                    self.cfg.watchdog_periods
                ),
            );
            return Err(self.trip(e));
        }
        Ok(())
    }
}

impl RawEncoders for QuanserBoard {
    fn read_raw_counts(&mut self) -> Result<[i64; 2], DaqError> {
        let raw = self.read_raw()?;
        Ok([
            self.joints[0].decode(raw[0] as u32),
            self.joints[1].decode(raw[1] as u32),
        ])
    }
}

impl Describe for QuanserBoard {
    fn describe(&self) -> String {
        let j = |i: usize| {
            let c = self.joints[i].calibration();
            format!(
                "encoder {} ({} counts/rev, sign {:+}, zero at {} counts, {}-bit counter)",
                c.encoder_channel, c.counts_per_rev, c.sign, c.zero_offset_counts, c.counter_bits
            )
        };
        let enable = match self.cfg.enable_line {
            Some(l) => format!(
                "digital line {} (active {})",
                l.channel,
                if l.active_high { "high" } else { "low" }
            ),
            None => "none (the amplifier is always enabled)".to_string(),
        };
        format!(
            "quanser hil card {} \"{}\"\n  joint 1: {}\n  joint 2: {}\n  motor: analog output {}\n  \
             amplifier enable: {}\n  watchdog: {} periods, expires to 0 V",
            self.cfg.card_type,
            self.cfg.card_id,
            j(0),
            j(1),
            self.cfg.analog_channel,
            enable,
            self.cfg.watchdog_periods
        )
    }
}

impl Drop for QuanserBoard {
    fn drop(&mut self) {
        self.liveness.disarm();
        let _ = self.write_volts(0.0);
        let _ = self.write_enable(false);
        // SAFETY: a valid card handle, closed exactly once here.
        unsafe {
            if self.watchdog_running {
                (self.api.wd_stop)(self.card);
                (self.api.wd_clear)(self.card);
            }
            (self.api.close)(self.card);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hil_error_codes_map_to_kinds() {
        assert_eq!(hil_error_kind(-14), ErrorKind::Timeout);
        assert_eq!(hil_error_kind(-108), ErrorKind::Disconnected);
        assert_eq!(hil_error_kind(-133), ErrorKind::OutOfRange);
        assert_eq!(hil_error_kind(-179), ErrorKind::Config);
        assert_eq!(hil_error_kind(-1), ErrorKind::Other);
    }
}
