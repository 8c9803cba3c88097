//! The daemon's real-time loop body and the run around it.
//!
//! Each cycle of the `pendubot_rt::Runner` ([`LoopCore::cycle`]):
//!
//! 1. if a timing window closed, push a `TimingSnapshot` (with the sink's drop counter);
//! 2. if a stop was asked for (signal) or the `--duration` is reached: zero torque, amplifier off,
//!    stop — so a SIGTERM takes effect within one period;
//! 3. one period of the one control path, `pendubot_runner::ControlLoop::period_elapsed`
//!    (read, the law — hybrid or excitation —, the optional `SafetyMonitor`, which trips before
//!    the command is written, write, heartbeat; any fault zeroes the output first), with the
//!    planner's latest plan when the planner runs, after which the estimate goes to the planner;
//! 4. push the period's `StateSample`, and a `ModeChange` on a jump
//!    (`pendubot_runner::log_records`, as `pendubot sim` logs them);
//! 5. publish the heartbeat, mode and counters in [`Shared`] atomics for the notifier thread.
//!
//! [`run`] arms the board's pre-armed zero ([`pendubot_daq::EmergencyZero`]) on the loop thread
//! and wraps the runner in `catch_unwind`. A panic anywhere in the loop, even inside a board
//! call, first fires that zero from the daemon's panic hook ([`install_panic_hook`]): no lock,
//! no allocation, no formatting comes before it. Only then does the hook note where the panic
//! happened (in a thread-local, no lock; it prints nothing for the loop thread), and after the
//! unwinding `run` safe-stops the board (zero, amplifier off) again through the board itself
//! before the panic is turned into a fault; the message and location are logged once the
//! output is safe. On every exit
//! path the board is safe-stopped, a final partial timing window and a `/log` line saying why
//! the loop stopped are pushed, and the sink is returned to be dropped (which lets the writer
//! finish the file).
//!
//! Real-time contract: after [`LoopCore::new`], a cycle does not allocate, lock, log through
//! `tracing` or make a system call other than the board's and the clock sleep; the
//! `LogSink::push` into the wait-free ring makes none (the counting-allocator test, and
//! `scripts/syscalls.sh` for the system calls). Faults allocate their message once.

use std::cell::RefCell;
use std::ops::ControlFlow;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU64, Ordering};

use pendubot_control::Law;
use pendubot_daq::{Board, EmergencyZero};
use pendubot_log::{Level, LogEvent, LogSink, Record, RingSink, Stats, TimingSnapshot};
use pendubot_planner::handoff::LoopSide;
use pendubot_rt::{Clock, Cycle, Runner, StopReason, TimingTotals, TimingWindow};
use pendubot_runner::{ControlLoop, LoopFault};

/// Counters the loop publishes for the non-real-time threads (notifier, status), all updated
/// with relaxed atomic stores: no locks between the loop and its observers.
#[derive(Debug, Default)]
pub struct Shared {
    /// Set by the signal handler (or a test) to ask the loop to stop.
    pub stop: AtomicBool,
    /// Control periods completed: the heartbeat the watchdog follows.
    pub heartbeat: AtomicU64,
    /// The supervisor's mode, `q` in the low byte (as i8) and `p` in the next.
    pub mode: AtomicI32,
    /// Overruns so far (updated each closed timing window).
    pub overruns: AtomicU64,
    /// Deadlines skipped so far (updated each closed timing window).
    pub skipped: AtomicU64,
    /// Set when the loop has returned.
    pub finished: AtomicBool,
}

impl Shared {
    /// A new set of counters, shared.
    pub fn new() -> Arc<Shared> {
        Arc::new(Shared::default())
    }

    /// The mode `(q, p)` last published.
    pub fn mode(&self) -> (i8, u8) {
        let v = self.mode.load(Ordering::Relaxed);
        ((v & 0xff) as u8 as i8, ((v >> 8) & 0xff) as u8)
    }

    fn set_mode(&self, q: i8, p: u8) {
        self.mode
            .store(i32::from(q as u8) | (i32::from(p) << 8), Ordering::Relaxed);
    }
}

/// Why the loop stopped.
#[derive(Debug, Clone, PartialEq)]
pub enum Stop {
    /// SIGTERM/SIGINT (or [`Shared::stop`] set otherwise).
    Signal,
    /// `--duration` reached.
    Duration,
    /// A fault; the output is zero and the amplifier off.
    Fault(Fault),
}

