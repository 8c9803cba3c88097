//! A stand-in for the Quanser HIL library, built as `libhil.so` with the real symbol names, so
//! `pendubot-quanser` is tested through the same dynamic-loading path as on a rig.
//!
//! Each card is identified by its card identifier string (`hil_open(type, id, …)`); its state
//! lives in a process-wide registry and outlives `hil_close`, so tests can inspect what a board
//! left behind after it was dropped. Tests use a different identifier each.
//!
//! Wiring of the simulated rig (change with `standin_hil_wire`): encoder 0 = joint 1, encoder 1
//! = joint 2, analog output 0 = amplifier command, digital line 0 active high = amplifier
//! enable. The plant steps by `dt` (0.5 ms) on each `hil_read_encoder`, which also advances the
//! watchdog's clock. After the watchdog expires the outputs take their expiration states and
//! writes fail with `-QERR_INVALID_STATE` until `hil_watchdog_clear`.
//!
//! Inspection and injection functions are prefixed `standin_hil_`.
#![allow(clippy::missing_safety_doc)] // every function takes C pointers with the HIL's contract

use pendubot_standin_common::{Injections, Plant, Registry, c_str, copy_out, lock};
use std::ffi::{c_char, c_int, c_uint, c_void};
use std::sync::{Arc, Mutex};

type TError = c_int;
type TCard = *mut c_void;

const QERR_NOT_SUPPORTED: TError = 6;
const QERR_TIMED_OUT: TError = 14;
const QERR_INVALID_STATE: TError = 63;
const QERR_INVALID_CARD_HANDLE: TError = 88;
const QERR_BOARD_NOT_FOUND: TError = 108;
const QERR_BOARD_IN_USE: TError = 109;
const QERR_INVALID_ENCODER_INPUT_CHANNEL: TError = 124;
const QERR_INVALID_ANALOG_OUTPUT_CHANNEL: TError = 133;
const QERR_INVALID_DIGITAL_OUTPUT_CHANNEL: TError = 139;
const QERR_CONFLICTING_DIGITAL_DIRECTIONS: TError = 143;
const QERR_UNRECOGNIZED_BOARD_TYPE: TError = 179;

/// (type, encoders, analog outputs, digital lines)
const TYPES: &[(&str, u32, u32, u32)] = &[
    ("q8_usb", 8, 8, 8),
    ("q8", 8, 8, 32),
    ("q4", 4, 4, 16),
    ("qpid", 8, 8, 56),
    ("qpid_e", 8, 8, 56),
    ("q2_usb", 2, 2, 8),
];

struct Card {
    card_type: String,
    /// Channel counts reported by hil_get_integer_property instead of the type's.
    reported: Option<(u32, u32, u32)>,
    is_open: bool,
    open_count: u32,
    plant: Plant,
    enc: [u32; 2],
    analog_ch: u32,
    enable: (u32, bool),
    analog: [f64; 8],
    digital_out: u64,
    digital: u64,
    output_writes: u32,
    quadrature: [c_int; 8],
    wd_armed: bool,
    wd_timeout: f64,
    wd_since_reload: f64,
    wd_reloads: u64,
    wd_expired: bool,
    wd_analog: Vec<(u32, f64)>,
    wd_digital: Vec<(u32, c_int)>,
    inj: Injections,
    events: Vec<String>,
}

impl Default for Card {
    fn default() -> Card {
        Card {
            card_type: "q8_usb".into(),
            reported: None,
            is_open: false,
            open_count: 0,
            plant: Plant::default(),
            enc: [0, 1],
            analog_ch: 0,
            enable: (0, true),
            analog: [0.0; 8],
            digital_out: 0,
            digital: 0,
            output_writes: 0,
            quadrature: [0; 8],
            wd_armed: false,
            wd_timeout: 0.0,
            wd_since_reload: 0.0,
            wd_reloads: 0,
            wd_expired: false,
            wd_analog: Vec::new(),
            wd_digital: Vec::new(),
            inj: Injections::default(),
            events: Vec::new(),
        }
    }
}

impl Card {
    fn limits(&self) -> (u32, u32, u32) {
        TYPES
            .iter()
            .find(|t| t.0 == self.card_type)
            .map(|t| (t.1, t.2, t.3))
            .unwrap_or((0, 0, 0))
    }

