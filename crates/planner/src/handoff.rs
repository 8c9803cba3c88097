//! The daemon's planner thread and its wait-free hand-off with the real-time loop (issue 14,
//! item 2; issue 20, items 1 and 4): two triple buffers (the `triple_buffer` crate), one of
//! estimates from the loop, one of preallocated plans from the planner.
//!
//! The loop's side, [`ThreadedPlanner`], is a [`PlanSource`]: it writes the period's estimate
//! and reads the latest complete plan, each an atomic swap, with no lock, no allocation and no
//! system call, whatever the planner thread is doing. The thread, [`PlannerSide`], runs the
//! same [`Planning`] and rules as the virtual driver ([`crate::admission`]).
//!
//! **Supervision.** The thread runs under `catch_unwind`, and a guard sets a `dead` flag when
//! it ends for any reason (a panic included). The loop reads that flag every period
//! ([`PlanSource::lost`]), so a dead planner is seen within one period: the loop logs it, the
//! daemon counts it and shows it in systemd's STATUS, and from then on no plan is offered, so
//! the supervisor keeps to the paper's path instead of waiting for plans that never come.
//!
//! **Pacing.** On the daemon's real clock the thread wakes every `every_periods` control
//! periods and plans from the latest estimate ([`Pacing::RealTime`]). On a virtual clock
//! (the bench's check that the daemon's path gives the virtual driver's statistics) the loop
//! and the thread run in lockstep ([`Pacing::Lockstep`]): the loop hands over the estimate of
//! each due period and waits, `latency_periods` later, for the cycle to be finished, as if it
//! had taken exactly that long: what the virtual driver models.

use crate::admission::{PlanSource, Planning};
use crate::budget::Budget;
use crate::ilqr::Cycle;
use pendubot_control::{Estimate, HybridParams, Plan};
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use triple_buffer::{Input, Output, TripleBuffer};

/// An estimate with its sequence number (0: nothing published yet).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Seq {
    e: Estimate,
    seq: u64,
}

/// What the two sides share besides the buffers: the thread's liveness and, in lockstep, the
/// hand-shake.
#[derive(Debug, Default)]
struct Link {
    /// Set when the planner thread has ended (normally or by a panic).
    dead: AtomicBool,
    /// Lockstep: the sequence number the loop asks a cycle for (bit 0: forget the warm start
    /// first), shifted left by one; 0: none.
    want: AtomicU64,
    /// Lockstep: the sequence number the thread has taken.
    taken: AtomicU64,
    /// Lockstep: the sequence number whose cycle is finished, shifted left by one (bit 0:
    /// its plan landed).
    done: AtomicU64,
}

/// How the planner thread is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// The daemon: a cycle every `every_periods` control periods of the real clock, from the
    /// latest estimate.
    RealTime,
    /// Virtual time: the loop and the thread hand over each cycle (see the module docs).
    Lockstep,
}

/// The loop's end: a [`PlanSource`].
pub struct ThreadedPlanner {
    estimate: Input<Seq>,
    plans: Output<Plan>,
    link: Arc<Link>,
    pacing: Pacing,
    every: u64,
    latency: u64,
    seq: u64,
    lost: bool,
    forget: bool,
    /// Lockstep: the cycle in flight (its sequence number and the period that may read it).
    outstanding: Option<(u64, u64)>,
    cycles: u64,
}

impl std::fmt::Debug for ThreadedPlanner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThreadedPlanner")
            .field("seq", &self.seq)
            .field("pacing", &self.pacing)
            .field("lost", &self.lost)
            .finish()
    }
}

/// Waits (yielding) until `f` holds or the planner thread is dead; false if it died.
fn wait_for(link: &Link, mut f: impl FnMut() -> bool) -> bool {
    loop {
        if f() {
            return true;
        }
        if link.dead.load(Ordering::Acquire) {
            return f();
        }
        std::thread::yield_now();
    }
}

