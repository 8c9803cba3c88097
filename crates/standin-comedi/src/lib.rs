//! A stand-in for comedilib, built as `libcomedi.so` with the real symbol names, simulating a
//! MultiQ-3 wired to a pendubot, so `pendubot-comedi` is tested through the same dynamic-loading
//! path as on a rig.
//!
//! Each device is identified by its file name (`comedi_open("/dev/…")`, any name works); its
//! state lives in a process-wide registry and outlives `comedi_close`.
//!
//! Subdevices (as the multiq3 driver): 0 AI (8 ch, 13 bit), 1 AO (8 ch, 12 bit, ±5 V), 2 DI
//! (16), 3 DO (16), 4 counter (8 encoders, 24-bit offset binary). Wiring: counter 0 = joint 1,
//! counter 1 = joint 2, AO 0 = amplifier command, DO 0 active high = amplifier enable. The plant
//! steps by 0.5 ms on each read of counter channel 0.
//!
//! Inspection and injection functions are prefixed `standin_comedi_`.
#![allow(clippy::missing_safety_doc)] // every function takes C pointers with comedilib's contract

use pendubot_standin_common::{Injections, Plant, Registry, c_str, lock};
use std::cell::Cell;
use std::ffi::{c_char, c_int, c_uint, c_void};
use std::sync::{Arc, Mutex};

type Dev = *mut c_void;

/// `comedi_range`.
#[repr(C)]
pub struct ComediRange {
    pub min: f64,
    pub max: f64,
    pub unit: c_uint,
}

static AO_RANGE: ComediRange = ComediRange {
    min: -5.0,
    max: 5.0,
    unit: 0,
};
static AI_RANGE: ComediRange = ComediRange {
    min: -5.0,
    max: 5.0,
    unit: 0,
};

const EINVAL: c_int = 22;
const ENODEV: c_int = 19;
const EIO: c_int = 5;
const ETIMEDOUT: c_int = 110;

/// (type, channels, maxdata)
const SUBDEVICES: [(c_int, c_int, u32); 5] = [
    (1, 8, 0x1fff),
    (2, 8, 0xfff),
    (3, 16, 1),
    (4, 16, 1),
    (6, 8, 0xff_ffff),
];

thread_local! {
    static ERRNO: Cell<c_int> = const { Cell::new(0) };
}

fn fail(errno: c_int) -> c_int {
    ERRNO.with(|e| e.set(errno));
    -1
}

#[derive(Default)]
struct Device {
    is_open: bool,
    open_count: u32,
    plant: Plant,
    ao_code: [u32; 8],
    ao_written: [bool; 8],
    do_bits: u16,
    output_writes: u32,
    inj: Injections,
    events: Vec<String>,
    /// The enable line (DIO channel 0) is active low.
    enable_active_low: bool,
}

impl Device {
    fn volts(code: u32) -> f64 {
        f64::from(code) / 4095.0 * 10.0 - 5.0
    }

    fn amplifier_volts(&self) -> f64 {
        if (self.do_bits & 1 == 1) != self.enable_active_low && self.ao_written[0] {
            Device::volts(self.ao_code[0])
        } else {
            0.0
        }
    }
}

static DEVICES: Registry<Device> = Registry::new();

fn dev_of(h: Dev) -> Option<Arc<Mutex<Device>>> {
    if h.is_null() {
        return None;
    }
    // SAFETY: handles are the boxed names made by comedi_open.
    Some(DEVICES.get(unsafe { &*(h as *const String) }))
}

fn with(h: Dev, name: &str, f: impl FnOnce(&mut Device) -> c_int) -> c_int {
    let Some(d) = dev_of(h) else {
        return fail(ENODEV);
    };
    let mut d = lock(&d);
    if !d.is_open {
        return fail(ENODEV);
    }
    if let Some(code) = d.inj.take(name) {
        d.events.push(format!("{name} failed {code}"));
        return fail(code);
    }
    f(&mut d)
}