    fn amplifier_volts(&self) -> f64 {
        let (line, high) = self.enable;
        let on = self.digital_out >> line & 1 == 1 && (self.digital >> line & 1 == 1) == high;
        if on {
            self.analog[self.analog_ch as usize % 8]
        } else {
            0.0
        }
    }

    fn expire(&mut self) {
        self.wd_expired = true;
        for &(ch, v) in &self.wd_analog {
            self.analog[ch as usize % 8] = v;
        }
        for &(line, s) in &self.wd_digital.clone() {
            self.set_line(line, s == 1);
        }
        self.events.push("watchdog expired".into());
    }

    fn set_line(&mut self, line: u32, high: bool) {
        if high {
            self.digital |= 1 << line;
        } else {
            self.digital &= !(1 << line);
        }
    }
}

static CARDS: Registry<Card> = Registry::new();

fn card_of(h: TCard) -> Option<Arc<Mutex<Card>>> {
    if h.is_null() {
        return None;
    }
    // SAFETY: handles are the boxed ids made by hil_open.
    let id = unsafe { &*(h as *const String) };
    Some(CARDS.get(id))
}

/// Runs `f` on the open card behind `h`, after an injected error for `name`.
fn with(h: TCard, name: &str, f: impl FnOnce(&mut Card) -> TError) -> TError {
    let Some(c) = card_of(h) else {
        return -QERR_INVALID_CARD_HANDLE;
    };
    let mut c = lock(&c);
    if !c.is_open {
        return -QERR_INVALID_CARD_HANDLE;
    }
    if let Some(code) = c.inj.take(name) {
        c.events.push(format!("{name} failed {code}"));
        return code;
    }
    f(&mut c)
}

