//! The periodic runner: calls a loop body at absolute, phase-keeping deadlines
//! `deadline_k = t0 + k · period` and measures how well it kept them.
//!
//! Every cycle it records the wake-up latency (actual wake − deadline) and the body's compute
//! time into fixed [`Histogram`]s, for the whole run ([`TimingTotals`]) and for the current
//! window ([`TimingWindow`], closed every `window_ns` and handed to the body in
//! [`Cycle::window`]).
//!
//! # Overrun policy
//!
//! An *overrun* is a body that finishes after the next deadline. The runner then **skips** the
//! deadlines that have already passed — it never runs late cycles back to back — and resumes at
//! the first deadline still in the future, so the phase `t0 + k · period` is kept and
//! [`Cycle::index`] is the deadline's `k` (the skipped `k`s are counted in `skipped`). After
//! `max_consecutive_overruns` overruns in a row it stops with
//! [`StopReason::ConsecutiveOverruns`]: the caller then makes the plant safe (zero torque).
//!
//! # Stalls
//!
//! A *stall* is a gap of more than `max_gap_ns` between the wake-ups of two consecutive cycles
//! (the process was stopped, the machine froze, one body ran far too long). One stall is enough:
//! the runner returns [`StopReason::Stall`] *without* calling the body again, so control never
//! resumes on a stale estimate after the arm has moved unobserved.
//!
//! Real-time contract: after [`Runner::new`] nothing here allocates; the same code runs with
//! [`MonotonicClock`](crate::MonotonicClock) and [`VirtualClock`](crate::VirtualClock). Called by
//! the daemon's RT thread and by the simulator.

use std::ops::ControlFlow;

use crate::clock::{Clock, ClockError};
use crate::histogram::{Histogram, Stats};

/// How the runner schedules and when it gives up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunnerConfig {
    /// The period, ns (at least 1).
    pub period_ns: u64,
    /// Stop after this many overruns in a row (0 means never stop for overruns).
    pub max_consecutive_overruns: u32,
    /// Stop on a gap of more than this between two consecutive wake-ups, ns (0 means never).
    pub max_gap_ns: u64,
    /// Length of a timing window, ns (e.g. 1 s); 0 disables windows.
    pub window_ns: u64,
    /// Histogram bin width, ns.
    pub bin_ns: u64,
    /// Number of histogram bins.
    pub bins: usize,
}

impl RunnerConfig {
    /// A configuration for `period_ns` with the defaults: stop after 10 consecutive overruns,
    /// no stall limit, 1 s windows, 1 µs bins up to ≈ 2 ms.
    pub fn new(period_ns: u64) -> Self {
        Self {
            period_ns,
            max_consecutive_overruns: 10,
            max_gap_ns: 0,
            window_ns: 1_000_000_000,
            bin_ns: crate::histogram::DEFAULT_BIN_NS,
            bins: crate::histogram::DEFAULT_BINS,
        }
    }
}

/// What the body sees each cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cycle {
    /// The deadline's index `k` (deadline = t0 + k · period); skipped deadlines leave gaps.
    pub index: u64,
    /// This cycle's deadline, ns.
    pub deadline_ns: u64,
    /// When the runner woke, ns.
    pub woke_ns: u64,
    /// `woke_ns − deadline_ns`.
    pub wake_latency_ns: u64,
    /// How long the previous cycle's body took, ns (0 on the first cycle).
    pub prev_compute_ns: u64,
    /// The timing window that closed just before this cycle, if one did.
    pub window: Option<TimingWindow>,
}

/// Timing of one window (or of a whole run, in [`TimingTotals::window`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimingWindow {
    /// Start of the window (the first deadline in it), ns.
    pub start_ns: u64,
    /// Cycles run.
    pub cycles: u64,
    /// Overruns (body finished after the next deadline).
    pub overruns: u64,
    /// Deadlines skipped because of overruns.
    pub skipped: u64,
    /// Wake-up latency, ns.
    pub latency: Stats,
    /// Compute time of the body, ns.
    pub compute: Stats,
}