impl Stop {
    /// Whether this stop is a clean one (exit 0).
    pub fn is_clean(&self) -> bool {
        matches!(self, Stop::Signal | Stop::Duration)
    }
}

/// Why a control period failed; the output is already zero and the amplifier off.
#[derive(Debug, Clone, PartialEq)]
pub enum PeriodFault {
    /// The board failed.
    Board(String),
    /// The estimate became non-finite.
    Estimate,
}

impl std::fmt::Display for PeriodFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PeriodFault::Board(m) => write!(f, "board error: {m}"),
            PeriodFault::Estimate => f.write_str("the state estimate is not finite"),
        }
    }
}

/// A fault that stopped the loop.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The control period failed (board error or non-finite estimate).
    Period(PeriodFault),
    /// The safety monitor tripped.
    Safety(String),
    /// Too many consecutive overruns.
    Overruns {
        /// Overruns in a row.
        count: u32,
    },
    /// A gap of more than `rt.max_gap_ms` between two periods (the process was stopped, the
    /// machine froze): control does not resume on a stale estimate.
    Stall {
        /// The gap, ns.
        gap_ns: u64,
    },
    /// The clock failed.
    Clock(String),
    /// The loop panicked.
    Panic(String),
}

impl<E: std::error::Error> From<LoopFault<E>> for Fault {
    /// The control path's fault as the daemon reports it (the message is built here, once,
    /// after the output is already zero).
    fn from(f: LoopFault<E>) -> Fault {
        match f {
            LoopFault::Board(e) => Fault::Period(PeriodFault::Board(e.to_string())),
            LoopFault::Estimate => Fault::Period(PeriodFault::Estimate),
            LoopFault::Safety(f) => Fault::Safety(f.to_string()),
        }
    }
}

impl Fault {
    /// The fixed `/log` message of this fault.
    pub fn log_message(&self) -> &'static str {
        match self {
            Fault::Period(PeriodFault::Board(_)) => "fault: board error; output zeroed",
            Fault::Period(PeriodFault::Estimate) => "fault: non-finite estimate; output zeroed",
            Fault::Safety(_) => "fault: safety monitor tripped; output zeroed",
            Fault::Overruns { .. } => "fault: too many consecutive overruns; output zeroed",
            Fault::Stall { .. } => {
                "fault: stall, a gap between periods above rt.max_gap_ms; output zeroed"
            }
            Fault::Clock(_) => "fault: clock failed; output zeroed",
            Fault::Panic(_) => "fault: the loop panicked; output zeroed",
        }
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Period(p) => write!(f, "{p}"),
            Fault::Safety(m) => write!(f, "safety monitor tripped: {m}"),
            Fault::Overruns { count } => {
                write!(
                    f,
                    "{count} consecutive overruns (rt.max_consecutive_overruns)"
                )
            }
            Fault::Stall { gap_ns } => write!(
                f,
                "stall: {:.1} ms between two periods (rt.max_gap_ms)",
                *gap_ns as f64 * 1e-6
            ),
            Fault::Clock(m) => write!(f, "clock failed: {m}"),
            Fault::Panic(m) => write!(f, "the control loop panicked: {m}"),
        }
    }
}

/// The `/log` message of the final line, followed by the number of control periods run.
pub const STOPPED_MESSAGE: &str = "loop stopped; control periods run:";

/// The loop body's state: the control path (board, law, safety monitor), the planner's
/// hand-off, the sink and the counters.
pub struct LoopCore<B: Board, L: Law, S: LogSink = RingSink> {
    /// The one control path: board, law and the optional safety monitor.
    pub ctrl: ControlLoop<B, L>,
    /// The loop's end of the planner's hand-off (issue 14), when the planner runs.
    pub planner: Option<LoopSide>,
    /// Where records go.
    pub sink: S,
    /// Counters for the notifier.
    pub shared: Arc<Shared>,
    ts: f64,
    period_ns: u64,
    window_ns: u64,
    end_index: Option<u64>,
    drops: Option<Arc<AtomicU64>>,
    periods: u64,
    overruns: u64,
    skipped: u64,
    /// The deadline index of the last period run.
    last_index: Option<u64>,
}

