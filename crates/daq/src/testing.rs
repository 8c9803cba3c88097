//! [`ExpectBoard`]: a board double that is told, in order, every call the code under test must
//! make, and fails loudly on anything else (in the manner of embedded-hal-mock).
//!
//! * The first call that is not the next expected one panics, naming the call made, the call
//!   expected and its place in the list.
//! * [`ExpectBoard::done`] panics if an expected call was not made; dropping the board without
//!   calling `done` panics too (unless the thread is already panicking, or the board has
//!   already failed), so a test cannot forget to check.
//!
//! Behind the `testing` feature, for the tests of the crates that drive a [`Board`]:
//! `pendubot-daq = { workspace = true, features = ["testing"] }` under `[dev-dependencies]`.
#![allow(
    clippy::panic,
    reason = "a test double reports a wrong call by panicking, as assert! does"
)]

use crate::{Angles, Board, BoardError, ErrorKind};
use std::collections::VecDeque;
use std::fmt;

/// A scripted failure of the double, with the kind the code under test sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExpectError(pub ErrorKind);

impl ExpectError {
    /// A scripted [`ErrorKind::Fault`].
    pub const FAULT: ExpectError = ExpectError(ErrorKind::Fault);
}

impl fmt::Display for ExpectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "scripted board failure ({:?})", self.0)
    }
}

impl std::error::Error for ExpectError {}

impl BoardError for ExpectError {
    fn kind(&self) -> ErrorKind {
        self.0
    }
}

/// One expected call and what the double answers to it.
#[derive(Debug, Clone, PartialEq)]
pub enum Expect {
    /// `read_angles()`, answered with these angles or this error.
    Read(Result<Angles, ExpectError>),
    /// `write_torque(τ)`: `Some(v)`, τ must be exactly `v` (zero on a stop); `None`, any finite
    /// τ. Answered with the result.
    Write(Option<f64>, Result<(), ExpectError>),
    /// `set_amplifier(enabled)` with exactly this `enabled`; answered `Ok`.
    Amplifier(bool),
    /// `heartbeat()`, answered with the result.
    Heartbeat(Result<(), ExpectError>),
    /// `activate()` (the board lifecycle: after the first good read), answered with the result.
    Activate(Result<(), ExpectError>),
    /// `deactivate()` (zero, then amplifier off, on every way out), answered with the result.
    Deactivate(Result<(), ExpectError>),
}

impl Expect {
    /// A healthy read of `angles`.
    pub fn read(angles: Angles) -> Expect {
        Expect::Read(Ok(angles))
    }

    /// A successful write of any finite torque.
    pub fn write_any() -> Expect {
        Expect::Write(None, Ok(()))
    }

    /// A successful write of exactly `tau_nm`.
    pub fn write(tau_nm: f64) -> Expect {
        Expect::Write(Some(tau_nm), Ok(()))
    }

    /// A successful heartbeat.
    pub fn heartbeat() -> Expect {
        Expect::Heartbeat(Ok(()))
    }
}

/// A call as the double saw it, for the failure message.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Made {
    Read,
    Write(f64),
    Amplifier(bool),
    Heartbeat,
    Activate,
    Deactivate,
}

/// The expectation board: see the [module documentation](self).
#[derive(Debug)]
pub struct ExpectBoard {
    calls: VecDeque<Expect>,
    /// How many calls were made (the index of the next one).
    made: usize,
    torque_limit_nm: f64,
    checked: bool,
    failed: bool,
}

impl ExpectBoard {
    /// A board that expects exactly `calls`, in order, with a torque limit of 10 N·m.
    pub fn new(calls: impl IntoIterator<Item = Expect>) -> ExpectBoard {
        ExpectBoard {
            calls: calls.into_iter().collect(),
            made: 0,
            torque_limit_nm: 10.0,
            checked: false,
            failed: false,
        }
    }

    /// The same board reporting `nm` as its torque limit.
    pub fn with_torque_limit(mut self, nm: f64) -> ExpectBoard {
        self.torque_limit_nm = nm;
        self
    }

    /// Appends more expected calls.
    pub fn expect(&mut self, calls: impl IntoIterator<Item = Expect>) {
        self.calls.extend(calls);
    }

    /// The expected calls not made yet.
    pub fn remaining(&self) -> usize {
        self.calls.len()
    }

    /// Checks that every expected call was made. Panics, listing them, if some were not.
    pub fn done(&mut self) {
        self.checked = true;
        if !self.calls.is_empty() {
            self.failed = true;
            panic!(
                "ExpectBoard: {} expected call(s) not made after {} call(s): {:?}",
                self.calls.len(),
                self.made,
                self.calls
            );
        }
    }

    /// `activate()`: checks it against the list.
    fn record_activate(&mut self) -> Result<(), ExpectError> {
        match self.next(Made::Activate) {
            Expect::Activate(r) => r,
            other => self.wrong(Made::Activate, &other),
        }
    }

    /// `deactivate()`: checks it against the list.
    fn record_deactivate(&mut self) -> Result<(), ExpectError> {
        match self.next(Made::Deactivate) {
            Expect::Deactivate(r) => r,
            other => self.wrong(Made::Deactivate, &other),
        }
    }

    /// The next expected call; panics when none is left.
    fn next(&mut self, made: Made) -> Expect {
        let i = self.made;
        self.made += 1;
        match self.calls.pop_front() {
            Some(c) => c,
            None => {
                self.failed = true;
                panic!("ExpectBoard: call {i} was {made:?}, but no more calls were expected")
            }
        }
    }

