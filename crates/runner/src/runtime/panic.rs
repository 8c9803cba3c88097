//! A panic in the loop drives the output to zero before anything else: the runtime arms the
//! board's pre-armed zero ([`pendubot_daq::EmergencyZero`]) on the loop's thread before the
//! first period, and the process's panic hook ([`install_panic_hook`], installed by the
//! daemon) fires it first — no lock, no allocation, no formatting comes before it. Only then
//! does the hook note where the panic happened (in a thread-local; it prints nothing for the
//! loop thread). After the unwinding the runtime deactivates the board again through the
//! board itself and turns the panic into a fault.

use pendubot_daq::EmergencyZero;
use std::cell::RefCell;

/// The name of the daemon's loop thread (the panic hook recognizes it by name).
pub const RT_THREAD: &str = "pendubot-rt";

thread_local! {
    /// The zero the panic hook fires first, armed by the runtime on the loop thread.
    static ARMED_ZERO: RefCell<Option<EmergencyZero>> = const { RefCell::new(None) };
    /// Where the loop thread panicked, noted by the hook after the zero.
    static PANIC_AT: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Fires this thread's armed zero, if any; true if there was one. No lock (a thread-local
/// `RefCell`, not borrowed at the time: only [`arm`] and [`disarm`] borrow it, outside a
/// cycle), no allocation.
fn fire_armed_zero() -> bool {
    ARMED_ZERO
        .try_with(|a| match a.try_borrow() {
            Ok(z) => z.as_ref().map(EmergencyZero::fire).is_some(),
            Err(_) => false,
        })
        .unwrap_or(false)
}

/// Arms `zero` on this thread (before the first period).
pub(crate) fn arm(zero: Option<EmergencyZero>) {
    ARMED_ZERO.with(|a| *a.borrow_mut() = zero);
    PANIC_AT.with(|p| *p.borrow_mut() = None);
}

/// Disarms this thread's zero (after the last period).
pub(crate) fn disarm() {
    // Taken out first, dropped after the borrow ends.
    let zero = ARMED_ZERO.with(|a| a.borrow_mut().take());
    drop(zero);
}

/// Installs a panic hook that, on a thread with an armed zero (a runtime's loop thread),
/// first writes zero torque through it and only then notes where the panic happened,
/// printing nothing; every other thread keeps the default behaviour.
pub fn install_panic_hook() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        // Nothing comes before this: the output goes to zero first.
        let armed = fire_armed_zero();
        if armed || std::thread::current().name() == Some(RT_THREAD) {
            if let Some(l) = info.location() {
                let at = format!("{}:{}", l.file(), l.line());
                let _ = PANIC_AT.try_with(|p| {
                    if let Ok(mut p) = p.try_borrow_mut() {
                        *p = Some(at);
                    }
                });
            }
        } else {
            default(info);
        }
    }));
}

/// The panic's message, with where it happened if the hook noted it.
pub(crate) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    let msg = if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_string()
    };
    let at = PANIC_AT
        .try_with(|p| p.try_borrow_mut().ok().and_then(|mut p| p.take()))
        .ok()
        .flatten();
    match at {
        Some(at) => format!("{msg} (at {at})"),
        None => msg,
    }
}
