//! The one runtime: [`Runtime`] owns the whole loop around the control path — the board's
//! lifecycle, skipped periods, timing windows, stop requests, faults, the plan hand-off, the
//! log records, the start and the end — for the daemon (real clock, the planner thread),
//! `pendubot sim` (virtual clock, or the real one with `--realtime`), the excitation run, the
//! design trials and every bench. Only the clock (`pendubot_rt::Runner<C>`), the board, the
//! law, the log sink and the plan source differ, never this code.
//!
//! Each cycle of the runner ([`Runtime::cycle`]):
//!
//! With an [`Operator`] (the daemon, issue 21) the commands of its mailbox are applied after
//! step 2, at the period boundary, and a disarmed or faulted daemon runs the observer alone
//! in step 4 (`ControlLoop::observe_elapsed`: zero torque, the amplifier off); a safety trip
//! or a non-finite estimate latches `faulted` instead of ending the loop ([`operator`]).
//!
//! 1. if a timing window closed, push a `TimingSnapshot` (with the sink's drop counter);
//! 2. if a stop was asked for or the duration is reached: the board deactivated (zero, then
//!    the amplifier off), stop — a stop takes effect within one period;
//! 3. if the plan source lost its planner (the thread died), a `/log` line and a count; the
//!    source gives no plans from then on and the supervisor keeps to the paper's path;
//! 4. one period of the control path, `ControlLoop::period_elapsed` (read; on the first good
//!    read the board is activated; the law; the safety monitor, before the write; write;
//!    heartbeat; any fault deactivates the board first), with the plan source's latest plan;
//!    the estimate then goes to the plan source;
//! 5. the period's `StateSample` and, on a jump, its `ModeChange` to the sink;
//! 6. the heartbeat, mode and counters to [`Shared`] atomics for the observers (notifier,
//!    status), and the period to the caller's observer.
//!
//! [`Runtime::run`] arms the board's emergency zero on the loop's thread
//! ([`panic`]) and runs the runner under `catch_unwind`. On every exit path the board is
//! deactivated, a final partial timing window and a `/log` line saying why the loop stopped
//! are pushed.
//!
//! Real-time contract: after [`Runtime::new`], a cycle does not allocate, lock, log through
//! `tracing` or make a system call other than the board's and the clock's; a fault allocates
//! its message once, after the output is zero.

pub mod fault;
pub mod mailbox;
pub mod operator;
pub mod panic;

pub use fault::{Fault, Stop};
pub use operator::Operator;

use crate::{ControlLoop, Period};
use pendubot_control::operate::{DaemonState, Goal};
use pendubot_control::{Estimate, Law};
use pendubot_daq::Board;
use pendubot_log::{Level, LogEvent, LogSink, Record, Stats, TimingSnapshot};
use pendubot_planner::PlanSource;
use pendubot_rt::{Clock, Cycle, Runner, StopReason, TimingTotals, TimingWindow};
use std::ops::ControlFlow;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicU8, AtomicU64, Ordering};

/// Counters the loop publishes for the non-real-time threads (notifier, status), all updated
/// with relaxed atomic stores: no locks between the loop and its observers.
#[derive(Debug, Default)]
pub struct Shared {
    /// Set by a signal handler, a command or a test to ask the loop to stop.
    pub stop: AtomicBool,
    /// Control periods completed: the heartbeat the watchdog follows.
    pub heartbeat: AtomicU64,
    /// The supervisor's mode, `q` in the low byte (as i8) and `p` in the next.
    pub mode: AtomicI32,
    /// Overruns so far (updated each closed timing window).
    pub overruns: AtomicU64,
    /// Deadlines skipped so far (updated each closed timing window).
    pub skipped: AtomicU64,
    /// Times the planner died (its thread panicked or ended); the loop then keeps to the
    /// paper's path.
    pub planner_deaths: AtomicU64,
    /// Set when the loop has returned.
    pub finished: AtomicBool,
    /// The daemon's state (`DaemonState::as_u8`; armed without an operator).
    pub state: AtomicU8,
    /// The armed goal (`Goal::as_u8`; 0 when not armed).
    pub goal: AtomicU8,
    /// The wake-up latency's p99 over the last closed timing window, ns.
    pub latency_p99_ns: AtomicU64,
}

impl Shared {
    /// A new set of counters, shared.
    pub fn new() -> Arc<Shared> {
        Arc::new(Shared::default())
    }

    /// The daemon's state last published.
    pub fn daemon_state(&self) -> DaemonState {
        DaemonState::from_u8(self.state.load(Ordering::Relaxed)).unwrap_or(DaemonState::Armed)
    }