/// Timing since the runner was created.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TimingTotals {
    /// All cycles, overruns, skips and the latency and compute statistics of the run so far.
    pub window: TimingWindow,
    /// The longest run of consecutive overruns seen.
    pub max_consecutive_overruns: u32,
}

/// Why [`Runner::run`] returned.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StopReason<B> {
    /// The body returned `ControlFlow::Break(b)`.
    Body(B),
    /// `count` overruns in a row, the last at deadline index `at_index`.
    ConsecutiveOverruns {
        /// Overruns in a row.
        count: u32,
        /// Deadline index of the last overrunning cycle.
        at_index: u64,
    },
    /// A gap of `gap_ns` (more than `max_gap_ns`) between two wake-ups; the body was not called
    /// for the cycle at deadline index `at_index`.
    Stall {
        /// The gap between the two wake-ups, ns.
        gap_ns: u64,
        /// Deadline index of the cycle that woke after the gap.
        at_index: u64,
    },
    /// The clock failed.
    Clock(ClockError),
}

/// The result of a run: why it stopped and the timing of the whole run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunOutcome<B> {
    /// Why it stopped.
    pub reason: StopReason<B>,
    /// Timing totals at the stop.
    pub totals: TimingTotals,
}

#[derive(Debug, Clone)]
struct Accumulator {
    start_ns: u64,
    cycles: u64,
    overruns: u64,
    skipped: u64,
    latency: Histogram,
    compute: Histogram,
}

impl Accumulator {
    fn new(cfg: &RunnerConfig) -> Self {
        Self {
            start_ns: 0,
            cycles: 0,
            overruns: 0,
            skipped: 0,
            latency: Histogram::new(cfg.bin_ns, cfg.bins),
            compute: Histogram::new(cfg.bin_ns, cfg.bins),
        }
    }

    fn snapshot(&self) -> TimingWindow {
        TimingWindow {
            start_ns: self.start_ns,
            cycles: self.cycles,
            overruns: self.overruns,
            skipped: self.skipped,
            latency: self.latency.stats(),
            compute: self.compute.stats(),
        }
    }

    fn reset(&mut self, start_ns: u64) {
        self.start_ns = start_ns;
        self.cycles = 0;
        self.overruns = 0;
        self.skipped = 0;
        self.latency.reset();
        self.compute.reset();
    }
}

/// Runs a body periodically on a [`Clock`] (see the module docs for the overrun policy).
#[derive(Debug)]
pub struct Runner<C: Clock> {
    clock: C,
    cfg: RunnerConfig,
    total: Accumulator,
    window: Accumulator,
    max_consecutive: u32,
}

impl<C: Clock> Runner<C> {
    /// A runner on `clock`; allocates its histograms here and never again.
    pub fn new(clock: C, mut cfg: RunnerConfig) -> Self {
        cfg.period_ns = cfg.period_ns.max(1);
        Self {
            clock,
            total: Accumulator::new(&cfg),
            window: Accumulator::new(&cfg),
            cfg,
            max_consecutive: 0,
        }
    }

    /// The clock.
    pub fn clock(&self) -> &C {
        &self.clock
    }

    /// The configuration.
    pub fn config(&self) -> &RunnerConfig {
        &self.cfg
    }

    /// Timing since creation.
    pub fn totals(&self) -> TimingTotals {
        TimingTotals {
            window: self.total.snapshot(),
            max_consecutive_overruns: self.max_consecutive,
        }
    }

    /// The current window so far, and starts a new one (does not allocate).
    pub fn take_window(&mut self, now_ns: u64) -> TimingWindow {
        let w = self.window.snapshot();
        self.window.reset(now_ns);
        w
    }