    fn wrong(&mut self, made: Made, expected: &Expect) -> ! {
        self.failed = true;
        panic!(
            "ExpectBoard: call {} was {made:?}, but {expected:?} was expected",
            self.made - 1
        )
    }
}

impl Drop for ExpectBoard {
    fn drop(&mut self) {
        if !self.checked && !self.failed && !std::thread::panicking() {
            panic!(
                "ExpectBoard dropped without done() ({} call(s) made, {} expected call(s) left: \
                 {:?})",
                self.made,
                self.calls.len(),
                self.calls
            );
        }
    }
}

impl Board for ExpectBoard {
    type Error = ExpectError;

    fn read_angles(&mut self) -> Result<Angles, ExpectError> {
        match self.next(Made::Read) {
            Expect::Read(r) => r,
            other => self.wrong(Made::Read, &other),
        }
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), ExpectError> {
        let made = Made::Write(tau_nm);
        match self.next(made) {
            Expect::Write(want, r) => {
                let ok = match want {
                    // Bit for bit (a stop writes exactly 0.0; -0.0 == 0.0 is accepted).
                    Some(v) => tau_nm == v,
                    None => tau_nm.is_finite(),
                };
                if !ok {
                    self.wrong(made, &Expect::Write(want, r));
                }
                r
            }
            other => self.wrong(made, &other),
        }
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), ExpectError> {
        let made = Made::Amplifier(enabled);
        match self.next(made) {
            Expect::Amplifier(want) if want == enabled => Ok(()),
            other => self.wrong(made, &other),
        }
    }

    fn torque_limit_nm(&self) -> f64 {
        self.torque_limit_nm
    }

    fn heartbeat(&mut self) -> Result<(), ExpectError> {
        match self.next(Made::Heartbeat) {
            Expect::Heartbeat(r) => r,
            other => self.wrong(Made::Heartbeat, &other),
        }
    }

    fn activate(&mut self) -> Result<(), ExpectError> {
        self.record_activate()
    }

    fn deactivate(&mut self) -> Result<(), ExpectError> {
        self.record_deactivate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::panic::{AssertUnwindSafe, catch_unwind};

    const AT: Angles = Angles {
        phi1: 1.0,
        phi2: 2.0,
    };

    fn panic_text(f: impl FnOnce()) -> String {
        let e = catch_unwind(AssertUnwindSafe(f)).expect_err("expected a panic");
        e.downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    }

    #[test]
    fn the_expected_calls_in_order_pass_and_answer_as_scripted() {
        let mut b = ExpectBoard::new([
            Expect::Activate(Ok(())),
            Expect::read(AT),
            Expect::write_any(),
            Expect::heartbeat(),
            Expect::Read(Err(ExpectError::FAULT)),
            Expect::write(0.0),
            Expect::Amplifier(false),
            Expect::Deactivate(Err(ExpectError(ErrorKind::Timeout))),
        ])
        .with_torque_limit(1.5);
        assert_eq!(b.torque_limit_nm(), 1.5);
        b.record_activate().unwrap();
        assert_eq!(b.read_angles().unwrap(), AT);
        b.write_torque(0.7).unwrap();
        b.heartbeat().unwrap();
        assert_eq!(b.read_angles().unwrap_err().kind(), ErrorKind::Fault);
        b.safe_stop().unwrap();
        assert_eq!(
            b.record_deactivate().unwrap_err().kind(),
            ErrorKind::Timeout
        );
        assert_eq!(b.remaining(), 0);
        b.done();
    }

    #[test]
    fn the_first_unexpected_call_fails_naming_it_and_what_was_expected() {
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([Expect::read(AT), Expect::heartbeat()]);
            let _ = b.read_angles();
            let _ = b.write_torque(1.0);
        });
        assert!(
            text.contains("call 1 was Write(1.0)") && text.contains("Heartbeat"),
            "{text}"
        );
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([Expect::write(0.0)]);
            let _ = b.write_torque(0.5);
        });
        assert!(text.contains("Write(0.5)"), "{text}");
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([Expect::write_any()]);
            let _ = b.write_torque(f64::NAN);
        });
        assert!(text.contains("Write(NaN)"), "{text}");
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([Expect::Amplifier(true)]);
            let _ = b.set_amplifier(false);
        });
        assert!(text.contains("Amplifier(false)"), "{text}");
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([]);
            let _ = b.record_activate();
        });
        assert!(text.contains("no more calls were expected"), "{text}");
    }

    #[test]
    fn a_call_left_unmade_fails_done_and_a_forgotten_done_fails_the_drop() {
        let text = panic_text(|| ExpectBoard::new([Expect::heartbeat()]).done());
        assert!(text.contains("1 expected call(s) not made"), "{text}");
        let text = panic_text(|| drop(ExpectBoard::new([Expect::heartbeat()])));
        assert!(text.contains("dropped without done()"), "{text}");
        // Even with nothing left to make: the test must say it checked.
        let text = panic_text(|| drop(ExpectBoard::new([])));
        assert!(text.contains("dropped without done()"), "{text}");
    }

    #[test]
    fn a_board_that_already_failed_does_not_panic_again_on_drop() {
        // Dropped while unwinding from its own failure: one panic, not an abort.
        let text = panic_text(|| {
            let mut b = ExpectBoard::new([Expect::heartbeat()]);
            let _ = b.read_angles();
        });
        assert!(text.contains("call 0 was Read"), "{text}");
        // Caught, then dropped normally: the failure was reported once already.
        let mut b = ExpectBoard::new([Expect::heartbeat()]);
        let _ = catch_unwind(AssertUnwindSafe(|| b.read_angles()));
        drop(b);
    }
}