fn subdev(sub: c_uint) -> Option<(c_int, c_int, u32)> {
    SUBDEVICES.get(sub as usize).copied()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_open(path: *const c_char) -> Dev {
    let name = unsafe { c_str(path) };
    let s = DEVICES.get(&name);
    let mut d = lock(&s);
    if let Some(code) = d.inj.take("comedi_open") {
        fail(code);
        return std::ptr::null_mut();
    }
    d.is_open = true;
    d.open_count += 1;
    d.events.push(format!("open {name}"));
    if let Some((f, code, after)) = pendubot_standin_common::env_fault() {
        d.inj.set_after(&f, code, after);
    }
    d.enable_active_low = pendubot_standin_common::env_enable_active_low();
    Box::into_raw(Box::new(name)).cast()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_close(dev: Dev) -> c_int {
    let r = with(dev, "comedi_close", |d| {
        d.is_open = false;
        d.events.push("close".into());
        // SAFETY: handles are the boxed names made by comedi_open, freed below.
        let name = unsafe { &*(dev as *const String) }.clone();
        let last = [format!("final amplifier volts {}", d.amplifier_volts())];
        pendubot_standin_common::write_trace(&name, &d.events, &last);
        0
    });
    if r == 0 {
        // SAFETY: made by comedi_open, freed once here.
        drop(unsafe { Box::from_raw(dev as *mut String) });
    }
    r
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_get_n_subdevices(dev: Dev) -> c_int {
    with(dev, "comedi_get_n_subdevices", |_| {
        SUBDEVICES.len() as c_int
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_get_subdevice_type(dev: Dev, sub: c_uint) -> c_int {
    with(dev, "comedi_get_subdevice_type", |_| {
        subdev(sub).map_or_else(|| fail(EINVAL), |s| s.0)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_get_n_channels(dev: Dev, sub: c_uint) -> c_int {
    with(dev, "comedi_get_n_channels", |_| {
        subdev(sub).map_or_else(|| fail(EINVAL), |s| s.1)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_get_maxdata(dev: Dev, sub: c_uint, chan: c_uint) -> u32 {
    let r = with(dev, "comedi_get_maxdata", |_| match subdev(sub) {
        Some(s) if (chan as c_int) < s.1 => s.2 as c_int,
        _ => 0,
    });
    r.max(0) as u32
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_get_range(
    dev: Dev,
    sub: c_uint,
    chan: c_uint,
    range: c_uint,
) -> *mut ComediRange {
    let r = with(dev, "comedi_get_range", |_| match subdev(sub) {
        Some((1, n, _)) | Some((2, n, _)) if (chan as c_int) < n && range == 0 => 0,
        _ => fail(EINVAL),
    });
    if r < 0 {
        return std::ptr::null_mut();
    }
    let p: *const ComediRange = if sub == 1 { &AO_RANGE } else { &AI_RANGE };
    p.cast_mut()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_to_phys(data: u32, rng: *mut ComediRange, maxdata: u32) -> f64 {
    if rng.is_null() || maxdata == 0 {
        return f64::NAN;
    }
    let r = unsafe { &*rng };
    f64::from(data) / f64::from(maxdata) * (r.max - r.min) + r.min
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_from_phys(v: f64, rng: *mut ComediRange, maxdata: u32) -> u32 {
    if rng.is_null() || maxdata == 0 {
        return 0;
    }
    let r = unsafe { &*rng };
    let s = (v - r.min) / (r.max - r.min) * f64::from(maxdata);
    if s.is_nan() || s < 0.0 {
        0
    } else if s > f64::from(maxdata) {
        maxdata
    } else {
        (s + 0.5).floor() as u32
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_data_read(
    dev: Dev,
    sub: c_uint,
    chan: c_uint,
    _range: c_uint,
    _aref: c_uint,
    out: *mut u32,
) -> c_int {
    with(dev, "comedi_data_read", |d| {
        let Some((ty, n, _)) = subdev(sub) else {
            return fail(EINVAL);
        };
        if chan as c_int >= n {
            return fail(EINVAL);
        }
        let v = if ty == 6 {
            let counts = d.plant.counts();
            let c = match chan {
                0 => counts[0],
                1 => counts[1],
                _ => 0,
            };
            let raw = ((c + 0x80_0000) & 0xff_ffff) as u32;
            if chan == 0 {
                d.events.push("read".into());
                let volts = d.amplifier_volts();
                d.plant.step(volts);
            }
            raw
        } else {
            0
        };
        unsafe { *out = v };
        1
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_data_write(
    dev: Dev,
    sub: c_uint,
    chan: c_uint,
    _range: c_uint,
    _aref: c_uint,
    data: u32,
) -> c_int {
    with(dev, "comedi_data_write", |d| {
        if sub != 1 || chan >= 8 || data > 0xfff {
            return fail(EINVAL);
        }
        d.ao_code[chan as usize] = data;
        d.ao_written[chan as usize] = true;
        d.output_writes += 1;
        d.events.push(format!("ao {chan} {data}"));
        1
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_dio_config(
    dev: Dev,
    sub: c_uint,
    _chan: c_uint,
    _dir: c_uint,
) -> c_int {
    // the multiq3 has no DIO subdevice: configuring a direction always fails
    with(dev, "comedi_dio_config", |_| {
        let _ = sub;
        fail(EINVAL)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn comedi_dio_write(
    dev: Dev,
    sub: c_uint,
    chan: c_uint,
    bit: c_uint,
) -> c_int {
    with(dev, "comedi_dio_write", |d| {
        if sub != 3 || chan >= 16 {
            return fail(EINVAL);
        }
        if bit != 0 {
            d.do_bits |= 1 << chan;
        } else {
            d.do_bits &= !(1 << chan);
        }
        d.output_writes += 1;
        d.events.push(format!("do {chan} {}", u8::from(bit != 0)));
        1
    })
}

#[unsafe(no_mangle)]
pub extern "C" fn comedi_errno() -> c_int {
    ERRNO.with(|e| e.get())
}

#[unsafe(no_mangle)]
pub extern "C" fn comedi_strerror(errnum: c_int) -> *mut c_char {
    let s: &'static std::ffi::CStr = match errnum {
        EIO => c"Input/output error",
        ENODEV => c"No such device",
        EINVAL => c"Invalid argument",
        ETIMEDOUT => c"Connection timed out",
        _ => c"Unknown error (stand-in comedilib)",
    };
    s.as_ptr().cast_mut()
}

// ---- inspection and injection (stand-in only) ----

fn named(name: *const c_char) -> Arc<Mutex<Device>> {
    DEVICES.get(&unsafe { c_str(name) })
}

/// Sets the true plant state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_set_state(
    name: *const c_char,
    phi1: f64,
    dphi1: f64,
    phi2: f64,
    dphi2: f64,
) {
    lock(&named(name)).plant.x = [phi1, dphi1, phi2, dphi2].into();
}

/// Sets the signed counts of the encoders with the arm at rest, and the counts per revolution.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_set_encoders(
    name: *const c_char,
    rest1: i64,
    rest2: i64,
    counts_per_rev: f64,
) {
    let s = named(name);
    let mut d = lock(&s);
    d.plant.counts_at_rest = [rest1, rest2];
    d.plant.counts_per_rev = counts_per_rev;
}

/// Makes the next `times` calls of `function` fail with errno `code` (negative times: all).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_inject_error(
    name: *const c_char,
    function: *const c_char,
    code: c_int,
    times: i64,
) {
    let f = unsafe { c_str(function) };
    lock(&named(name)).inj.set(&f, code, times);
}

/// The code last written to AO channel `chan` (−1 if never written).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_ao_code(name: *const c_char, chan: u32) -> i64 {
    let s = named(name);
    let d = lock(&s);
    let c = chan as usize % 8;
    if d.ao_written[c] {
        i64::from(d.ao_code[c])
    } else {
        -1
    }
}

/// The level of DO line `chan`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_do(name: *const c_char, chan: u32) -> c_int {
    c_int::from(lock(&named(name)).do_bits >> (chan % 16) & 1)
}

/// How often the device was opened, and whether it is open now (bit 31).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_open_count(name: *const c_char) -> u32 {
    let s = named(name);
    let d = lock(&s);
    d.open_count | (u32::from(d.is_open) << 31)
}

/// The number of output writes (AO and DO) so far.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_comedi_output_writes(name: *const c_char) -> u32 {
    lock(&named(name)).output_writes
}