    /// Runs `body` at `t0 + k · period` for k = 0, 1, … where `t0` is the clock's time now,
    /// until the body breaks, too many overruns happen in a row, or the clock fails.
    pub fn run<B>(&mut self, body: impl FnMut(&Cycle) -> ControlFlow<B>) -> RunOutcome<B> {
        match self.clock.now_ns() {
            Ok(t0) => self.run_from(t0, body),
            Err(e) => RunOutcome {
                reason: StopReason::Clock(e),
                totals: self.totals(),
            },
        }
    }

    /// As [`run`](Self::run) with the phase origin `t0_ns` given (the first deadline).
    pub fn run_from<B>(
        &mut self,
        t0_ns: u64,
        mut body: impl FnMut(&Cycle) -> ControlFlow<B>,
    ) -> RunOutcome<B> {
        let period = self.cfg.period_ns;
        let mut k: u64 = 0;
        let mut prev_compute_ns = 0;
        let mut consecutive: u32 = 0;
        let mut prev_woke: Option<u64> = None;
        self.window.reset(t0_ns);
        if self.total.cycles == 0 {
            self.total.start_ns = t0_ns;
        }
        let reason = loop {
            let deadline = t0_ns.saturating_add(k.saturating_mul(period));
            if let Err(e) = self.clock.sleep_until(deadline) {
                break StopReason::Clock(e);
            }
            let woke = match self.clock.now_ns() {
                Ok(t) => t,
                Err(e) => break StopReason::Clock(e),
            };
            if let Some(p) = prev_woke {
                let gap_ns = woke.saturating_sub(p);
                if self.cfg.max_gap_ns > 0 && gap_ns > self.cfg.max_gap_ns {
                    break StopReason::Stall {
                        gap_ns,
                        at_index: k,
                    };
                }
            }
            prev_woke = Some(woke);
            let window = self.close_window_if_due(deadline);
            let cycle = Cycle {
                index: k,
                deadline_ns: deadline,
                woke_ns: woke,
                wake_latency_ns: woke.saturating_sub(deadline),
                prev_compute_ns,
                window,
            };
            let flow = body(&cycle);
            let end = match self.clock.now_ns() {
                Ok(t) => t,
                Err(e) => break StopReason::Clock(e),
            };
            let compute = end.saturating_sub(woke);
            prev_compute_ns = compute;

            // The next deadline still in the future (or exactly now): index ceil((end − t0)/T),
            // and at least k + 1.
            let next_k = end
                .saturating_sub(t0_ns)
                .div_ceil(period)
                .max(k.saturating_add(1));
            let skipped = next_k - k - 1;
            let overrun = skipped > 0;
            for acc in [&mut self.total, &mut self.window] {
                acc.cycles += 1;
                acc.latency.record(cycle.wake_latency_ns);
                acc.compute.record(compute);
                if overrun {
                    acc.overruns += 1;
                    acc.skipped += skipped;
                }
            }
            if overrun {
                consecutive = consecutive.saturating_add(1);
                self.max_consecutive = self.max_consecutive.max(consecutive);
            } else {
                consecutive = 0;
            }
            if let ControlFlow::Break(b) = flow {
                break StopReason::Body(b);
            }
            let limit = self.cfg.max_consecutive_overruns;
            if limit > 0 && consecutive >= limit {
                break StopReason::ConsecutiveOverruns {
                    count: consecutive,
                    at_index: k,
                };
            }
            k = next_k;
        };
        RunOutcome {
            reason,
            totals: self.totals(),
        }
    }

