//! Shared parts of the stand-in vendor libraries (`pendubot-standin-hil`,
//! `pendubot-standin-comedi`): a simulated pendubot plant stepped on each encoder read, a
//! registry of per-device state keyed by the device's name (so parallel tests that use
//! different names never see each other), error injection and an event log.
//!
//! Only for tests and bench checks without hardware; never linked into the daemon.

use nalgebra::Vector2;
use pendubot_model::{State, TS_PAPER, Theta, integrate};
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::ffi::{CStr, c_char};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

/// The simulated rig: the plant, its encoders and its motor.
#[derive(Debug, Clone)]
pub struct Plant {
    /// The true plant parameters.
    pub theta: Theta,
    /// The true state, model convention.
    pub x: State,
    /// The time step taken on each encoder read, s.
    pub dt: f64,
    /// Encoder counts per revolution (4× quadrature), both joints.
    pub counts_per_rev: f64,
    /// The signed count of each encoder with the arm at rest (`A_r`).
    pub counts_at_rest: [i64; 2],
    /// Motor torque per amplifier input volt, N·m/V.
    pub nm_per_volt: f64,
}

impl Default for Plant {
    fn default() -> Plant {
        Plant {
            theta: Theta::PAPER,
            x: State::new(PI, 0.0, 0.0, 0.0),
            dt: TS_PAPER,
            counts_per_rev: 4096.0,
            counts_at_rest: [0, 0],
            nm_per_volt: 1.0,
        }
    }
}

impl Plant {
    /// The signed (unwrapped) encoder counts of the current state.
    pub fn counts(&self) -> [i64; 2] {
        let c1 = ((self.x[0] - PI) / TAU * self.counts_per_rev).round() as i64;
        let c2 = (self.x[2] / TAU * self.counts_per_rev).round() as i64;
        [self.counts_at_rest[0] + c1, self.counts_at_rest[1] + c2]
    }

    /// Steps the plant by `dt` with `volts` at the amplifier (0 when disabled).
    pub fn step(&mut self, volts: f64) {
        let u = volts * self.nm_per_volt;
        self.x = integrate(&self.theta, &self.x, u, Vector2::zeros(), self.dt, 1);
    }
}

/// Errors to inject: function name → (code, remaining count; negative = forever, calls to
/// let pass first).
#[derive(Debug, Default, Clone)]
pub struct Injections(HashMap<String, (i32, i64, u64)>);

impl Injections {
    /// Makes the next `times` calls of `function` fail with `code` (`times < 0`: all of them;
    /// `times == 0` clears).
    pub fn set(&mut self, function: &str, code: i32, times: i64) {
        if times == 0 {
            self.0.remove(function);
        } else {
            self.0.insert(function.to_string(), (code, times, 0));
        }
    }

    /// Lets the next `after` calls of `function` pass, then makes every later one fail with
    /// `code`.
    pub fn set_after(&mut self, function: &str, code: i32, after: u64) {
        self.0.insert(function.to_string(), (code, -1, after));
    }

    /// The code to fail `function` with now, if any (and counts the use).
    pub fn take(&mut self, function: &str) -> Option<i32> {
        let e = self.0.get_mut(function)?;
        if e.2 > 0 {
            e.2 -= 1;
            return None;
        }
        let code = e.0;
        if e.1 > 0 {
            e.1 -= 1;
            if e.1 == 0 {
                self.0.remove(function);
            }
        }
        Some(code)
    }
}

/// The environment variable naming a directory where a stand-in writes each device's event
/// log when the device is closed (`<dir>/<name>.events`, the name's `/` as `_`): how a test
/// that runs a whole binary (the daemon) on a stand-in sees what the binary did to the board.
pub const TRACE_DIR_ENV: &str = "PENDUBOT_STANDIN_TRACE_DIR";

/// The environment variable of a fault injected at open into a whole binary's stand-in:
/// `FUNCTION:CODE:AFTER`, every call of `FUNCTION` after the first `AFTER` fails with `CODE`.
pub const FAIL_ENV: &str = "PENDUBOT_STANDIN_FAIL";

