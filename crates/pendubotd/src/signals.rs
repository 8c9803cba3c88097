//! Signals. SIGTERM, SIGINT, SIGHUP and SIGQUIT all ask for the safe stop: the handler only
//! stores the signal number in an atomic, which the loop reads every period (so the stop takes
//! effect within one period: zero torque, amplifier off, the log finished) and the supervising
//! thread reads to send STOPPING=1. SIGUSR1 and SIGUSR2 are ignored, so a stray `kill -USR1`
//! cannot kill the daemon without its zero-torque path; SIGPIPE is ignored (the Rust runtime
//! already does), so a closed stdout or stderr is a write error, not a death; SIGXFSZ is
//! ignored, so a file size limit (`LimitFSIZE=`) makes a log write fail (`EFBIG`, the log
//! failure path of `log.on_failure`) instead of killing the daemon.
//!
//! From the first instruction of the program: [`block`] runs from `.preinit_array` (see
//! `main.rs`), which the dynamic loader calls as soon as it has relocated the program, before
//! the shared libraries' constructors, Rust's runtime start-up and `main`. It blocks every signal
//! named here, so one sent from then on stays pending instead of taking its default action.
//! [`install`], the first thing `main` does, installs the handlers and only then unblocks them:
//! a pending stop signal is delivered to the handler at that moment and the daemon stops as if
//! it had come later (before the board is opened: exit 0, nothing started, no log); a pending
//! ignored signal is discarded. Threads inherit the mask of the thread that starts them, and
//! none is started before [`install`].
//!
//! What no program can cover is the time before its first instruction: the kernel's `execve`
//! and the dynamic loader's mapping and relocation (90–520 µs of loader time on the
//! development VM), plus however long the new process waits for a CPU (docs/deployment.md). A
//! signal in that window takes its default action; only a parent that starts the daemon with
//! the signals blocked (the mask survives `execve`) closes it.
//!
//! `SA_RESTART` keeps other threads' system calls going; the loop's absolute sleep retries
//! `EINTR` itself.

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
pub const IGNORED_SIGNALS: [Signal; 4] = [
    Signal::SIGUSR1,
    Signal::SIGUSR2,
    Signal::SIGPIPE,
    Signal::SIGXFSZ,
];

/// [`STOP_SIGNALS`] and [`IGNORED_SIGNALS`].
fn handled() -> SigSet {
    let mut set = SigSet::empty();
    for sig in STOP_SIGNALS.into_iter().chain(IGNORED_SIGNALS) {
        set.add(sig);
    }
    set
}

/// Blocks [`STOP_SIGNALS`] and [`IGNORED_SIGNALS`] in the calling thread until [`install`]
/// unblocks them. The program's first code (`main.rs`'s pre-main constructor): it only
/// fills a signal set on the stack and makes one system call.
pub fn block() {
    // Nothing to report to before `main`; `install` checks the mask again.
    let _ = handled().thread_block();
}

/// Installs the stop handler for [`STOP_SIGNALS`], ignores [`IGNORED_SIGNALS`], then unblocks
/// both (a stop signal pending since [`block`] is handled now). Idempotent; call it from the
/// main thread before any other thread is started.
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
    handled().thread_unblock()
}

/// The last stop signal received (0 if none).
#[inline]
pub fn received() -> i32 {
    RECEIVED.load(Ordering::Relaxed)
}

/// The name of signal number `sig` (`"SIGTERM"`), or its number.
pub fn name(sig: i32) -> String {
    Signal::try_from(sig).map_or_else(|_| format!("signal {sig}"), |s| s.as_str().to_string())
}

/// Gives [`STOP_SIGNALS`] and [`IGNORED_SIGNALS`] back their default action and forgets a stop
/// signal received: what a process that ran the daemon inside itself ([`crate::embedded`])
/// does afterwards, so that Ctrl-C ends it again.
pub fn restore_defaults() -> nix::Result<()> {
    let default = SigAction::new(SigHandler::SigDfl, SaFlags::empty(), SigSet::empty());
    for sig in STOP_SIGNALS.into_iter().chain(IGNORED_SIGNALS) {
        // SIGPIPE stays ignored, as the Rust runtime leaves it.
        if sig != Signal::SIGPIPE {
            // SAFETY: the default action installs no code.
            unsafe { sigaction(sig, &default) }?;
        }
    }
    RECEIVED.store(0, Ordering::SeqCst);
    Ok(())
}