    /// Closes the window if `deadline` is at or past its end; returns the closed window.
    fn close_window_if_due(&mut self, deadline: u64) -> Option<TimingWindow> {
        let len = self.cfg.window_ns;
        if len == 0 || deadline < self.window.start_ns.saturating_add(len) {
            return None;
        }
        let closed = self.window.snapshot();
        // The new window starts on the window grid, so windows stay aligned after skips.
        let elapsed = deadline - self.window.start_ns;
        let start = self.window.start_ns + (elapsed / len) * len;
        self.window.reset(start);
        Some(closed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::VirtualClock;

    const T: u64 = 500_000;

    #[test]
    fn deadlines_keep_their_phase_despite_latency_and_compute() {
        // Wake-up latency 1..=9 µs and compute 100 µs never push later deadlines.
        let clock = VirtualClock::new(1_000).with_wake_latency(|k, _| (k % 9 + 1) * 1_000);
        let body_clock = clock.clone();
        let mut runner = Runner::new(clock, RunnerConfig::new(T));
        let mut seen = Vec::new();
        let out = runner.run(|c| {
            seen.push((c.index, c.deadline_ns, c.wake_latency_ns));
            body_clock.advance(100_000);
            if c.index == 99 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(out.reason, StopReason::Body(()));
        assert_eq!(seen.len(), 100);
        for (i, &(k, d, lat)) in seen.iter().enumerate() {
            assert_eq!(k, i as u64);
            assert_eq!(d, 1_000 + k * T);
            assert_eq!(lat, (k % 9 + 1) * 1_000);
        }
        assert_eq!(out.totals.window.cycles, 100);
        assert_eq!(out.totals.window.overruns, 0);
        assert_eq!(out.totals.window.compute.max, 100_000);
    }

    #[test]
    fn an_overrun_skips_the_missed_deadlines_and_keeps_phase() {
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut runner = Runner::new(clock, RunnerConfig::new(T));
        let mut indices = Vec::new();
        let mut prev = Vec::new();
        let out = runner.run(|c| {
            indices.push(c.index);
            prev.push(c.prev_compute_ns);
            if c.index == 2 {
                // Ends at 2T + 2.5T = 4.5T: deadlines 3 and 4 are missed, 5 is next.
                body_clock.advance(5 * T / 2);
            }
            if c.index >= 7 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(out.reason, StopReason::Body(()));
        assert_eq!(indices, vec![0, 1, 2, 5, 6, 7]);
        assert_eq!(prev[3], 5 * T / 2);
        let t = out.totals.window;
        assert_eq!((t.cycles, t.overruns, t.skipped), (6, 1, 2));
        assert_eq!(out.totals.max_consecutive_overruns, 1);
    }

    #[test]
    fn finishing_exactly_at_the_next_deadline_is_not_an_overrun() {
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut runner = Runner::new(clock, RunnerConfig::new(T));
        let mut indices = Vec::new();
        let out = runner.run(|c| {
            indices.push(c.index);
            body_clock.advance(T);
            if c.index == 3 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(indices, vec![0, 1, 2, 3]);
        assert_eq!(out.totals.window.overruns, 0);
        assert_eq!(out.totals.window.latency.max, 0);
    }

    #[test]
    fn consecutive_overruns_stop_with_their_own_reason() {
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut cfg = RunnerConfig::new(T);
        cfg.max_consecutive_overruns = 3;
        let mut runner = Runner::new(clock, cfg);
        let mut n = 0u32;
        let out = runner.run(|c| {
            n += 1;
            // Two isolated overruns (cycles 1 and 3, k = 1 and 4), then overruns from cycle 5 on.
            let slow = n == 2 || n == 4 || n >= 6;
            if slow {
                body_clock.advance(T + T / 10);
            }
            if c.index > 1_000 {
                ControlFlow::Break("ran away")
            } else {
                ControlFlow::Continue(())
            }
        });
        match out.reason {
            StopReason::ConsecutiveOverruns { count, .. } => assert_eq!(count, 3),
            other => panic!("expected ConsecutiveOverruns, got {other:?}"),
        }
        assert_eq!(n, 8);
        assert_eq!(out.totals.window.overruns, 5);
        assert_eq!(out.totals.window.skipped, 5);
        assert_eq!(out.totals.max_consecutive_overruns, 3);
    }

    #[test]
    fn a_single_long_stall_stops_without_running_the_body_again() {
        // Regression (issue 13, row 13): SIGSTOP for 2 s, then SIGCONT, resumed control after
        // a 2 s jump. One stall (no overrun before it) must stop the run.
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut cfg = RunnerConfig::new(T);
        cfg.max_gap_ns = 20_000_000;
        let mut runner = Runner::new(clock, cfg);
        let mut indices = Vec::new();
        let out = runner.run(|c| {
            indices.push(c.index);
            if c.index == 3 {
                // Stopped for 2 s after the body: the next wake-up is 2 s later.
                body_clock.advance(2_000_000_000);
            }
            ControlFlow::<()>::Continue(())
        });
        match out.reason {
            StopReason::Stall { gap_ns, at_index } => {
                assert!(gap_ns >= 2_000_000_000, "gap {gap_ns}");
                assert!(at_index > 3);
            }
            other => panic!("expected Stall, got {other:?}"),
        }
        assert_eq!(indices, vec![0, 1, 2, 3]);
    }

    #[test]
    fn a_gap_below_the_limit_is_not_a_stall() {
        let clock = VirtualClock::new(0);
        let body_clock = clock.clone();
        let mut cfg = RunnerConfig::new(T);
        cfg.max_gap_ns = 20_000_000;
        let mut runner = Runner::new(clock, cfg);
        let out = runner.run(|c| {
            if c.index == 3 {
                body_clock.advance(19_000_000);
            }
            if c.index >= 100 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(out.reason, StopReason::Body(()));
    }

    #[test]
    fn the_same_runner_runs_on_the_monotonic_clock() {
        // No timing assertion: on a loaded machine cycles may overrun, but every deadline is
        // either run or counted as skipped, and deadlines stay on the grid.
        let period = 1_000_000;
        let mut runner = Runner::new(crate::clock::MonotonicClock, RunnerConfig::new(period));
        let mut cycles = Vec::new();
        let out = runner.run(|c| {
            cycles.push(*c);
            if c.index >= 19 {
                ControlFlow::Break(c.index)
            } else {
                ControlFlow::Continue(())
            }
        });
        let StopReason::Body(last) = out.reason else {
            panic!("unexpected stop {:?}", out.reason);
        };
        let t0 = cycles[0].deadline_ns;
        for c in &cycles {
            assert_eq!(c.deadline_ns, t0 + c.index * period);
            assert!(c.woke_ns >= c.deadline_ns);
        }
        let w = out.totals.window;
        assert_eq!(w.cycles, cycles.len() as u64);
        assert_eq!(w.cycles + w.skipped, last + 1);
    }

    #[test]
    fn windows_close_on_their_grid_and_sum_to_the_totals() {
        let clock =
            VirtualClock::new(0).with_wake_latency(|k, _| if k == 5 { 50_000 } else { 2_000 });
        let mut cfg = RunnerConfig::new(T);
        cfg.window_ns = 10 * T;
        let mut runner = Runner::new(clock, cfg);
        let mut windows = Vec::new();
        let out = runner.run(|c| {
            if let Some(w) = c.window {
                windows.push((c.index, w));
            }
            if c.index == 34 {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        assert_eq!(out.reason, StopReason::Body(()));
        let at: Vec<u64> = windows.iter().map(|(k, _)| *k).collect();
        assert_eq!(at, vec![10, 20, 30]);
        for (i, (_, w)) in windows.iter().enumerate() {
            assert_eq!(w.cycles, 10);
            assert_eq!(w.start_ns, i as u64 * 10 * T);
        }
        assert_eq!(windows[0].1.latency.max, 50_000);
        assert_eq!(windows[1].1.latency.max, 2_000);
        // The open window holds the last 5 cycles.
        let rest = runner.take_window(0);
        assert_eq!(rest.cycles, 5);
        assert_eq!(out.totals.window.cycles, 35);
        assert_eq!(out.totals.window.latency.max, 50_000);
        assert_eq!(runner.take_window(0).cycles, 0);
    }
}