/// The environment variable that wires a whole binary's stand-in with its amplifier enable
/// line active low (`1`); the default is active high.
pub const ACTIVE_LOW_ENV: &str = "PENDUBOT_STANDIN_ENABLE_ACTIVE_LOW";

/// Whether [`ACTIVE_LOW_ENV`] asks for an active-low enable line.
pub fn env_enable_active_low() -> bool {
    std::env::var(ACTIVE_LOW_ENV).is_ok_and(|v| v == "1")
}

/// The fault of [`FAIL_ENV`], if set and well formed.
pub fn env_fault() -> Option<(String, i32, u64)> {
    let v = std::env::var(FAIL_ENV).ok()?;
    let mut it = v.splitn(3, ':');
    let f = it.next()?.to_string();
    let code = it.next()?.parse().ok()?;
    let after = it.next()?.parse().ok()?;
    Some((f, code, after))
}

/// Writes `events` and the `final` lines to the trace directory of [`TRACE_DIR_ENV`], if set.
pub fn write_trace(name: &str, events: &[String], last: &[String]) {
    let Some(dir) = std::env::var_os(TRACE_DIR_ENV) else {
        return;
    };
    let file = std::path::Path::new(&dir).join(format!("{}.events", name.replace('/', "_")));
    let mut text = events.join("\n");
    for l in last {
        text.push('\n');
        text.push_str(l);
    }
    text.push('\n');
    let _ = std::fs::write(file, text);
}

/// A process-wide registry of per-device state `T`, keyed by name.
pub struct Registry<T>(OnceLock<Mutex<HashMap<String, Arc<Mutex<T>>>>>);

impl<T: Default> Registry<T> {
    /// An empty registry (for a `static`).
    pub const fn new() -> Registry<T> {
        Registry(OnceLock::new())
    }

    /// The state of `name`, created with `T::default()` on first use.
    pub fn get(&self, name: &str) -> Arc<Mutex<T>> {
        let map = self.0.get_or_init(|| Mutex::new(HashMap::new()));
        let mut map = lock(map);
        map.entry(name.to_string()).or_default().clone()
    }
}

impl<T: Default> Default for Registry<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Locks, ignoring poisoning (a panicking test must not break the others).
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// The string behind a C pointer (empty for NULL).
///
/// # Safety
///
/// `p` is NULL or a valid NUL-terminated string.
pub unsafe fn c_str(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: by the caller.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

/// Copies `text` into a C buffer of `len` bytes, NUL-terminated and truncated; returns the
/// length of `text`.
///
/// # Safety
///
/// `buf` is NULL or valid for `len` bytes.
pub unsafe fn copy_out(text: &str, buf: *mut c_char, len: usize) -> usize {
    if !buf.is_null() && len > 0 {
        let n = text.len().min(len - 1);
        // SAFETY: by the caller; `n + 1 <= len`.
        unsafe {
            std::ptr::copy_nonoverlapping(text.as_ptr().cast::<c_char>(), buf, n);
            *buf.add(n) = 0;
        }
    }
    text.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_plant_at_rest_reads_its_rest_counts_and_stays() {
        let mut p = Plant {
            counts_at_rest: [100, -5],
            ..Plant::default()
        };
        assert_eq!(p.counts(), [100, -5]);
        for _ in 0..100 {
            p.step(0.0);
        }
        assert_eq!(p.counts(), [100, -5]);
        p.step(5.0);
        assert!(p.x[1] > 0.0, "a positive torque accelerates φ1 positively");
    }

    #[test]
    fn injections_count_down() {
        let mut i = Injections::default();
        i.set("f", -5, 2);
        assert_eq!(i.take("f"), Some(-5));
        assert_eq!(i.take("f"), Some(-5));
        assert_eq!(i.take("f"), None);
        i.set("g", -1, -1);
        for _ in 0..5 {
            assert_eq!(i.take("g"), Some(-1));
        }
    }
}
