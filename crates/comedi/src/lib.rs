//! The comedi backend: [`ComediBoard`] drives a comedi device (a MultiQ-3 with its 24-bit
//! offset-binary encoder counters and 12-bit ±5 V DACs, or any board with a counter and an
//! analog output subdevice) through comedilib (`comedilib.h`), loaded at run time.
//!
//! At open, **before any output is written**, it checks the subdevices' types, the channels
//! against the subdevices' channel counts, the counters' width (`maxdata`) against
//! `counter_bits`, and the DAC range against `dac_range_v`. Then it makes the enable line an
//! output (on a DIO subdevice), disables the amplifier and writes 0 V. The runtime enables the
//! amplifier with [`activate`](Board::activate) after the first good read, and
//! [`deactivate`](Board::deactivate) writes 0 V and disables it on every way out.
//!
//! Comedi has no hardware watchdog: [`heartbeat`](Board::heartbeat) does nothing, and a hung
//! process leaves the last output on the DAC (see `docs/hardware.md` for an external watchdog).
//! Faults latch as in `pendubot-quanser`. Errors carry `comedi_strerror(comedi_errno())`.
//!
//! A DAC code is `comedi_from_phys(V)`, so 0 V is written as the code nearest 0 V (on a 12-bit
//! ±5 V DAC, 2048 = +1.2 mV).
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

use libloading::Library;
use pendubot_daq::DaqError;
use pendubot_daq::Describe;
use pendubot_daq::calibration::{Joint, JointScale, MotorScale, RawEncoders};
use pendubot_daq::config::{ComediConfig, RigCalibration};
use pendubot_daq::dynlib;
use pendubot_daq::latch::Latched;
use pendubot_daq::{Angles, Board, EmergencyZero, ErrorKind};
use std::ffi::{CStr, CString, c_char, c_int, c_uint, c_void};

/// `comedi_t *`.
type Dev = *mut c_void;
/// `lsampl_t`.
type Lsampl = c_uint;

/// `comedi_range`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComediRange {
    /// Lower end, in `unit`.
    pub min: f64,
    /// Upper end, in `unit`.
    pub max: f64,
    /// `UNIT_volt` = 0, `UNIT_mA` = 1, `UNIT_none` = 2.
    pub unit: c_uint,
}

type Open = unsafe extern "C" fn(*const c_char) -> Dev;
type Close = unsafe extern "C" fn(Dev) -> c_int;
type DataRead = unsafe extern "C" fn(Dev, c_uint, c_uint, c_uint, c_uint, *mut Lsampl) -> c_int;
type DataWrite = unsafe extern "C" fn(Dev, c_uint, c_uint, c_uint, c_uint, Lsampl) -> c_int;
type GetRange = unsafe extern "C" fn(Dev, c_uint, c_uint, c_uint) -> *mut ComediRange;
type GetMaxdata = unsafe extern "C" fn(Dev, c_uint, c_uint) -> Lsampl;
type GetNSubdevices = unsafe extern "C" fn(Dev) -> c_int;
type SubdevQuery = unsafe extern "C" fn(Dev, c_uint) -> c_int;
type ToPhys = unsafe extern "C" fn(Lsampl, *mut ComediRange, Lsampl) -> f64;
type FromPhys = unsafe extern "C" fn(f64, *mut ComediRange, Lsampl) -> Lsampl;
type Strerror = unsafe extern "C" fn(c_int) -> *mut c_char;
type Errno = unsafe extern "C" fn() -> c_int;
type DioOp = unsafe extern "C" fn(Dev, c_uint, c_uint, c_uint) -> c_int;

/// Subdevice types (`COMEDI_SUBD_*`).
const SUBD_AO: c_int = 2;
const SUBD_DO: c_int = 4;
const SUBD_DIO: c_int = 5;
const SUBD_COUNTER: c_int = 6;
/// `COMEDI_OUTPUT`.
const COMEDI_OUTPUT: c_uint = 1;

/// The library names tried when `board.comedi.library` is not set.
pub const DEFAULT_COMEDI_LIBRARIES: &[&str] = &["libcomedi.so.0", "libcomedi.so"];

const WHAT: &str = "comedi library (comedilib)";