    /// The armed goal last published (None when not armed).
    pub fn goal(&self) -> Option<Goal> {
        Goal::from_u8(self.goal.load(Ordering::Relaxed))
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

/// The `/log` message of the final line, followed by the number of control periods run.
pub const STOPPED_MESSAGE: &str = "loop stopped; control periods run:";

/// The `/log` message when the planner dies, followed by the number of deaths so far.
pub const PLANNER_LOST_MESSAGE: &str =
    "planner thread died; the paper's path from now on; planner deaths:";

/// What [`Runtime::run`] hands back.
#[derive(Debug)]
pub struct RunResult<E: std::error::Error + 'static> {
    /// Why the loop stopped.
    pub stop: Stop<E>,
    /// Control periods run (state samples pushed).
    pub periods: u64,
    /// Timing of the whole run.
    pub totals: TimingTotals,
}

/// The loop around the control path (see the module docs).
pub struct Runtime<B: Board, L: Law, S: LogSink, P: PlanSource> {
    /// The one control path: board, law and the optional safety monitor.
    pub ctrl: ControlLoop<B, L>,
    /// Where plans come from.
    pub plans: P,
    /// Where records go.
    pub sink: S,
    /// Counters for the observers.
    pub shared: Arc<Shared>,
    stop_requested: fn() -> bool,
    ts: f64,
    period_ns: u64,
    window_ns: u64,
    end_index: Option<u64>,
    drops: Option<Arc<AtomicU64>>,
    estimate: Option<Estimate>,
    periods: u64,
    overruns: u64,
    skipped: u64,
    last_index: Option<u64>,
    operator: Option<Operator>,
}

fn never() -> bool {
    false
}

impl<B: Board, L: Law, S: LogSink, P: PlanSource> Runtime<B, L, S, P> {
    /// A runtime for period `period_ns` around `ctrl`, with plans from `plans` and records to
    /// `sink`.
    pub fn new(ctrl: ControlLoop<B, L>, plans: P, sink: S, period_ns: u64) -> Self {
        let period_ns = period_ns.max(1);
        let shared = Shared::new();
        let mode = ctrl.law.mode();
        shared.set_mode(mode.q.value(), mode.p);
        shared
            .state
            .store(DaemonState::Armed.as_u8(), Ordering::Relaxed);
        Self {
            ctrl,
            plans,
            sink,
            shared,
            stop_requested: never,
            ts: period_ns as f64 * 1e-9,
            period_ns,
            window_ns: 1_000_000_000,
            end_index: None,
            drops: None,
            estimate: None,
            periods: 0,
            overruns: 0,
            skipped: 0,
            last_index: None,
            operator: None,
        }
    }

    /// Stops once `duration_s` of periods has run.
    pub fn with_duration(mut self, duration_s: Option<f64>) -> Self {
        self.end_index = duration_s.map(|d| (d.max(0.0) / self.ts).round() as u64);
        self
    }

    /// Publishes into `shared` (the daemon's notifier reads it).
    pub fn with_shared(mut self, shared: Arc<Shared>) -> Self {
        let mode = self.ctrl.law.mode();
        shared.set_mode(mode.q.value(), mode.p);
        shared
            .state
            .store(self.daemon_state().as_u8(), Ordering::Relaxed);
        self.shared = shared;
        self
    }

    /// Also stops when `f` says so (checked each period; e.g. the daemon's signal flag).
    pub fn with_stop_check(mut self, f: fn() -> bool) -> Self {
        self.stop_requested = f;
        self
    }

    /// Reports `drops`, the sink's shared drop counter, in every timing snapshot.
    pub fn with_drop_counter(mut self, drops: Arc<AtomicU64>) -> Self {
        self.drops = Some(drops);
        self
    }

