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
