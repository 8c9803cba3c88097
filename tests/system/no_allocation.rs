//! `Hybrid::step` and the whole control period allocate nothing (issue 3): a counting global
//! allocator watches every period of a swing-up — observer, supervisor jumps, throw playback and
//! both catches.

use pendubot_control::Hybrid;
use pendubot_daq::sim::SimBoard;
use pendubot_model::Equilibrium;
use pendubot_rt::alloc_count::count_allocations;
use pendubot_runner::ControlLoop;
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
    let mut lp = ControlLoop::new(board, Hybrid::new(params));
    let mut modes = Vec::with_capacity(64);
    let mut qs = [0i8; 8];
    let mut n_jumps = 0usize;
    let allocations = count_allocations(|| {
        for _ in 0..20_000 {
            let p = lp.period().unwrap();
            if let Some(j) = p.out.jump
                && n_jumps < qs.len()
            {
                qs[n_jumps] = j.to.q.value();
                n_jumps += 1;
            }
        }
    })
    .unwrap();
    modes.extend_from_slice(&qs[..n_jumps]);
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
