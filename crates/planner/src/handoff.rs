//! The wait-free hand-off between the daemon's real-time loop and its planner thread (issue
//! 14, item 2): two triple buffers (the `triple_buffer` crate), one of estimates from the loop,
//! one of preallocated plans from the planner.
//!
//! The loop's side ([`LoopSide`]) writes the period's estimate and reads the latest complete
//! plan: each an atomic swap, with no lock, no allocation and no system call, whatever the
//! planner thread is doing. A plan carries the estimate and loop time it was made from, so the
//! supervisor can tell a stale one.

use crate::ilqr::{Cycle, Hold, Planner, Target};
use pendubot_control::{Hybrid, HybridParams, Plan, PlanRules};
use pendubot_model::State;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use triple_buffer::{Input, Output, TripleBuffer};

/// What the loop tells the planner each period.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// The loop time of x̂, s.
    pub t: f64,
    /// x̂.
    pub x_hat: [f64; 4],
    /// Whether the supervisor wants a plan (recovery, rest, planned throw).
    pub wants: bool,
    /// The supervisor's q (the law the loop applies until a new plan arrives).
    pub q: i8,
    /// The period's index; 0: nothing published yet.
    pub seq: u64,
}

/// The loop's end.
pub struct LoopSide {
    estimate: Input<Estimate>,
    plans: Output<Plan>,
    seq: u64,
}

impl std::fmt::Debug for LoopSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LoopSide").field("seq", &self.seq).finish()
    }
}

impl LoopSide {
    /// Publishes the estimate of the period `hybrid` just ran. Wait-free.
    #[inline]
    pub fn publish(&mut self, hybrid: &Hybrid) {
        self.seq += 1;
        let x = hybrid.x_hat();
        *self.estimate.input_buffer_mut() = Estimate {
            t: hybrid.time(),
            x_hat: [x[0], x[1], x[2], x[3]],
            wants: hybrid.wants_plan(),
            q: hybrid.mode().q.value(),
            seq: self.seq,
        };
        self.estimate.publish();
    }

    /// The latest complete plan, if one was published. Wait-free.
    #[inline]
    pub fn plan(&mut self) -> Option<&Plan> {
        let p = self.plans.read();
        (!p.is_empty()).then_some(p)
    }
}

/// The planner's end: the planner and its buffers.
pub struct PlannerSide {
    estimate: Output<Estimate>,
    plans: Input<Plan>,
    planner: Planner,
    land_level: f64,
    last_seq: u64,
    /// The plan last published (what the loop tracks in the planned throw).
    published: Plan,
    rules: PlanRules,
    lead_s: f64,
    ts: f64,
}

impl std::fmt::Debug for PlannerSide {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlannerSide")
            .field("last_seq", &self.last_seq)
            .finish()
    }
}

impl PlannerSide {
    /// One cycle: if the supervisor wants a plan and the estimate is new, plan for the loop
    /// time `lead_s` ahead (predicting the loop over the lead, as in virtual time), wait until
    /// the loop reaches the plan's start (or `stop`), and publish the plan if it lands. None
    /// when there was nothing to do; else the cycle and its computing time (without the wait), s.
    pub fn cycle(&mut self, stop: &AtomicBool) -> Option<(Cycle, f64)> {
        let e = *self.estimate.read();
        if e.seq == 0 || e.seq == self.last_seq {
            return None;
        }
        self.last_seq = e.seq;
        if !e.wants {
            self.planner.reset();
            return None;
        }
        let x = State::from(e.x_hat);
        let hold = Hold::of(e.q, Some(&self.published));
        let out = self.plans.input_buffer_mut();
        let start = Instant::now();
        let c = self.planner.plan_ahead(&x, e.t, hold, self.lead_s, out);
        let compute_s = start.elapsed().as_secs_f64();
        if out.v_end <= self.land_level {
            let t0 = out.t0;
            while !stop.load(Ordering::Relaxed) && self.estimate.read().t < t0 - 0.5 * self.ts {
                std::thread::sleep(Duration::from_micros(100));
            }
            // Published only if it still starts where the arm is: a plan that took longer than
            // the lead, or whose prediction the loop's mode changed under, is dropped.
            let now = *self.estimate.read();
            let plan = self.plans.input_buffer_mut();
            if self
                .rules
                .in_funnel(&plan.error(&State::from(now.x_hat), now.t), 0.5)
            {
                self.published.assign(plan);
                self.plans.publish();
            }
        }
        Some((c, compute_s))
    }
}

/// The two ends for `params`' planner; None without one. The plan buffers are allocated here
/// at the planner's capacity.
pub fn channel(params: &HybridParams) -> Option<(LoopSide, PlannerSide)> {
    let cfg = params.planner?;
    let planner = Planner::new(cfg.settings, Target::of(params));
    let empty = planner.empty_plan();
    let (plans_in, plans_out) = TripleBuffer::new(&empty).split();
    let empty = planner.empty_plan();
    let (est_in, est_out) = TripleBuffer::new(&Estimate::default()).split();
    Some((
        LoopSide {
            estimate: est_in,
            plans: plans_out,
            seq: 0,
        },
        PlannerSide {
            estimate: est_out,
            plans: plans_in,
            planner,
            land_level: cfg.rules.land_fraction * params.sets.c_u,
            last_seq: 0,
            published: empty,
            rules: cfg.rules,
            lead_s: f64::from(cfg.settings.latency_periods.saturating_sub(1)) * params.ts,
            ts: params.ts,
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
}

/// Runs `side` on a thread named `pendubot-plan` (not real-time), a cycle every `period`,
/// until `stop` is set. `on_start` runs first on the new thread (the daemon moves it off the
/// loop's core there).
pub fn spawn(
    mut side: PlannerSide,
    period: Duration,
    stop: Arc<AtomicBool>,
    on_start: impl FnOnce() + Send + 'static,
) -> std::io::Result<std::thread::JoinHandle<ThreadStats>> {
    std::thread::Builder::new()
        .name("pendubot-plan".into())
        .spawn(move || {
            on_start();
            let mut stats = ThreadStats::default();
            let mut total = 0.0;
            let mut next = Instant::now();
            while !stop.load(Ordering::Relaxed) {
                if let Some((_, d)) = side.cycle(&stop) {
                    stats.cycles += 1;
                    total += d;
                    stats.max_cycle_s = stats.max_cycle_s.max(d);
                }
                next += period;
                let now = Instant::now();
                if next > now {
                    std::thread::sleep(next - now);
                } else {
                    next = now;
                }
            }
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
