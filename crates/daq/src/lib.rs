//! The boundary between the control loop and the hardware: the [`Board`] trait, its shared error
//! kinds, and the simulated board ([`sim::SimBoard`]).
//!
//! The loop only ever sees joint angles in the model's convention (see `pendubot-model`: φ1
//! from upright, φ2 relative to link 1, rad) and writes a motor torque in N·m. Everything
//! board-specific — counts, volts, offsets, signs, wrap-around of counters, watchdogs — lives
//! behind the trait, so the same control path runs on the simulator and on a rig.
//!
//! Backends are chosen once at start-up and used through generics (no `dyn` in the loop).
//!
//! The hardware backends are crates of their own, `pendubot-quanser` (`QuanserBoard`) and
//! `pendubot-comedi` (`ComediBoard`); they load their vendor C libraries at run time (so nothing
//! links against an SDK) and share what is here: their configuration ([`config`], parsed into a
//! [`config::BoardSpec`] by the configuration's `load()`), the counts/volts arithmetic
//! ([`calibration`]), the fault latch ([`latch`]), the library loader ([`dynlib`]) and the one
//! error type, [`DaqError`] (the simulated board's too). The per-period safety monitor is in
//! `pendubot_control::safety`, the `board check` / `board calibrate-zero` tools in the CLI.
//! With the `testing` feature, [`testing::ExpectBoard`] is an expectation-list board double for
//! the tests of the code that drives a board.
//! Wiring and calibration for users: `docs/hardware.md`.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod calibration;
pub mod config;
pub mod dynlib;
pub mod emergency;
pub mod error;
pub mod latch;
mod pulse_arg;
pub mod sim;
mod sim_pid;
#[cfg(any(test, feature = "testing"))]
pub mod testing;

pub use emergency::EmergencyZero;
pub use error::{ConfigError, DaqError};
pub use pulse_arg::PulseParseError;

/// What went wrong, in terms the loop can act on without knowing the backend.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ErrorKind {
    /// The board did not answer in time.
    Timeout,
    /// The board or its library went away.
    Disconnected,
    /// A channel, value or range is outside what the board supports.
    OutOfRange,
    /// The board or the amplifier reported a fault (or a safety check tripped).
    Fault,
    /// The board could not be opened or configured as asked.
    Config,
    /// Anything else.
    Other,
}

/// An error of a board backend: it has a [`kind`](BoardError::kind) and a readable message.
pub trait BoardError: std::error::Error + Send + Sync + 'static {
    /// The shared kind of this error.
    fn kind(&self) -> ErrorKind;
}

/// Boards that can say how they are wired (for `pendubot board check`).
pub trait Describe {
    /// A few lines: the card, and which channel each joint, the motor and the enable line use.
    fn describe(&self) -> String {
        "no wiring description for this board".to_string()
    }
}

/// Measured joint angles in the model's convention, rad.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Angles {
    /// φ1: link 1 from upright, counter-clockwise positive.
    pub phi1: f64,
    /// φ2: link 2 relative to link 1.
    pub phi2: f64,
}

impl From<Angles> for [f64; 2] {
    /// `[φ1, φ2]`.
    fn from(a: Angles) -> [f64; 2] {
        [a.phi1, a.phi2]
    }
}

/// A DAQ board wired to a pendubot.
///
/// # Lifecycle
///
/// In the manner of ros2_control's configure / activate / deactivate:
///
/// 1. **open** (the backend's constructor): configured, output at zero, amplifier **off**,
///    no watchdog running;
/// 2. [`activate`](Board::activate), called by the runtime once, after the first good
///    [`read_angles`](Board::read_angles): the amplifier is enabled and the watchdog armed;
/// 3. periods: the loop calls, once per period and in this order,
///    [`read_angles`](Board::read_angles), [`write_torque`](Board::write_torque),
///    [`heartbeat`](Board::heartbeat);
/// 4. [`deactivate`](Board::deactivate), on every way out (stop, fault, panic): zero, then the
///    amplifier off (and the watchdog stopped); the board may be activated again.
///
/// # For backend authors
///
/// * `write_torque` saturates at [`torque_limit_nm`](Board::torque_limit_nm) before converting to
///   the board's unit, and the output is latched before it returns.
/// * A non-finite torque is written as zero and reported as an [`ErrorKind::OutOfRange`] error.
/// * Dropping a board writes zero to the output and disables the amplifier.
/// * `read_angles` returns angles already scaled, signed and offset into the model convention;
///   they need not be wrapped.
pub trait Board {
    /// The backend's error type.
    type Error: BoardError;