    /// The control period, s.
    pub fn ts(&self) -> f64 {
        self.ts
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
        self.shared
            .latency_p99_ns
            .store(w.latency.p99, Ordering::Relaxed);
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

    /// One cycle of the loop (see the module docs); `observe` sees each period and the board.
    #[inline]
    pub fn cycle(
        &mut self,
        c: &Cycle,
        observe: &mut impl FnMut(&Period, &B) -> ControlFlow<()>,
    ) -> ControlFlow<Stop<B::Error>> {
        let t = c.index as f64 * self.ts;
        if let Some(w) = c.window {
            // t0 is the first deadline; the window ends window_ns after its start.
            let t0 = c
                .deadline_ns
                .saturating_sub(c.index.saturating_mul(self.period_ns));
            let end_ns = w.start_ns.saturating_add(self.window_ns).saturating_sub(t0);
            self.push_window(&w, end_ns as f64 * 1e-9);
        }
        if self.shared.stop.load(Ordering::Relaxed) || (self.stop_requested)() {
            let _ = self.ctrl.deactivate();
            return ControlFlow::Break(Stop::Requested);
        }
        if self.end_index.is_some_and(|end| c.index >= end) {
            let _ = self.ctrl.deactivate();
            return ControlFlow::Break(Stop::Duration);
        }
        if self.operate(t).is_break() {
            let _ = self.ctrl.deactivate();
            return ControlFlow::Break(Stop::Requested);
        }
        if self.plans.lost() {
            let n = self.shared.planner_deaths.fetch_add(1, Ordering::Relaxed) + 1;
            self.log_event(t, Level::Error, PLANNER_LOST_MESSAGE, n as f64);
        }
        // The periods since the last one: 1, or n after n − 1 skipped deadlines (the first
        // period counts as one).
        let elapsed = self.last_index.map_or(1, |last| {
            c.index.saturating_sub(last).clamp(1, u64::from(u32::MAX)) as u32
        });
        self.last_index = Some(c.index);
        let drives = self.daemon_state().drives();
        let k = self.ctrl.periods();
        let plan = self.plans.before(k, self.estimate.as_ref());
        let period = if drives {
            self.ctrl.period_elapsed(elapsed, plan)
        } else {
            self.ctrl.observe_elapsed(elapsed)
        };
        let period = match period {
            Ok(p) => p,
            Err(f) if self.latch(t, &f) => return ControlFlow::Continue(()),
            Err(f) => return ControlFlow::Break(Stop::Fault(Fault::Period(f))),
        };
        self.estimate = self.ctrl.law.estimate();
        if let Some(e) = &self.estimate {
            self.plans.after(period.k, e);
        }
        self.periods += 1;
        let (state, mode) = crate::log_records(t, &period);
        self.push(Record::State(state));
        if let Some(m) = mode {
            self.push(Record::Mode(m));
        }
        let mode = period.out.mode;
        self.shared.set_mode(mode.q.value(), mode.p);
        self.shared.heartbeat.store(self.periods, Ordering::Relaxed);
        if observe(&period, &self.ctrl.board).is_break() {
            let _ = self.ctrl.deactivate();
            return ControlFlow::Break(Stop::Observer);
        }
        ControlFlow::Continue(())
    }

    /// Runs on `runner` until the loop stops (see the module docs); `observe` sees each
    /// period with the board and may end the run. The board is deactivated on every exit
    /// path, the last partial timing window and the reason are logged.
    pub fn run<C: Clock>(
        &mut self,
        runner: &mut Runner<C>,
        mut observe: impl FnMut(&Period, &B) -> ControlFlow<()>,
    ) -> RunResult<B::Error> {
        // Armed before the first period, on this thread: the panic hook fires it.
        panic::arm(self.ctrl.board.emergency_zero());
        let outcome = std::panic::catch_unwind(AssertUnwindSafe(|| {
            runner.run(|c| self.cycle(c, &mut observe))
        }));
        // Whatever happened, the output is zero and the amplifier off before anything else.
        let _ = self.ctrl.deactivate();
        panic::disarm();
        let stop = match outcome {
            Ok(out) => match out.reason {
                StopReason::Body(s) => s,
                StopReason::ConsecutiveOverruns { count, .. } => {
                    Stop::Fault(Fault::Overruns { count })
                }
                StopReason::Stall { gap_ns, .. } => Stop::Fault(Fault::Stall { gap_ns }),
                StopReason::Clock(e) => Stop::Fault(Fault::Clock(e)),
            },
            Err(payload) => Stop::Fault(Fault::Panic(panic::panic_message(payload.as_ref()))),
        };
        let totals = runner.totals();
        let start = totals.window.start_ns;
        let now = runner.clock().now_ns().unwrap_or(start);
        let end_t = now.saturating_sub(start) as f64 * 1e-9;
        let last = runner.take_window(now);
        if last.cycles > 0 {
            self.push_window(&last, end_t);
        }
        match &stop {
            Stop::Fault(f @ Fault::Stall { gap_ns }) => {
                let ms = *gap_ns as f64 * 1e-6;
                self.log_event(end_t, Level::Error, f.log_message(), ms)
            }
            Stop::Fault(f) => self.log_event(end_t, Level::Error, f.log_message(), f64::NAN),
            Stop::Requested => self.log_event(end_t, Level::Info, "stop requested", f64::NAN),
            Stop::Duration => self.log_event(end_t, Level::Info, "duration reached", f64::NAN),
            Stop::Observer => self.log_event(end_t, Level::Info, "run ended", f64::NAN),
        }
        let periods = self.periods;
        self.log_event(end_t, Level::Info, STOPPED_MESSAGE, periods as f64);
        self.shared.finished.store(true, Ordering::Release);
        RunResult {
            stop,
            periods,
            totals,
        }
    }
}