struct ComediApi {
    open: Open,
    close: Close,
    data_read: DataRead,
    data_write: DataWrite,
    get_range: GetRange,
    get_maxdata: GetMaxdata,
    get_n_subdevices: GetNSubdevices,
    get_subdevice_type: SubdevQuery,
    get_n_channels: SubdevQuery,
    to_phys: ToPhys,
    from_phys: FromPhys,
    strerror: Strerror,
    errno: Errno,
    dio_config: DioOp,
    dio_write: DioOp,
    _lib: Library,
}

impl ComediApi {
    fn load(cfg: &ComediConfig) -> Result<ComediApi, DaqError> {
        let lib = dynlib::load(
            WHAT,
            &dynlib::candidates(cfg.library.as_deref(), DEFAULT_COMEDI_LIBRARIES),
        )?;
        // SAFETY: each type is the signature declared in comedilib.h for that name.
        unsafe {
            Ok(ComediApi {
                open: dynlib::symbol(&lib, WHAT, "comedi_open")?,
                close: dynlib::symbol(&lib, WHAT, "comedi_close")?,
                data_read: dynlib::symbol(&lib, WHAT, "comedi_data_read")?,
                data_write: dynlib::symbol(&lib, WHAT, "comedi_data_write")?,
                get_range: dynlib::symbol(&lib, WHAT, "comedi_get_range")?,
                get_maxdata: dynlib::symbol(&lib, WHAT, "comedi_get_maxdata")?,
                get_n_subdevices: dynlib::symbol(&lib, WHAT, "comedi_get_n_subdevices")?,
                get_subdevice_type: dynlib::symbol(&lib, WHAT, "comedi_get_subdevice_type")?,
                get_n_channels: dynlib::symbol(&lib, WHAT, "comedi_get_n_channels")?,
                to_phys: dynlib::symbol(&lib, WHAT, "comedi_to_phys")?,
                from_phys: dynlib::symbol(&lib, WHAT, "comedi_from_phys")?,
                strerror: dynlib::symbol(&lib, WHAT, "comedi_strerror")?,
                errno: dynlib::symbol(&lib, WHAT, "comedi_errno")?,
                dio_config: dynlib::symbol(&lib, WHAT, "comedi_dio_config")?,
                dio_write: dynlib::symbol(&lib, WHAT, "comedi_dio_write")?,
                _lib: lib,
            })
        }
    }

    /// The last error: its errno and `comedi_strerror`'s text.
    fn last_error(&self) -> (c_int, String) {
        // SAFETY: plain calls; comedi_strerror returns a static string or NULL.
        unsafe {
            let n = (self.errno)();
            let p = (self.strerror)(n);
            let s = if p.is_null() {
                format!("comedi error {n}")
            } else {
                CStr::from_ptr(p).to_string_lossy().into_owned()
            };
            (n, s)
        }
    }

    fn error(&self, what: &str) -> DaqError {
        let (n, s) = self.last_error();
        DaqError::from_library(comedi_error_kind(n), what, n, &s)
    }
}

/// The [`ErrorKind`] of a comedi errno.
pub fn comedi_error_kind(errno: c_int) -> ErrorKind {
    match errno {
        110 | 62 => ErrorKind::Timeout,             // ETIMEDOUT, ETIME
        5 | 6 | 19 | 32 => ErrorKind::Disconnected, // EIO, ENXIO, ENODEV, EPIPE
        22 | 33 | 34 => ErrorKind::OutOfRange,      // EINVAL, EDOM, ERANGE
        2 | 13 | 16 => ErrorKind::Config,           // ENOENT, EACCES, EBUSY
        _ => ErrorKind::Other,
    }
}

/// A comedi device behind the [`Board`] trait. See the module docs.
pub struct ComediBoard {
    api: ComediApi,
    dev: Dev,
    cfg: ComediConfig,
    joints: [JointScale; 2],
    encoders: [u32; 2],
    motor: MotorScale,
    dac_range: ComediRange,
    dac_maxdata: Lsampl,
    fault: Option<DaqError>,
    last_volts: f64,
    /// Cleared on drop: the panic hook's handles then do nothing.
    liveness: pendubot_daq::emergency::Liveness,
}

// SAFETY: the device handle is only used through `&mut self` (one thread at a time).
unsafe impl Send for ComediBoard {}