impl ThreadedPlanner {
    /// Whether the planner thread has ended.
    pub fn is_dead(&self) -> bool {
        self.link.dead.load(Ordering::Acquire)
    }

    /// Lockstep: waits for the cycle in flight to finish; whether its plan landed.
    fn finish_outstanding(&mut self) -> bool {
        let Some((s, _)) = self.outstanding.take() else {
            return false;
        };
        let link = &self.link;
        let mut landed = false;
        wait_for(link, || {
            let d = link.done.load(Ordering::Acquire);
            landed = d & 1 == 1;
            d >> 1 == s
        });
        landed
    }
}

impl PlanSource for ThreadedPlanner {
    #[inline]
    fn before(&mut self, k: u64, _now: Option<&Estimate>) -> Option<&Plan> {
        if self.pacing == Pacing::Lockstep && self.outstanding.is_some_and(|(_, at)| at <= k) {
            self.finish_outstanding();
        }
        if self.lost || self.is_dead() {
            return None;
        }
        let p = self.plans.read();
        (!p.is_empty()).then_some(p)
    }

    #[inline]
    fn after(&mut self, k: u64, e: &Estimate) {
        self.seq += 1;
        *self.estimate.input_buffer_mut() = Seq {
            e: *e,
            seq: self.seq,
        };
        self.estimate.publish();
        if self.pacing == Pacing::RealTime || self.lost {
            return;
        }
        // Lockstep: the same cadence as the virtual driver.
        if !e.wants_plan {
            self.forget = true;
            return;
        }
        if !k.is_multiple_of(self.every) {
            return;
        }
        if self.outstanding.is_some() && self.finish_outstanding() {
            // A landed plan blocks new cycles until it is released, as in virtual time.
            return;
        }
        let s = self.seq;
        self.link
            .want
            .store((s << 1) | u64::from(self.forget), Ordering::Release);
        self.forget = false;
        let link = &self.link;
        if wait_for(link, || link.taken.load(Ordering::Acquire) == s) {
            self.outstanding = Some((s, k + self.latency));
            self.cycles += 1;
        }
    }

    fn lost(&mut self) -> bool {
        if !self.lost && self.is_dead() {
            self.lost = true;
            return true;
        }
        false
    }

    fn cycles(&self) -> u64 {
        self.cycles
    }
}

/// The planner's end: the planning, its buffers, and the link to the loop.
pub struct PlannerSide {
    estimate: Output<Seq>,
    plans: Input<Plan>,
    planning: Planning,
    link: Arc<Link>,
    last_seq: u64,
}

impl std::fmt::Debug for PlannerSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerSide")
            .field("last_seq", &self.last_seq)
            .finish()
    }
}

impl PlannerSide {
    /// One cycle from the estimate `e`: plan, wait until the loop reaches the plan's start (or
    /// `stop`), and publish the plan if the rules admit it then. Returns the cycle and whether
    /// its plan landed.
    fn run_cycle(&mut self, e: &Estimate, stop: &AtomicBool, budget: &Budget<'_>) -> (Cycle, bool) {
        let out = self.plans.input_buffer_mut();
        let (c, lands) = self.planning.plan(e, out, budget);
        if lands && !c.cancelled {
            let adm = self.planning.admission;
            let mut now = self.estimate.read().e;
            while !stop.load(Ordering::Relaxed) && !adm.reached(self.plans.input_buffer_mut(), &now)
            {
                std::thread::sleep(Duration::from_micros(50));
                now = self.estimate.read().e;
            }
            let now = self.estimate.read().e;
            let candidate = self.plans.input_buffer_mut();
            if self.planning.admission.admits(candidate, &now) {
                let candidate: &Plan = candidate;
                // `admit` copies it into the plan the loop tracks (the law held over the lead).
                let _ = self.planning.admit(candidate, &now);
                self.plans.publish();
            }
        }
        (c, lands)
    }

