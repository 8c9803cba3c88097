//! Clocks for the periodic runner: monotonic time in ns and absolute sleeps.
//!
//! [`MonotonicClock`] reads `CLOCK_MONOTONIC` and sleeps with `clock_nanosleep(TIMER_ABSTIME)`,
//! retrying on `EINTR` so a signal never shortens a period. [`VirtualClock`] never sleeps: its
//! time jumps to the deadline plus an injected wake-up latency, and code under test "spends"
//! compute time with [`VirtualClock::advance`]. Both are used through the same [`Clock`] trait by
//! the same runner code.
//!
//! Real-time contract: `now_ns` and `sleep_until` do not allocate (the virtual clock's latency
//! closure must not either, if the caller wants an allocation-free loop).

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use nix::errno::Errno;
use nix::sys::time::TimeSpec;
use nix::time::{ClockId, ClockNanosleepFlags, clock_gettime, clock_nanosleep};

/// A clock failed (the system call returned an error other than `EINTR`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockError {
    /// Which call failed.
    pub call: &'static str,
    /// The errno it returned.
    pub errno: Errno,
}

impl fmt::Display for ClockError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} failed: {} ({:?})",
            self.call,
            self.errno.desc(),
            self.errno
        )
    }
}

impl std::error::Error for ClockError {}

/// A monotonic clock that can sleep until an absolute time.
///
/// # For implementers
///
/// * `now_ns` never goes backwards.
/// * `sleep_until` returns at or after `deadline_ns` (immediately if it has passed); a spurious
///   early return is retried inside, never passed to the caller.
pub trait Clock {
    /// The current time, ns.
    fn now_ns(&self) -> Result<u64, ClockError>;

    /// Blocks until the clock reads at least `deadline_ns`.
    fn sleep_until(&self, deadline_ns: u64) -> Result<(), ClockError>;
}

/// `CLOCK_MONOTONIC` with absolute `clock_nanosleep`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

const NS_PER_S: u64 = 1_000_000_000;

fn timespec_to_ns(ts: &TimeSpec) -> u64 {
    // CLOCK_MONOTONIC is never negative.
    (ts.tv_sec() as u64)
        .saturating_mul(NS_PER_S)
        .saturating_add(ts.tv_nsec() as u64)
}

fn ns_to_timespec(ns: u64) -> TimeSpec {
    let secs = (ns / NS_PER_S).min(i64::MAX as u64) as libc::time_t;
    let nanos = (ns % NS_PER_S) as libc::c_long;
    TimeSpec::new(secs, nanos)
}

impl Clock for MonotonicClock {
    fn now_ns(&self) -> Result<u64, ClockError> {
        clock_gettime(ClockId::CLOCK_MONOTONIC)
            .map(|ts| timespec_to_ns(&ts))
            .map_err(|errno| ClockError {
                call: "clock_gettime(CLOCK_MONOTONIC)",
                errno,
            })
    }

    fn sleep_until(&self, deadline_ns: u64) -> Result<(), ClockError> {
        let request = ns_to_timespec(deadline_ns);
        loop {
            // With TIMER_ABSTIME an interrupted sleep is simply repeated with the same request.
            match clock_nanosleep(
                ClockId::CLOCK_MONOTONIC,
                ClockNanosleepFlags::TIMER_ABSTIME,
                &request,
            ) {
                Ok(_) => return Ok(()),
                Err(Errno::EINTR) => continue,
                Err(errno) => {
                    return Err(ClockError {
                        call: "clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)",
                        errno,
                    });
                }
            }
        }
    }
}

/// The wake-up latency model of a [`VirtualClock`]: called with the sleep's ordinal (0, 1, …)
/// and the deadline, returns how many ns after the deadline the sleeper wakes.
pub type LatencyFn = Box<dyn FnMut(u64, u64) -> u64 + Send>;

struct VirtualInner {
    now_ns: AtomicU64,
    sleeps: AtomicU64,
    wake_latency: Mutex<Option<LatencyFn>>,
}

/// A clock whose time moves only when told to: deterministic, and it never really sleeps.
///
/// * [`sleep_until`](Clock::sleep_until) jumps to `max(now, deadline) + latency`, where the
///   latency comes from the closure given to [`with_wake_latency`](Self::with_wake_latency)
///   (zero by default).
/// * [`advance`](Self::advance) moves time forward by a given amount; the loop body (or a
///   simulated board) calls it to model compute time, e.g. to force an overrun.
///
/// Clones share the same time, so a test keeps a clone to advance the clock from inside the
/// loop body while the runner owns the other.
#[derive(Clone)]
pub struct VirtualClock {
    inner: Arc<VirtualInner>,
}

impl fmt::Debug for VirtualClock {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("VirtualClock")
            .field("now_ns", &self.inner.now_ns.load(Ordering::Relaxed))
            .field("sleeps", &self.inner.sleeps.load(Ordering::Relaxed))
            .finish()
    }
}

impl VirtualClock {
    /// A virtual clock reading `start_ns`, with zero wake-up latency.
    pub fn new(start_ns: u64) -> Self {
        Self {
            inner: Arc::new(VirtualInner {
                now_ns: AtomicU64::new(start_ns),
                sleeps: AtomicU64::new(0),
                wake_latency: Mutex::new(None),
            }),
        }
    }

    /// Sets the wake-up latency model: `f(sleep_ordinal, deadline_ns) -> latency_ns`.
    pub fn with_wake_latency(self, f: impl FnMut(u64, u64) -> u64 + Send + 'static) -> Self {
        self.set_wake_latency(f);
        self
    }

