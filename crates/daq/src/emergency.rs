//! The pre-armed zero-torque path of a panic hook.
//!
//! A panic in the loop can happen anywhere, also while the board is borrowed (inside a read,
//! inside the controller), so the hook cannot call [`Board::safe_stop`](crate::Board::safe_stop).
//! Before the loop starts, the loop thread asks its board for an [`EmergencyZero`]
//! ([`Board::emergency_zero`](crate::Board::emergency_zero)): a closure that already holds
//! everything the write needs (the library's function pointers, the card handle, the channel,
//! the 0 V code), so firing it takes no lock, allocates nothing and formats nothing. The hook
//! fires it first, before it even looks at the panic.
//!
//! Contract: fire it only on the thread that owns the board (the handle is neither `Send` nor
//! `Sync`), and only while the board lives; once the board has been dropped, firing does
//! nothing (the board clears a shared flag in its `Drop`, on that same thread).

use std::fmt;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// A pre-armed way to write zero torque and disable the amplifier; see the module docs.
pub struct EmergencyZero {
    zero: Box<dyn Fn()>,
}

impl EmergencyZero {
    /// Wraps `zero`, which must not lock, allocate or panic.
    pub fn new(zero: impl Fn() + 'static) -> Self {
        Self {
            zero: Box::new(zero),
        }
    }

    /// Writes zero (and disables the amplifier where the board has an enable line).
    #[inline]
    pub fn fire(&self) {
        (self.zero)();
    }
}

impl fmt::Debug for EmergencyZero {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("EmergencyZero")
    }
}

/// Whether the board behind an [`EmergencyZero`] still lives: set while it does, cleared by the
/// board's `Drop`. A clone of a board starts without one (it is a new board, not armed).
#[derive(Debug, Default)]
pub struct Liveness(Option<Arc<AtomicBool>>);

impl Liveness {
    /// A fresh flag for a new handle (replacing any older one, whose handles then do nothing).
    pub fn arm(&mut self) -> Arc<AtomicBool> {
        if let Some(old) = self.0.take() {
            old.store(false, Ordering::Release);
        }
        let f = Arc::new(AtomicBool::new(true));
        self.0 = Some(Arc::clone(&f));
        f
    }

    /// The board is going away: every handle becomes a no-op.
    pub fn disarm(&mut self) {
        if let Some(f) = self.0.take() {
            f.store(false, Ordering::Release);
        }
    }
}

impl Clone for Liveness {
    fn clone(&self) -> Self {
        Self(None)
    }
}

/// The simulated board's emergency flag: set by the handle, read by the board at its next call.
#[derive(Debug, Default)]
pub(crate) struct SimLatch(Option<Arc<AtomicBool>>);

impl SimLatch {
    /// A fresh flag for a new handle.
    pub(crate) fn arm(&mut self) -> Arc<AtomicBool> {
        let f = Arc::new(AtomicBool::new(false));
        self.0 = Some(Arc::clone(&f));
        f
    }

    /// Whether the handle has fired (one relaxed load; the board then zeroes itself).
    #[inline]
    pub(crate) fn fired(&self) -> bool {
        self.0.as_ref().is_some_and(|f| f.load(Ordering::Relaxed))
    }

    /// Clears a fired flag once the board has zeroed itself.
    pub(crate) fn reset(&self) {
        if let Some(f) = &self.0 {
            f.store(false, Ordering::Relaxed);
        }
    }
}

impl Clone for SimLatch {
    fn clone(&self) -> Self {
        Self(None)
    }
}