    /// One real-time cycle: if the supervisor wants a plan and the estimate is new, plan from
    /// it within `period` of the real clock (a stop cancels it). None when there was nothing to
    /// do; else the cycle and its computing time (without the wait), s.
    pub fn cycle(&mut self, stop: &AtomicBool, period: Duration) -> Option<(Cycle, f64)> {
        let Seq { e, seq } = *self.estimate.read();
        if seq == 0 || seq == self.last_seq {
            return None;
        }
        self.last_seq = seq;
        if !e.wants_plan {
            self.planning.forget();
            return None;
        }
        let start = Instant::now();
        let budget = Budget::Clock {
            deadline: start + period,
            stop,
        };
        let (c, _) = self.run_cycle(&e, stop, &budget);
        Some((c, start.elapsed().as_secs_f64()))
    }

    /// One lockstep cycle: waits for the loop's request (or `stop`), then runs it. None on stop.
    fn lockstep_cycle(&mut self, stop: &AtomicBool) -> Option<(Cycle, f64)> {
        let want = loop {
            let w = self.link.want.load(Ordering::Acquire);
            if w >> 1 != self.last_seq && w != 0 {
                break w;
            }
            if stop.load(Ordering::Relaxed) {
                return None;
            }
            std::thread::yield_now();
        };
        let s = want >> 1;
        self.last_seq = s;
        let Seq { e, seq } = *self.estimate.read();
        debug_assert_eq!(
            seq, s,
            "lockstep: the loop moved on before the cycle was taken"
        );
        if want & 1 == 1 {
            self.planning.forget();
        }
        self.link.taken.store(s, Ordering::Release);
        let start = Instant::now();
        // Lockstep runs in virtual time: the virtual driver's budget, so both give the same runs.
        let budget = self.planning.virtual_budget();
        let (c, landed) = self.run_cycle(&e, stop, &budget);
        self.link
            .done
            .store((s << 1) | u64::from(landed), Ordering::Release);
        Some((c, start.elapsed().as_secs_f64()))
    }
}

/// The two ends for `params`' planner; None without one. The plan buffers are allocated here
/// at the planner's capacity.
pub fn channel(params: &HybridParams, pacing: Pacing) -> Option<(ThreadedPlanner, PlannerSide)> {
    let planning = Planning::of(params)?;
    let empty = planning.empty_plan();
    let (plans_in, plans_out) = TripleBuffer::new(&empty).split();
    let (est_in, est_out) = TripleBuffer::new(&Seq::default()).split();
    let link = Arc::new(Link::default());
    let adm = planning.admission;
    Some((
        ThreadedPlanner {
            estimate: est_in,
            plans: plans_out,
            link: Arc::clone(&link),
            pacing,
            every: adm.every_periods(),
            latency: adm.latency_periods(),
            seq: 0,
            lost: false,
            forget: false,
            outstanding: None,
            cycles: 0,
        },
        PlannerSide {
            estimate: est_out,
            plans: plans_in,
            planning,
            link,
            last_seq: 0,
        },
    ))
}

/// Cycle statistics of a planner thread, returned when it stops.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ThreadStats {
    /// Cycles run.
    pub cycles: u64,
    /// The longest cycle's computing time (without the wait for the plan's start), s.
    pub max_cycle_s: f64,
    /// Mean computing time of a cycle, s.
    pub mean_cycle_s: f64,
    /// Whether the thread ended by a panic (the loop fell back to the paper's path).
    pub panicked: bool,
}

/// Sets the link's `dead` flag when dropped: at the thread's end, however it ends.
struct DeathNotice(Arc<Link>);

impl Drop for DeathNotice {
    fn drop(&mut self) {
        self.0.dead.store(true, Ordering::Release);
    }
}