    /// Replaces the wake-up latency model (see [`with_wake_latency`](Self::with_wake_latency)).
    pub fn set_wake_latency(&self, f: impl FnMut(u64, u64) -> u64 + Send + 'static) {
        let mut guard = self
            .inner
            .wake_latency
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        *guard = Some(Box::new(f));
    }

    /// Moves time forward by `ns` (models time spent computing).
    pub fn advance(&self, ns: u64) {
        self.inner.now_ns.fetch_add(ns, Ordering::SeqCst);
    }

    /// The current time, ns (infallible form of [`Clock::now_ns`]).
    pub fn now(&self) -> u64 {
        self.inner.now_ns.load(Ordering::SeqCst)
    }

    /// How many times `sleep_until` was called.
    pub fn sleeps(&self) -> u64 {
        self.inner.sleeps.load(Ordering::SeqCst)
    }
}

impl Clock for VirtualClock {
    fn now_ns(&self) -> Result<u64, ClockError> {
        Ok(self.now())
    }

    fn sleep_until(&self, deadline_ns: u64) -> Result<(), ClockError> {
        let ordinal = self.inner.sleeps.fetch_add(1, Ordering::SeqCst);
        let latency = {
            let mut guard = self
                .inner
                .wake_latency
                .lock()
                .unwrap_or_else(|poisoned| poisoned.into_inner());
            match guard.as_mut() {
                Some(f) => f(ordinal, deadline_ns),
                None => 0,
            }
        };
        let woke = self.now().max(deadline_ns).saturating_add(latency);
        self.inner.now_ns.store(woke, Ordering::SeqCst);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn virtual_clock_jumps_to_deadline_plus_latency() {
        let clock = VirtualClock::new(100).with_wake_latency(|k, _| 10 * (k + 1));
        clock.sleep_until(1_000).unwrap();
        assert_eq!(clock.now(), 1_010);
        clock.advance(5);
        assert_eq!(clock.now_ns().unwrap(), 1_015);
        // A deadline in the past does not move time backwards.
        clock.sleep_until(500).unwrap();
        assert_eq!(clock.now(), 1_035);
        assert_eq!(clock.sleeps(), 2);
    }

    #[test]
    fn virtual_clock_clones_share_time() {
        let a = VirtualClock::new(0);
        let b = a.clone();
        b.advance(42);
        assert_eq!(a.now(), 42);
    }

    #[test]
    fn monotonic_clock_sleeps_until_a_past_deadline_immediately_and_never_goes_back() {
        let clock = MonotonicClock;
        let t0 = clock.now_ns().unwrap();
        clock.sleep_until(t0.saturating_sub(1_000_000)).unwrap();
        clock.sleep_until(t0 + 200_000).unwrap();
        let t1 = clock.now_ns().unwrap();
        assert!(
            t1 >= t0 + 200_000,
            "woke at {t1}, before the deadline {}",
            t0 + 200_000
        );
    }

    static HANDLED: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);

    extern "C" fn count_signal(_: libc::c_int) {
        HANDLED.fetch_add(1, Ordering::SeqCst);
    }

    #[test]
    fn monotonic_sleep_is_not_cut_short_by_signals() {
        use nix::sys::signal::{SaFlags, SigAction, SigHandler, SigSet, Signal, sigaction};
        use std::sync::atomic::AtomicBool;
        // No SA_RESTART: each signal makes clock_nanosleep return EINTR.
        let action = SigAction::new(
            SigHandler::Handler(count_signal),
            SaFlags::empty(),
            SigSet::empty(),
        );
        // SAFETY: the handler only touches an atomic, which is async-signal-safe.
        unsafe { sigaction(Signal::SIGUSR1, &action) }.unwrap();
        let done = Arc::new(AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let sleeper = {
            let done = Arc::clone(&done);
            std::thread::spawn(move || {
                // SAFETY: pthread_self has no preconditions.
                tx.send(unsafe { libc::pthread_self() }).unwrap();
                let clock = MonotonicClock;
                // On a loaded machine the signalling thread may not run within one sleep (the
                // kind of race of issue 13, row 19): sleep again until a signal came during a
                // sleep, up to 50 times.
                let mut attempt = 0;
                loop {
                    let deadline = clock.now_ns().unwrap() + 100_000_000;
                    let r = clock.sleep_until(deadline);
                    let woke = clock.now_ns().unwrap();
                    attempt += 1;
                    if r.is_err()
                        || woke < deadline
                        || HANDLED.load(Ordering::SeqCst) > 0
                        || attempt == 50
                    {
                        done.store(true, Ordering::SeqCst);
                        break (r, deadline, woke);
                    }
                }
            })
        };
        let thread = rx.recv().unwrap();
        while !done.load(Ordering::SeqCst) {
            // SAFETY: the thread is alive until `done` is set (it is joined below).
            unsafe { libc::pthread_kill(thread, libc::SIGUSR1) };
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let (r, deadline, woke) = sleeper.join().unwrap();
        assert_eq!(r, Ok(()));
        assert!(
            HANDLED.load(Ordering::SeqCst) > 0,
            "no signal was delivered"
        );
        assert!(
            woke >= deadline,
            "woke at {woke}, before the deadline {deadline}"
        );
    }

    #[test]
    fn timespec_conversion_round_trips() {
        let ns = 12 * NS_PER_S + 345_678_901;
        assert_eq!(timespec_to_ns(&ns_to_timespec(ns)), ns);
    }
}