    /// Reads both joint angles.
    fn read_angles(&mut self) -> Result<Angles, Self::Error>;

    /// Commands the motor torque in N·m (saturated at the torque limit).
    fn write_torque(&mut self, tau_nm: f64) -> Result<(), Self::Error>;

    /// Enables or disables the motor amplifier.
    fn set_amplifier(&mut self, enabled: bool) -> Result<(), Self::Error>;

    /// The saturation applied by [`write_torque`](Board::write_torque), N·m.
    fn torque_limit_nm(&self) -> f64;

    /// Called once per period after the write: reloads a hardware watchdog where there is one.
    fn heartbeat(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }

    /// The board goes live (after the first good read): the amplifier is enabled and, where
    /// there is one, the hardware watchdog armed. Provided: the amplifier on.
    fn activate(&mut self) -> Result<(), Self::Error> {
        self.set_amplifier(true)
    }

    /// The board goes safe: zero torque, then the amplifier off (and a hardware watchdog
    /// stopped), trying all even if one fails; returns the first error. Provided:
    /// [`safe_stop`](Board::safe_stop).
    fn deactivate(&mut self) -> Result<(), Self::Error> {
        self.safe_stop()
    }

    /// Commands zero torque. Provided; backends rarely need to override it.
    fn zero(&mut self) -> Result<(), Self::Error> {
        self.write_torque(0.0)
    }

    /// Drives the output to zero and disables the amplifier, trying both even if the first
    /// fails; returns the first error.
    fn safe_stop(&mut self) -> Result<(), Self::Error> {
        let z = self.zero();
        let a = self.set_amplifier(false);
        z.and(a)
    }

    /// A pre-armed zero-torque path for a panic hook ([`emergency`]): called once before the
    /// loop starts, on the loop's thread. `None` where the backend has none (the hook then
    /// relies on the safe stop after unwinding). Every backend of this crate has one.
    fn emergency_zero(&mut self) -> Option<EmergencyZero> {
        None
    }

    /// A perturbation of the velocities of the controller's estimate for the period of the
    /// last read, rad/s: the simulated board's velocity noise (the benchmark's noise on the
    /// measured velocities), which the loop hands to the law after the observer. `None` (the
    /// default, every hardware backend): nothing to add.
    fn velocity_perturbation(&self) -> Option<[f64; 2]> {
        None
    }
}

/// A board borrowed: every call goes to the board itself, the provided methods included (a
/// tool that keeps its board, e.g. the wiring check, runs the one control path on `&mut B`).
impl<B: Board + ?Sized> Board for &mut B {
    type Error = B::Error;

    fn read_angles(&mut self) -> Result<Angles, Self::Error> {
        (**self).read_angles()
    }

    fn write_torque(&mut self, tau_nm: f64) -> Result<(), Self::Error> {
        (**self).write_torque(tau_nm)
    }

    fn set_amplifier(&mut self, enabled: bool) -> Result<(), Self::Error> {
        (**self).set_amplifier(enabled)
    }

    fn torque_limit_nm(&self) -> f64 {
        (**self).torque_limit_nm()
    }

    fn heartbeat(&mut self) -> Result<(), Self::Error> {
        (**self).heartbeat()
    }

    fn activate(&mut self) -> Result<(), Self::Error> {
        (**self).activate()
    }

    fn deactivate(&mut self) -> Result<(), Self::Error> {
        (**self).deactivate()
    }

    fn zero(&mut self) -> Result<(), Self::Error> {
        (**self).zero()
    }

    fn safe_stop(&mut self) -> Result<(), Self::Error> {
        (**self).safe_stop()
    }

    fn emergency_zero(&mut self) -> Option<EmergencyZero> {
        (**self).emergency_zero()
    }
}

pub use pendubot_model::saturate;
