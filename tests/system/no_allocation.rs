//! `Hybrid::step` and the whole runtime cycle allocate nothing (issues 3 and 20): a counting
//! global allocator watches every cycle of a swing-up — observer, supervisor jumps, throw
//! playback, both catches, the records to the log's ring and the timing windows.

use pendubot_control::Hybrid;
use pendubot_daq::sim::SimBoard;
use pendubot_log::RingSink;
use pendubot_model::Equilibrium;
use pendubot_planner::NoPlans;
use pendubot_rt::alloc_count::count_allocations;
use pendubot_runner::sim::period_ns;
use pendubot_runner::{ControlLoop, Runtime};
use system_tests::config;

#[test]
fn a_swing_up_allocates_nothing_in_the_loop() {
    let c = config(&[]);
    let params = c.hybrid_params().unwrap();
    let board = SimBoard::new(
        c.sim.clone(),
        params.ts,
        Equilibrium::Rest.state(),
        Vec::new(),
    )
    .unwrap();
    let ts = params.ts;
    let lp = ControlLoop::new(board, Hybrid::new(params));
    // The one runtime as every run uses it (here without a planner: the paper's path), each
    // whole cycle counted: the period, the records to the sink, the timing windows.
    let (sink, _rx) = RingSink::with_capacity(1 << 16);
    let mut rt = Runtime::new(lp, NoPlans, sink, period_ns(ts)).with_duration(Some(10.0));
    let (modes, allocations) = crate::run_counting_allocations(&mut rt);
    // The counted stretch did go through every kind of period.
    assert_eq!(
        modes,
        vec![0, -2, 2, -3],
        "the swing-up did not happen as expected"
    );
    assert_eq!(
        allocations, 0,
        "the control loop allocated {allocations} times"
    );
}

#[test]
fn the_counter_sees_an_allocation() {
    let n = count_allocations(|| std::hint::black_box(vec![1u8; 64]).len()).unwrap();
    assert!(n >= 1);
}