/// Runs `side` on a thread named `pendubot-plan` (not real-time) until `stop` is set, paced as
/// the loop's end was made (`channel`): a cycle every `period` of the real clock, or in
/// lockstep. `on_start` runs first on the new thread (the daemon moves it off the loop's core
/// there). `fault` is a test hook, called at every wake-up of the thread with the number of
/// wake-ups before it: a panic in it is a planner panic.
pub fn spawn(
    mut side: PlannerSide,
    pacing: Pacing,
    period: Duration,
    stop: Arc<AtomicBool>,
    on_start: impl FnOnce() + Send + 'static,
    fault: impl Fn(u64) + Send + 'static,
) -> std::io::Result<std::thread::JoinHandle<ThreadStats>> {
    std::thread::Builder::new()
        .name("pendubot-plan".into())
        .spawn(move || {
            let _notice = DeathNotice(Arc::clone(&side.link));
            let mut stats = ThreadStats::default();
            let mut total = 0.0;
            let body = std::panic::catch_unwind(AssertUnwindSafe(|| {
                on_start();
                let mut next = Instant::now();
                let mut wakeups = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    fault(wakeups);
                    wakeups += 1;
                    let c = match pacing {
                        Pacing::RealTime => side.cycle(&stop, period),
                        Pacing::Lockstep => side.lockstep_cycle(&stop),
                    };
                    if let Some((_, d)) = c {
                        stats.cycles += 1;
                        total += d;
                        stats.max_cycle_s = stats.max_cycle_s.max(d);
                    }
                    if pacing == Pacing::RealTime {
                        next += period;
                        let now = Instant::now();
                        if next > now {
                            std::thread::sleep(next - now);
                        } else {
                            next = now;
                        }
                    }
                }
            }));
            stats.panicked = body.is_err();
            stats.mean_cycle_s = if stats.cycles > 0 {
                total / stats.cycles as f64
            } else {
                0.0
            };
            stats
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use pendubot_model::State;

    /// A writer publishing plans whose every field encodes its id, a reader checking that each
    /// plan it reads is whole: the same id everywhere.
    #[test]
    fn plans_are_never_torn_under_concurrent_writes() {
        let empty = Plan::with_capacity(200, 0.005);
        let (mut input, mut output) = TripleBuffer::new(&empty).split();
        let stop = Arc::new(AtomicBool::new(false));
        let writer = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let mut id = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    id += 1;
                    let v = id as f64;
                    let len = 50 + (id % 150) as usize;
                    let p = input.input_buffer_mut();
                    p.id = id;
                    p.t0 = v;
                    p.x0 = State::repeat(v);
                    p.x.clear();
                    p.x.extend((0..=len).map(|_| State::repeat(v)));
                    p.u.clear();
                    p.u.extend((0..len).map(|_| v));
                    p.k.clear();
                    p.k.extend((0..len).map(|_| nalgebra::RowVector4::repeat(v)));
                    p.v_end = v;
                    input.publish();
                }
                id
            })
        };
        let mut seen = 0u64;
        let mut distinct = 0u64;
        let deadline = Instant::now() + Duration::from_millis(300);
        while Instant::now() < deadline || distinct < 100 {
            let p = output.read();
            if p.id == 0 {
                continue;
            }
            let v = p.id as f64;
            assert!(p.id >= seen, "plans go back in time: {} after {seen}", p.id);
            assert_eq!(p.t0, v);
            assert_eq!(p.v_end, v);
            assert_eq!(p.x.len(), p.u.len() + 1);
            assert_eq!(p.k.len(), p.u.len());
            assert!(p.x0.iter().all(|&a| a == v));
            assert!(p.x.iter().all(|s| s.iter().all(|&a| a == v)), "torn x*");
            assert!(p.u.iter().all(|&a| a == v), "torn u*");
            assert!(p.k.iter().all(|k| k.iter().all(|&a| a == v)), "torn K");
            if p.id > seen {
                distinct += 1;
            }
            seen = p.id;
        }
        stop.store(true, Ordering::Relaxed);
        let written = writer.join().unwrap();
        assert!(
            written >= seen && distinct >= 100,
            "{written} {seen} {distinct}"
        );
    }
}