impl<B: Board, L: Law, S: LogSink> LoopCore<B, L, S> {
    /// A loop body for period `period_ns`, stopping after `duration_s` if given. `drops` is the
    /// sink's shared drop counter, reported in every timing snapshot.
    pub fn new(
        ctrl: ControlLoop<B, L>,
        sink: S,
        shared: Arc<Shared>,
        period_ns: u64,
        duration_s: Option<f64>,
        drops: Option<Arc<AtomicU64>>,
    ) -> Self {
        let period_ns = period_ns.max(1);
        let ts = period_ns as f64 * 1e-9;
        let end_index = duration_s.map(|d| (d.max(0.0) / ts).round() as u64);
        let mode = ctrl.law.mode();
        shared.set_mode(mode.q.value(), mode.p);
        Self {
            ctrl,
            planner: None,
            sink,
            shared,
            ts,
            period_ns,
            window_ns: 1_000_000_000,
            end_index,
            drops,
            periods: 0,
            overruns: 0,
            skipped: 0,
            last_index: None,
        }
    }

    /// With the loop's end of a planner thread's hand-off: each period reads the latest plan
    /// and publishes the estimate, both wait-free. Only a law with a hybrid controller
    /// (`Law::hybrid`) publishes.
    pub fn with_planner(mut self, side: LoopSide) -> Self {
        self.planner = Some(side);
        self
    }

    /// Control periods run so far (one state sample each).
    pub fn periods(&self) -> u64 {
        self.periods
    }

    fn drops(&self) -> u64 {
        self.drops.as_ref().map_or(0, |d| d.load(Ordering::Relaxed))
    }

    fn push(&mut self, r: Record) {
        // A full queue is counted by the sink; the loop never waits for the logger.
        let _ = self.sink.push(&r);
    }

    fn push_window(&mut self, w: &TimingWindow, end_t: f64) {
        let stats = |s: &pendubot_rt::Stats| Stats {
            min: s.min,
            p50: s.p50,
            p99: s.p99,
            max: s.max,
        };
        let snap = TimingSnapshot {
            t: end_t,
            cycles: w.cycles,
            overruns: w.overruns,
            skipped: w.skipped,
            drops: self.drops(),
            latency_ns: stats(&w.latency),
            compute_ns: stats(&w.compute),
        };
        self.overruns += w.overruns;
        self.skipped += w.skipped;
        self.shared.overruns.store(self.overruns, Ordering::Relaxed);
        self.shared.skipped.store(self.skipped, Ordering::Relaxed);
        self.push(Record::Timing(snap));
        if w.overruns > 0 {
            self.log_event(
                end_t,
                Level::Warn,
                "deadlines missed in the last timing window; overruns:",
                w.overruns as f64,
            );
        }
    }

    /// Pushes a `/log` line (`message` then `value` unless NaN).
    pub fn log_event(&mut self, t: f64, level: Level, message: &'static str, value: f64) {
        self.push(Record::Log(LogEvent {
            t,
            level,
            message,
            value,
        }));
    }

    fn safe_stop(&mut self) {
        let _ = self.ctrl.board.safe_stop();
    }

    /// One cycle of the loop (see the module docs).
    #[inline]
    pub fn cycle(&mut self, c: &Cycle) -> ControlFlow<Stop> {
        let t = c.index as f64 * self.ts;
        if let Some(w) = c.window {
            // t0 is the first deadline; the window ends window_ns after its start.
            let t0 = c
                .deadline_ns
                .saturating_sub(c.index.saturating_mul(self.period_ns));
            let end_ns = w.start_ns.saturating_add(self.window_ns).saturating_sub(t0);
            self.push_window(&w, end_ns as f64 * 1e-9);
        }
        if self.shared.stop.load(Ordering::Relaxed) || crate::signals::received() != 0 {
            self.safe_stop();
            return ControlFlow::Break(Stop::Signal);
        }
        if self.end_index.is_some_and(|end| c.index >= end) {
            self.safe_stop();
            return ControlFlow::Break(Stop::Duration);
        }
        // The periods since the last one: 1, or n after n − 1 skipped deadlines (the first
        // period counts as one).
        let elapsed = self.last_index.map_or(1, |last| {
            c.index.saturating_sub(last).clamp(1, u64::from(u32::MAX)) as u32
        });
        self.last_index = Some(c.index);
        let plan = self.planner.as_mut().and_then(LoopSide::plan);
        let period = match self.ctrl.period_elapsed(elapsed, plan) {
            Ok(p) => p,
            Err(f) => return ControlFlow::Break(Stop::Fault(f.into())),
        };
        if let (Some(side), Some(h)) = (self.planner.as_mut(), self.ctrl.law.hybrid()) {
            side.publish(h);
        }
        self.periods += 1;
        let (state, mode) = pendubot_runner::log_records(t, &period);
        self.push(Record::State(state));
        if let Some(m) = mode {
            self.push(Record::Mode(m));
        }
        let mode = period.out.mode;
        self.shared.set_mode(mode.q.value(), mode.p);
        self.shared.heartbeat.store(self.periods, Ordering::Relaxed);
        ControlFlow::Continue(())
    }
}

