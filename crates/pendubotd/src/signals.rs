//! Signals. SIGTERM, SIGINT, SIGHUP and SIGQUIT all ask for the safe stop: the handler only
//! stores the signal number in an atomic, which the loop reads every period (so the stop takes
//! effect within one period: zero torque, amplifier off, the log finished) and the supervising
//! thread reads to send STOPPING=1. SIGUSR1 and SIGUSR2 are ignored, so a stray `kill -USR1`
//! cannot kill the daemon without its zero-torque path; SIGPIPE is ignored (the Rust runtime
//! already does), so a closed stdout or stderr is a write error, not a death.
//!
//! [`install`] is the first thing `main` does, before tracing or argument parsing, so there is
//! no window in which a signal takes its default action. `SA_RESTART` keeps other threads'
//! system calls going; the loop's absolute sleep retries `EINTR` itself.

use std::sync::atomic::{AtomicI32, Ordering};

use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};

static RECEIVED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Async-signal-safe: one atomic store.
    RECEIVED.store(sig, Ordering::SeqCst);
}

/// The signals that give the safe stop.
pub const STOP_SIGNALS: [Signal; 4] = [
    Signal::SIGTERM,
    Signal::SIGINT,
    Signal::SIGHUP,
    Signal::SIGQUIT,
];

/// The signals that are ignored.
pub const IGNORED_SIGNALS: [Signal; 3] = [Signal::SIGUSR1, Signal::SIGUSR2, Signal::SIGPIPE];

/// Installs the stop handler for [`STOP_SIGNALS`] and ignores [`IGNORED_SIGNALS`]. Idempotent.
pub fn install() -> nix::Result<()> {
    let action = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::SA_RESTART,
        SigSet::empty(),
    );
    for sig in STOP_SIGNALS {
        // SAFETY: the handler only performs an atomic store, which is async-signal-safe.
        unsafe { sigaction(sig, &action) }?;
    }
    let ignore = SigAction::new(SigHandler::SigIgn, SaFlags::empty(), SigSet::empty());
    for sig in IGNORED_SIGNALS {
        // SAFETY: ignoring a signal installs no code.
        unsafe { sigaction(sig, &ignore) }?;
    }
    Ok(())
}

/// The last stop signal received (0 if none).
#[inline]
pub fn received() -> i32 {
    RECEIVED.load(Ordering::Relaxed)
}