impl ComediBoard {
    /// Opens and checks the device; fails before writing any output if the configuration does
    /// not fit it.
    pub fn open(cfg: &ComediConfig, rig: &RigCalibration) -> Result<ComediBoard, DaqError> {
        rig.validate()?;
        cfg.validate_with(rig)?;
        let api = ComediApi::load(cfg)?;
        let path = CString::new(cfg.device.as_str()).map_err(|_| {
            DaqError::new(
                ErrorKind::Config,
                format!("board.comedi.device: contains a NUL byte: {:?}", cfg.device),
            )
        })?;
        // SAFETY: a valid C string.
        let dev = unsafe { (api.open)(path.as_ptr()) };
        if dev.is_null() {
            let (n, s) = api.last_error();
            let kind = match comedi_error_kind(n) {
                ErrorKind::Other | ErrorKind::OutOfRange => ErrorKind::Config,
                k => k,
            };
            return Err(DaqError::from_library(
                kind,
                &format!("comedi_open(\"{}\")", cfg.device),
                n,
                &s,
            ));
        }
        let checked = check_device(&api, dev, cfg, rig);
        let (dac_range, dac_maxdata) = match checked {
            Ok(x) => x,
            Err(e) => {
                // SAFETY: opened above, closed once; nothing was written.
                unsafe { (api.close)(dev) };
                return Err(e);
            }
        };
        let mut board = ComediBoard {
            api,
            dev,
            cfg: cfg.clone(),
            joints: [
                JointScale::new(Joint::One, rig.joint1.clone()),
                JointScale::new(Joint::Two, rig.joint2.clone()),
            ],
            encoders: [rig.joint1.encoder_channel, rig.joint2.encoder_channel],
            motor: MotorScale::new(rig.motor.clone()),
            dac_range,
            dac_maxdata,
            fault: None,
            last_volts: 0.0,
            liveness: Default::default(),
        };
        // From here on a failure drops `board`, which zeroes the output and closes the device.
        if let (Some(sub), Some(line)) = (cfg.dio_subdevice, cfg.enable_line) {
            // SAFETY: a valid handle; checked subdevice and channel.
            let is_dio = unsafe { (board.api.get_subdevice_type)(dev, sub) } == SUBD_DIO;
            if is_dio
                && unsafe { (board.api.dio_config)(dev, sub, line.channel, COMEDI_OUTPUT) } < 0
            {
                return Err(board.api.error("comedi_dio_config"));
            }
        }
        board.write_enable(false)?;
        board.write_volts(0.0)?;
        board.read_angles()?;
        Ok(board)
    }

    /// The volts last written to the motor channel (as `comedi_to_phys` of the code written).
    pub fn last_volts(&self) -> f64 {
        self.last_volts
    }

    /// The latched fault, if the board has faulted.
    pub fn fault(&self) -> Option<&DaqError> {
        self.fault.as_ref()
    }

    fn read_raw(&mut self) -> Result<[u32; 2], DaqError> {
        let mut out = [0u32; 2];
        for (i, ch) in self.encoders.into_iter().enumerate() {
            // SAFETY: a valid handle and an out-pointer into `out`.
            let r = unsafe {
                (self.api.data_read)(self.dev, self.cfg.encoder_subdevice, ch, 0, 0, &mut out[i])
            };
            if r < 0 {
                return Err(self.api.error("comedi_data_read"));
            }
        }
        Ok(out)
    }
}