unsafe fn slice<'a, T>(p: *const T, n: u32) -> &'a [T] {
    if p.is_null() || n == 0 {
        &[]
    } else {
        // SAFETY: by the HIL's contract, `p` holds `n` elements.
        unsafe { std::slice::from_raw_parts(p, n as usize) }
    }
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_open(
    card_type: *const c_char,
    id: *const c_char,
    card: *mut TCard,
) -> TError {
    let (ty, id) = unsafe { (c_str(card_type), c_str(id)) };
    let state = CARDS.get(&id);
    let mut c = lock(&state);
    if let Some(code) = c.inj.take("hil_open") {
        return code;
    }
    if !TYPES.iter().any(|t| t.0 == ty) {
        return -QERR_UNRECOGNIZED_BOARD_TYPE;
    }
    if ty != c.card_type {
        return -QERR_BOARD_NOT_FOUND;
    }
    if c.is_open {
        return -QERR_BOARD_IN_USE;
    }
    c.is_open = true;
    c.open_count += 1;
    c.events.push(format!("open {ty} {id}"));
    if let Some((f, code, after)) = pendubot_standin_common::env_fault() {
        c.inj.set_after(&f, code, after);
    }
    if pendubot_standin_common::env_enable_active_low() {
        c.enable.1 = false;
    }
    unsafe { *card = Box::into_raw(Box::new(id)).cast() };
    0
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_close(card: TCard) -> TError {
    let r = with(card, "hil_close", |c| {
        c.is_open = false;
        c.wd_armed = false;
        c.events.push("close".into());
        let id = if card.is_null() {
            String::new()
        } else {
            // SAFETY: handles are the boxed ids made by hil_open, freed below.
            unsafe { &*(card as *const String) }.clone()
        };
        let last = [
            format!(
                "final analog {} {}",
                c.analog_ch, c.analog[c.analog_ch as usize]
            ),
            format!(
                "final digital {} {}",
                c.enable.0,
                (c.digital >> c.enable.0) & 1
            ),
            format!("final amplifier volts {}", c.amplifier_volts()),
        ];
        pendubot_standin_common::write_trace(&id, &c.events, &last);
        0
    });
    if r == 0 {
        // SAFETY: made by hil_open, freed once here.
        drop(unsafe { Box::from_raw(card as *mut String) });
    }
    r
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_read_encoder(
    card: TCard,
    ch: *const u32,
    n: u32,
    buf: *mut i32,
) -> TError {
    let ch = unsafe { slice(ch, n) };
    with(card, "hil_read_encoder", |c| {
        let (n_enc, _, _) = c.limits();
        if ch.iter().any(|&k| k >= n_enc) {
            return -QERR_INVALID_ENCODER_INPUT_CHANNEL;
        }
        let counts = c.plant.counts();
        for (i, &k) in ch.iter().enumerate() {
            let v = if k == c.enc[0] {
                counts[0]
            } else if k == c.enc[1] {
                counts[1]
            } else {
                0
            };
            // a 32-bit counter: wraps
            unsafe { *buf.add(i) = v as i32 };
        }
        c.events.push("read".into());
        let volts = c.amplifier_volts();
        c.plant.step(volts);
        if c.wd_armed && !c.wd_expired {
            c.wd_since_reload += c.plant.dt;
            if c.wd_since_reload > c.wd_timeout + 1e-12 {
                c.expire();
            }
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_write_analog(
    card: TCard,
    ch: *const u32,
    n: u32,
    buf: *const f64,
) -> TError {
    let (ch, v) = unsafe { (slice(ch, n), slice(buf, n)) };
    with(card, "hil_write_analog", |c| {
        if ch.iter().any(|&k| k >= c.limits().1) {
            return -QERR_INVALID_ANALOG_OUTPUT_CHANNEL;
        }
        if c.wd_expired {
            return -QERR_INVALID_STATE;
        }
        for (&k, &x) in ch.iter().zip(v) {
            c.analog[k as usize] = x;
            c.events.push(format!("analog {k} {x}"));
        }
        c.output_writes += 1;
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_write_digital(
    card: TCard,
    lines: *const u32,
    n: u32,
    buf: *const c_char,
) -> TError {
    let (lines, v) = unsafe { (slice(lines, n), slice(buf, n)) };
    with(card, "hil_write_digital", |c| {
        if lines.iter().any(|&k| k >= c.limits().2) {
            return -QERR_INVALID_DIGITAL_OUTPUT_CHANNEL;
        }
        if lines.iter().any(|&k| c.digital_out >> k & 1 == 0) {
            return -QERR_CONFLICTING_DIGITAL_DIRECTIONS;
        }
        if c.wd_expired {
            return -QERR_INVALID_STATE;
        }
        for (&k, &x) in lines.iter().zip(v) {
            c.set_line(k, x != 0);
            c.events.push(format!("digital {k} {}", u8::from(x != 0)));
        }
        c.output_writes += 1;
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_set_digital_directions(
    card: TCard,
    inputs: *const u32,
    n_in: u32,
    outputs: *const u32,
    n_out: u32,
) -> TError {
    let (ins, outs) = unsafe { (slice(inputs, n_in), slice(outputs, n_out)) };
    with(card, "hil_set_digital_directions", |c| {
        let n = c.limits().2;
        if ins.iter().chain(outs).any(|&k| k >= n) {
            return -QERR_INVALID_DIGITAL_OUTPUT_CHANNEL;
        }
        for &k in ins {
            c.digital_out &= !(1 << k);
        }
        for &k in outs {
            c.digital_out |= 1 << k;
            c.events.push(format!("output line {k}"));
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_set_encoder_counts(
    card: TCard,
    ch: *const u32,
    n: u32,
    buf: *const i32,
) -> TError {
    let (ch, v) = unsafe { (slice(ch, n), slice(buf, n)) };
    with(card, "hil_set_encoder_counts", |c| {
        if ch.iter().any(|&k| k >= c.limits().0) {
            return -QERR_INVALID_ENCODER_INPUT_CHANNEL;
        }
        for (&k, &x) in ch.iter().zip(v) {
            let now = c.plant.counts();
            for (j, n) in now.iter().enumerate() {
                if c.enc[j] == k {
                    c.plant.counts_at_rest[j] += i64::from(x) - n;
                }
            }
            c.events.push(format!("set counts {k} {x}"));
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_set_encoder_quadrature_mode(
    card: TCard,
    ch: *const u32,
    n: u32,
    m: *const c_int,
) -> TError {
    let (ch, m) = unsafe { (slice(ch, n), slice(m, n)) };
    with(card, "hil_set_encoder_quadrature_mode", |c| {
        if ch.iter().any(|&k| k >= c.limits().0) {
            return -QERR_INVALID_ENCODER_INPUT_CHANNEL;
        }
        for (&k, &x) in ch.iter().zip(m) {
            c.quadrature[k as usize] = x;
            c.events.push(format!("quadrature {k} {x}"));
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_set_analog_expiration_state(
    card: TCard,
    ch: *const c_uint,
    n: c_uint,
    v: *const f64,
) -> TError {
    let (ch, v) = unsafe { (slice(ch, n), slice(v, n)) };
    with(card, "hil_watchdog_set_analog_expiration_state", |c| {
        if ch.iter().any(|&k| k >= c.limits().1) {
            return -QERR_INVALID_ANALOG_OUTPUT_CHANNEL;
        }
        for (&k, &x) in ch.iter().zip(v) {
            c.wd_analog.push((k, x));
            c.events.push(format!("watchdog analog {k} {x}"));
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_set_digital_expiration_state(
    card: TCard,
    ch: *const c_uint,
    n: c_uint,
    s: *const c_int,
) -> TError {
    let (ch, s) = unsafe { (slice(ch, n), slice(s, n)) };
    with(card, "hil_watchdog_set_digital_expiration_state", |c| {
        if ch.iter().any(|&k| k >= c.limits().2) {
            return -QERR_INVALID_DIGITAL_OUTPUT_CHANNEL;
        }
        for (&k, &x) in ch.iter().zip(s) {
            c.wd_digital.push((k, x));
            c.events.push(format!("watchdog digital {k} {x}"));
        }
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_start(card: TCard, timeout: f64) -> TError {
    with(card, "hil_watchdog_start", |c| {
        c.wd_armed = true;
        c.wd_timeout = timeout;
        c.wd_since_reload = 0.0;
        c.events.push(format!("watchdog start {timeout}"));
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_reload(card: TCard) -> TError {
    with(card, "hil_watchdog_reload", |c| {
        if c.wd_expired {
            return 0;
        }
        c.wd_since_reload = 0.0;
        c.wd_reloads += 1;
        1
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_stop(card: TCard) -> TError {
    with(card, "hil_watchdog_stop", |c| {
        c.wd_armed = false;
        c.events.push("watchdog stop".into());
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_watchdog_clear(card: TCard) -> TError {
    with(card, "hil_watchdog_clear", |c| {
        c.wd_expired = false;
        c.events.push("watchdog clear".into());
        0
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn msg_get_error_messageA(
    _locale: *const c_char,
    code: TError,
    buf: *mut c_char,
    len: usize,
) -> TError {
    let text = match -code {
        QERR_TIMED_OUT => "The operation timed out.",
        QERR_INVALID_STATE => {
            "The watchdog has expired; outputs are held in their expiration states."
        }
        QERR_INVALID_CARD_HANDLE => "An invalid card handle was passed as an argument.",
        QERR_BOARD_NOT_FOUND => "The specified board was not found.",
        QERR_BOARD_IN_USE => "The board is already in use by another process.",
        QERR_INVALID_ENCODER_INPUT_CHANNEL => "An invalid encoder input channel was specified.",
        QERR_INVALID_ANALOG_OUTPUT_CHANNEL => "An invalid analog output channel was specified.",
        QERR_INVALID_DIGITAL_OUTPUT_CHANNEL => "An invalid digital output channel was specified.",
        QERR_CONFLICTING_DIGITAL_DIRECTIONS => "A digital line is not configured as an output.",
        QERR_UNRECOGNIZED_BOARD_TYPE => "The board type is not recognized.",
        _ => "Unknown error (stand-in HIL library).",
    };
    unsafe { copy_out(text, buf, len) };
    0
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn hil_get_integer_property(
    card: TCard,
    props: *const c_int,
    n: u32,
    buf: *mut c_int,
) -> TError {
    let props = unsafe { slice(props, n) };
    with(card, "hil_get_integer_property", |c| {
        let (e, a, d) = c.reported.unwrap_or_else(|| c.limits());
        for (i, &p) in props.iter().enumerate() {
            let v = match p {
                17 => e,
                20 => a,
                22 => d,
                _ => return -QERR_NOT_SUPPORTED,
            };
            unsafe { *buf.add(i) = v as c_int };
        }
        0
    })
}

// ---- inspection and injection (stand-in only) ----

/// Makes the card report these channel counts (encoders, analog outputs, digital outputs).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_report_channels(
    id: *const c_char,
    encoders: u32,
    analog: u32,
    digital: u32,
) {
    lock(&named(id)).reported = Some((encoders, analog, digital));
}

fn named(id: *const c_char) -> Arc<Mutex<Card>> {
    CARDS.get(&unsafe { c_str(id) })
}

/// Sets the card type the card `id` pretends to be (default `q8_usb`).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_set_card_type(id: *const c_char, card_type: *const c_char) {
    lock(&named(id)).card_type = unsafe { c_str(card_type) };
}

/// Wires the rig: encoder channels of joints 1 and 2, the amplifier's analog output and its
/// enable line.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_wire(
    id: *const c_char,
    enc1: u32,
    enc2: u32,
    analog: u32,
    enable_line: u32,
    active_high: c_int,
) {
    let s = named(id);
    let mut c = lock(&s);
    c.enc = [enc1, enc2];
    c.analog_ch = analog;
    c.enable = (enable_line, active_high != 0);
}

/// Sets the true plant state.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_set_state(
    id: *const c_char,
    phi1: f64,
    dphi1: f64,
    phi2: f64,
    dphi2: f64,
) {
    let s = named(id);
    let mut c = lock(&s);
    c.plant.x = [phi1, dphi1, phi2, dphi2].into();
}

/// Reads the true plant state into `x[4]`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_state(id: *const c_char, x: *mut f64) {
    let s = named(id);
    let c = lock(&s);
    for i in 0..4 {
        unsafe { *x.add(i) = c.plant.x[i] };
    }
}

/// Sets the counts of the encoders with the arm at rest, and the counts per revolution.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_set_encoders(
    id: *const c_char,
    rest1: i64,
    rest2: i64,
    counts_per_rev: f64,
) {
    let s = named(id);
    let mut c = lock(&s);
    c.plant.counts_at_rest = [rest1, rest2];
    c.plant.counts_per_rev = counts_per_rev;
}

/// Makes the next `times` calls of `function` fail with `code` (negative times: all).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_inject_error(
    id: *const c_char,
    function: *const c_char,
    code: c_int,
    times: i64,
) {
    let f = unsafe { c_str(function) };
    lock(&named(id)).inj.set(&f, code, times);
}

/// The volts on analog output `ch`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_analog(id: *const c_char, ch: u32) -> f64 {
    lock(&named(id)).analog[ch as usize % 8]
}

/// The level of digital line `line`: 0 or 1, or −1 if it is not an output.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_digital(id: *const c_char, line: u32) -> c_int {
    let s = named(id);
    let c = lock(&s);
    if c.digital_out >> line & 1 == 0 {
        -1
    } else {
        (c.digital >> line & 1) as c_int
    }
}

/// The watchdog: armed, timeout (s), reloads, expired.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_watchdog(
    id: *const c_char,
    armed: *mut c_int,
    timeout: *mut f64,
    reloads: *mut u64,
    expired: *mut c_int,
) {
    let s = named(id);
    let c = lock(&s);
    unsafe {
        *armed = c_int::from(c.wd_armed);
        *timeout = c.wd_timeout;
        *reloads = c.wd_reloads;
        *expired = c_int::from(c.wd_expired);
    }
}

/// How often the card was opened, and whether it is open now (bit 31).
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_open_count(id: *const c_char) -> u32 {
    let s = named(id);
    let c = lock(&s);
    c.open_count | (u32::from(c.is_open) << 31)
}

/// The number of analog and digital output writes so far.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_output_writes(id: *const c_char) -> u32 {
    lock(&named(id)).output_writes
}

/// The event log, one event a line; returns its full length.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn standin_hil_events(
    id: *const c_char,
    buf: *mut c_char,
    len: usize,
) -> usize {
    let text = lock(&named(id)).events.join("\n");
    unsafe { copy_out(&text, buf, len) }
}
