//! The pendubot's runtime, kept apart from the algorithm: it decides *when* the loop body runs,
//! measures how well it kept time, and prepares the thread it runs on — never *what* it computes.
//!
//! * [`clock`]: the [`Clock`] trait with a real ([`MonotonicClock`]) and a virtual
//!   ([`VirtualClock`]) implementation, so the same loop runs on the rig and in tests or
//!   simulations without sleeping.
//! * [`runner`]: the periodic [`Runner`] with absolute, phase-keeping deadlines, the overrun
//!   policy and the timing windows.
//! * [`histogram`]: fixed-size latency histograms (no allocation after construction).
//! * [`setup`]: real-time thread setup (mlockall, stack prefault, affinity, SCHED_FIFO, the
//!   PM QoS wake-up latency) with errors that name the missing capability.
//! * [`alloc_count`]: a counting global allocator that tests install to prove a loop allocates
//!   nothing.
//!
//! Times are nanoseconds of `CLOCK_MONOTONIC` (or of the virtual clock) as `u64` throughout.
//! Nothing here depends on another project crate.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod alloc_count;
pub mod clock;
pub mod histogram;
pub mod runner;
pub mod setup;

pub use clock::{Clock, ClockError, MonotonicClock, VirtualClock};
pub use histogram::{Histogram, Stats};
pub use runner::{Cycle, RunOutcome, Runner, RunnerConfig, StopReason, TimingTotals, TimingWindow};
pub use setup::{
    CpuDmaLatency, CpuPin, RtError, RtReport, RtSettings, apply_rt_settings, hold_cpu_dma_latency,
    keep_off_cpu,
};