/// All checks against the device; returns the DAC range and maxdata.
fn check_device(
    api: &ComediApi,
    dev: Dev,
    cfg: &ComediConfig,
    rig: &RigCalibration,
) -> Result<(ComediRange, Lsampl), DaqError> {
    let cfg_err = |key: &str, msg: String| {
        DaqError::new(ErrorKind::Config, format!("{key}: {msg} on {}", cfg.device))
    };
    // SAFETY (whole function): query calls on a valid handle with checked subdevice numbers.
    let n_sub = unsafe { (api.get_n_subdevices)(dev) };
    if n_sub < 0 {
        return Err(api.error("comedi_get_n_subdevices"));
    }
    let subdev = |key: &str, sub: u32, want: &[c_int], name: &str| -> Result<c_int, DaqError> {
        if sub as c_int >= n_sub {
            return Err(cfg_err(
                key,
                format!(
                    "subdevice {sub} does not exist (the device has 0..{})",
                    n_sub - 1
                ),
            ));
        }
        let t = unsafe { (api.get_subdevice_type)(dev, sub) };
        if !want.contains(&t) {
            return Err(cfg_err(
                key,
                format!("subdevice {sub} is of type {t}, not {name}"),
            ));
        }
        Ok(t)
    };
    let channel = |key: &str, sub: u32, ch: u32| -> Result<(), DaqError> {
        let n = unsafe { (api.get_n_channels)(dev, sub) };
        if n < 0 {
            return Err(api.error("comedi_get_n_channels"));
        }
        if ch as c_int >= n {
            return Err(DaqError::new(
                ErrorKind::OutOfRange,
                format!(
                    "{key}: channel {ch} is out of range: subdevice {sub} of {} has channels 0..{}",
                    cfg.device,
                    n - 1
                ),
            ));
        }
        Ok(())
    };
    subdev(
        "board.comedi.encoder_subdevice",
        cfg.encoder_subdevice,
        &[SUBD_COUNTER],
        "a counter",
    )?;
    for (name, j) in [("joint1", &rig.joint1), ("joint2", &rig.joint2)] {
        let key = format!("board.{name}.encoder_channel");
        channel(&key, cfg.encoder_subdevice, j.encoder_channel)?;
        let maxdata = unsafe { (api.get_maxdata)(dev, cfg.encoder_subdevice, j.encoder_channel) };
        let want = (1u64 << j.counter_bits) - 1;
        if u64::from(maxdata) != want {
            return Err(cfg_err(
                &format!("board.{name}.counter_bits"),
                format!(
                    "{} bits, but the counter's maxdata is {maxdata}",
                    j.counter_bits
                ),
            ));
        }
    }
    subdev(
        "board.comedi.dac_subdevice",
        cfg.dac_subdevice,
        &[SUBD_AO],
        "an analog output",
    )?;
    channel(
        "board.comedi.dac_channel",
        cfg.dac_subdevice,
        cfg.dac_channel,
    )?;
    let p =
        unsafe { (api.get_range)(dev, cfg.dac_subdevice, cfg.dac_channel, cfg.dac_range_index) };
    if p.is_null() {
        return Err(api
            .error("comedi_get_range")
            .context("board.comedi.dac_range_index"));
    }
    let range = unsafe { *p };
    let maxdata = unsafe { (api.get_maxdata)(dev, cfg.dac_subdevice, cfg.dac_channel) };
    let v = rig.motor.dac_range_v;
    if range.unit != 0 || -v < range.min || v > range.max {
        return Err(cfg_err(
            "board.motor.dac_range_v",
            format!(
                "±{v} V does not fit the dac range [{}, {}] (unit {})",
                range.min, range.max, range.unit
            ),
        ));
    }
    if let (Some(sub), Some(line)) = (cfg.dio_subdevice, cfg.enable_line) {
        subdev(
            "board.comedi.dio_subdevice",
            sub,
            &[SUBD_DO, SUBD_DIO],
            "a digital output",
        )?;
        channel("board.comedi.enable_line.channel", sub, line.channel)?;
    }
    Ok((range, maxdata))
}

impl Latched for ComediBoard {
    fn latch(&mut self) -> &mut Option<DaqError> {
        &mut self.fault
    }

    fn latched(&self) -> Option<&DaqError> {
        self.fault.as_ref()
    }

    fn write_volts(&mut self, v: f64) -> Result<(), DaqError> {
        let mut rng = self.dac_range;
        // SAFETY: a valid range struct (our copy) and the channel's maxdata.
        let code = unsafe { (self.api.from_phys)(v, &mut rng, self.dac_maxdata) };
        let c = &self.cfg;
        let r = unsafe {
            (self.api.data_write)(
                self.dev,
                c.dac_subdevice,
                c.dac_channel,
                c.dac_range_index,
                c.aref,
                code,
            )
        };
        if r < 0 {
            return Err(self.api.error("comedi_data_write"));
        }
        self.last_volts = unsafe { (self.api.to_phys)(code, &mut rng, self.dac_maxdata) };
        Ok(())
    }

    fn write_enable(&mut self, enabled: bool) -> Result<(), DaqError> {
        let (Some(sub), Some(line)) = (self.cfg.dio_subdevice, self.cfg.enable_line) else {
            return Ok(());
        };
        let bit = c_uint::from(enabled == line.active_high);
        // SAFETY: a valid handle; checked subdevice and channel.
        if unsafe { (self.api.dio_write)(self.dev, sub, line.channel, bit) } < 0 {
            return Err(self.api.error("comedi_dio_write"));
        }
        Ok(())
    }

