//! The workspace-level system tests, as one test binary (one link, and the cores kept busy
//! across what were eight binaries run one after another): the paper's experiments, the Monte
//! Carlo runs on the simulated board, the loop through the HIL stand-in, and the allocation
//! checks. Their shared set-up is the `system_tests` library (`tests/common/mod.rs`).
//!
//! The counting allocator is this binary's global allocator; it counts per thread, so only the
//! allocation tests (`no_allocation`, `planner`) look at it and the others do not disturb them.

mod experiments;
mod global;
mod hil_closed_loop;
mod no_allocation;
mod planner;
mod robust_throws;
mod robustness;

#[global_allocator]
static ALLOCATOR: pendubot_rt::alloc_count::CountingAllocator =
    pendubot_rt::alloc_count::CountingAllocator;

use pendubot_daq::sim::SimBoard;
use pendubot_log::LogSink;
use pendubot_planner::PlanSource;
use pendubot_rt::alloc_count::count_allocations_with;
use pendubot_rt::{StopReason, VirtualClock};
use pendubot_runner::sim::sim_runner;
use pendubot_runner::{Period, Runtime, Stop};
use std::ops::ControlFlow;

/// Runs `rt` to its end on a virtual clock, counting this thread's allocations over every whole
/// cycle (the period, the plan source, the records, the timing windows). Returns the q of the
/// first eight jumps, the allocations, and that the run went to its duration.
pub(crate) fn run_counting_allocations<L, S, P>(
    rt: &mut Runtime<SimBoard, L, S, P>,
) -> (Vec<i8>, u64)
where
    L: pendubot_control::Law,
    S: LogSink,
    P: PlanSource,
{
    let mut qs = [0i8; 8];
    let mut n = 0usize;
    let mut observe = |p: &Period, _: &SimBoard| {
        if let Some(j) = p.out.jump
            && n < qs.len()
        {
            qs[n] = j.to.q.value();
            n += 1;
        }
        ControlFlow::Continue(())
    };
    let mut allocations = 0u64;
    let mut runner = sim_runner(VirtualClock::new(0), rt.ts());
    let out = runner.run(|c| {
        let (flow, a) = count_allocations_with(|| rt.cycle(c, &mut observe)).unwrap();
        allocations += a;
        flow
    });
    assert!(
        matches!(out.reason, StopReason::Body(Stop::Duration)),
        "{:?}",
        out.reason
    );
    (qs[..n].to_vec(), allocations)
}