/// What [`run`] hands back.
#[derive(Debug)]
pub struct RunResult {
    /// Why the loop stopped.
    pub stop: Stop,
    /// Control periods run (state samples pushed).
    pub periods: u64,
    /// Timing of the whole run.
    pub totals: TimingTotals,
}

/// The name of the loop thread (the panic hook recognizes it by name).
pub const RT_THREAD: &str = "pendubot-rt";

thread_local! {
    /// The zero the panic hook fires first, armed by [`run`] on the loop thread.
    static ARMED_ZERO: RefCell<Option<EmergencyZero>> = const { RefCell::new(None) };
    /// Where the loop thread panicked, noted by the hook after the zero, read by [`run`].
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

fn arm(zero: Option<EmergencyZero>) {
    ARMED_ZERO.with(|a| *a.borrow_mut() = zero);
    PANIC_AT.with(|p| *p.borrow_mut() = None);
}

fn disarm() {
    // Taken out first, dropped after the borrow ends.
    let zero = ARMED_ZERO.with(|a| a.borrow_mut().take());
    drop(zero);
}

/// Installs a panic hook that, on a thread with an armed zero (the loop thread inside
/// [`run`]), first writes zero torque through it and only then notes where the panic
/// happened, printing nothing; every other thread keeps the default behaviour.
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

fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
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

/// Runs `core` on `runner` until it stops (see the module docs); the board is safe-stopped on
/// every exit path, the last partial timing window and the reason are logged.
pub fn run<C: Clock, B: Board, L: Law, S: LogSink>(
    runner: &mut Runner<C>,
    core: &mut LoopCore<B, L, S>,
) -> RunResult {
    // Armed before the first period, on this thread: the hook fires it on a panic.
    arm(core.ctrl.board.emergency_zero());
    let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| runner.run(|c| core.cycle(c))));
    // Whatever happened, the output is zero and the amplifier off before anything else.
    core.safe_stop();
    disarm();
    let stop = match outcome {
        Ok(out) => match out.reason {
            StopReason::Body(s) => s,
            StopReason::ConsecutiveOverruns { count, .. } => Stop::Fault(Fault::Overruns { count }),
            StopReason::Stall { gap_ns, .. } => Stop::Fault(Fault::Stall { gap_ns }),
            StopReason::Clock(e) => Stop::Fault(Fault::Clock(e.to_string())),
        },
        Err(payload) => Stop::Fault(Fault::Panic(panic_message(payload.as_ref()))),
    };
    let totals = runner.totals();
    let start = totals.window.start_ns;
    let now = runner.clock().now_ns().unwrap_or(start);
    let end_t = now.saturating_sub(start) as f64 * 1e-9;
    let last = runner.take_window(now);
    if last.cycles > 0 {
        core.push_window(&last, end_t);
    }
    match &stop {
        Stop::Fault(f @ Fault::Stall { gap_ns }) => {
            core.log_event(end_t, Level::Error, f.log_message(), *gap_ns as f64 * 1e-6)
        }
        Stop::Fault(f) => core.log_event(end_t, Level::Error, f.log_message(), f64::NAN),
        Stop::Signal => core.log_event(end_t, Level::Info, "stop requested by signal", f64::NAN),
        Stop::Duration => core.log_event(end_t, Level::Info, "--duration reached", f64::NAN),
    }
    let periods = core.periods;
    core.log_event(end_t, Level::Info, STOPPED_MESSAGE, periods as f64);
    core.shared.finished.store(true, Ordering::Release);
    RunResult {
        stop,
        periods,
        totals,
    }
}
