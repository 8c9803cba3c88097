//! SIGTERM and SIGINT: the handler only stores the signal number in an atomic, which the loop
//! reads every period (so the stop takes effect within one period) and the supervising thread
//! reads to send STOPPING=1. `SA_RESTART` keeps other threads' system calls going; the loop's
//! absolute sleep retries `EINTR` itself.

use std::sync::atomic::{AtomicI32, Ordering};

use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};

static RECEIVED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Async-signal-safe: one atomic store.
    RECEIVED.store(sig, Ordering::SeqCst);
}

/// Installs the handler for SIGTERM and SIGINT.
pub fn install() -> nix::Result<()> {
    let action = SigAction::new(
        SigHandler::Handler(on_signal),
        SaFlags::SA_RESTART,
        SigSet::empty(),
    );
    for sig in [Signal::SIGTERM, Signal::SIGINT] {
        // SAFETY: the handler only performs an atomic store, which is async-signal-safe.
        unsafe { sigaction(sig, &action) }?;
    }
    Ok(())
}

/// The last stop signal received (0 if none).
#[inline]
pub fn received() -> i32 {
    RECEIVED.load(Ordering::Relaxed)
}