    fn motor_scale(&self) -> &MotorScale {
        &self.motor
    }
}

impl Board for ComediBoard {
    type Error = DaqError;

    fn read_angles(&mut self) -> Result<Angles, DaqError> {
        match self.read_raw() {
            Ok(raw) => Ok(Angles {
                phi1: self.joints[0].update_angle(raw[0]),
                phi2: self.joints[1].update_angle(raw[1]),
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

    /// The 0 V code (computed here, once) on the DAC channel, then the enable line off,
    /// through the library's own function pointers and the open device: no lock, no
    /// allocation, no message.
    fn emergency_zero(&mut self) -> Option<EmergencyZero> {
        let mut rng = self.dac_range;
        // SAFETY: a valid range struct (our copy) and the channel's maxdata.
        let zero_code = unsafe { (self.api.from_phys)(0.0, &mut rng, self.dac_maxdata) };
        let alive = self.liveness.arm();
        let (data_write, dio_write) = (self.api.data_write, self.api.dio_write);
        let dev = self.dev;
        let c = &self.cfg;
        let (sub, chan, range, aref) = (c.dac_subdevice, c.dac_channel, c.dac_range_index, c.aref);
        let enable = c.dio_subdevice.zip(c.enable_line);
        Some(EmergencyZero::new(move || {
            if !alive.load(std::sync::atomic::Ordering::Acquire) {
                return;
            }
            // SAFETY: the device is open while `alive` is set (cleared in `Drop` before the
            // close, on the board's own thread, the only one that fires this).
            unsafe { data_write(dev, sub, chan, range, aref, zero_code) };
            if let Some((dio, line)) = enable {
                // SAFETY: as above; a checked subdevice and channel.
                unsafe { dio_write(dev, dio, line.channel, c_uint::from(!line.active_high)) };
            }
        }))
    }
}

impl RawEncoders for ComediBoard {
    fn read_raw_counts(&mut self) -> Result<[i64; 2], DaqError> {
        let raw = self.read_raw()?;
        Ok([self.joints[0].decode(raw[0]), self.joints[1].decode(raw[1])])
    }
}

impl Describe for ComediBoard {
    fn describe(&self) -> String {
        let j = |i: usize| {
            let c = self.joints[i].calibration();
            format!(
                "counter {}/{} ({} counts/rev, sign {:+}, zero at {} counts, {}-bit {:?})",
                self.cfg.encoder_subdevice,
                c.encoder_channel,
                c.counts_per_rev,
                c.sign,
                c.zero_offset_counts,
                c.counter_bits,
                c.counter_encoding
            )
        };
        let enable = match (self.cfg.dio_subdevice, self.cfg.enable_line) {
            (Some(s), Some(l)) => format!(
                "digital {s}/{} (active {})",
                l.channel,
                if l.active_high { "high" } else { "low" }
            ),
            _ => "none (the amplifier is always enabled)".to_string(),
        };
        format!(
            "comedi device {}\n  joint 1: {}\n  joint 2: {}\n  motor: analog output {}/{} range [{}, {}] V, maxdata {}\n  \
             amplifier enable: {}\n  watchdog: none (comedi has no hardware watchdog)",
            self.cfg.device,
            j(0),
            j(1),
            self.cfg.dac_subdevice,
            self.cfg.dac_channel,
            self.dac_range.min,
            self.dac_range.max,
            self.dac_maxdata,
            enable
        )
    }
}

impl Drop for ComediBoard {
    fn drop(&mut self) {
        self.liveness.disarm();
        let _ = self.write_volts(0.0);
        let _ = self.write_enable(false);
        // SAFETY: a valid handle, closed exactly once here.
        unsafe { (self.api.close)(self.dev) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn comedi_errnos_map_to_kinds() {
        assert_eq!(comedi_error_kind(110), ErrorKind::Timeout);
        assert_eq!(comedi_error_kind(19), ErrorKind::Disconnected);
        assert_eq!(comedi_error_kind(22), ErrorKind::OutOfRange);
        assert_eq!(comedi_error_kind(13), ErrorKind::Config);
        assert_eq!(comedi_error_kind(0x1000), ErrorKind::Other);
    }
}
