//! The online planner of issue 14 on the simulated board, with the design left nominal: the
//! knock-down protocol (resets to random poses) with the planner on and off, and the loop's
//! periods allocation-free while planned throws run.

use pendubot_control::Hybrid;
use pendubot_daq::sim::SimBoard;
use pendubot_planner::VirtualPlanner;
use pendubot_rt::alloc_count::count_allocations_with;
use pendubot_runner::ControlLoop;
use pendubot_runner::bench::{KnockdownOptions, knockdown};
use system_tests::{bench, config};

fn knockdown_score(overrides: &[&str]) -> (f64, usize, usize, Option<f64>) {
    let c = config(overrides);
    let opts = KnockdownOptions {
        runs: 20,
        seed: 1,
        l1_m: 0.2,
        l2_m: 0.2,
    };
    let r = knockdown(&bench(&c), &opts, &|_| {}).unwrap();
    (r.score, r.swingups, r.unrecovered, r.recovery_s.median)
}

#[test]
fn knockdown_with_the_planner_scores_at_least_0_7_and_beats_the_papers_path() {
    let (on, up_on, lost_on, rec_on) = knockdown_score(&[]);
    let (off, up_off, lost_off, rec_off) = knockdown_score(&["planner.enabled=false"]);
    println!(
        "knockdown, 20 episodes: planner on {on:.3} ({up_on} swing-ups, {lost_on}/300 resets not recovered from, median recovery {rec_on:?} s); off {off:.3} ({up_off}, {lost_off}/300, {rec_off:?} s)"
    );
    assert!(on >= 0.7, "knock-down score {on:.3} with the planner on");
    assert!(
        on > off,
        "the planner did not help: {on:.3} against {off:.3}"
    );
}

#[test]
fn planned_throws_allocate_nothing_in_the_loop() {
    let c = config(&[]);
    let params = c.hybrid_params().unwrap();
    assert!(params.planner.is_some(), "the planner is on by default");
    let x0 = pendubot_model::State::new(1.8, 2.0, -1.0, -3.0);
    let board = SimBoard::new(c.sim.clone(), params.ts, x0, Vec::new()).unwrap();
    let mut planner = VirtualPlanner::of(&params).unwrap();
    let mut lp = ControlLoop::new(board, Hybrid::new(params));
    let mut loop_allocations = 0u64;
    let mut planner_allocations = 0u64;
    let mut qs = [0i8; 8];
    let mut n = 0usize;
    for k in 0..10_000u64 {
        let plan = planner.before(k, &lp.law);
        // Only the control period itself is counted here: read, estimate, decide (with the
        // plan read in place), write.
        let (p, a) = count_allocations_with(|| lp.period_with_plan(plan)).unwrap();
        loop_allocations += a;
        let p = p.unwrap();
        if let Some(j) = p.out.jump
            && n < qs.len()
        {
            qs[n] = j.to.q.value();
            n += 1;
        }
        let (_, b) = count_allocations_with(|| planner.after(k, &lp.law)).unwrap();
        planner_allocations += b;
    }
    assert!(
        qs[..n].contains(&3) && qs[..n].contains(&-3),
        "no planned throw landed: {:?}",
        &qs[..n]
    );
    assert_eq!(loop_allocations, 0, "the control periods allocated");
    // The planner's buffers are all made at construction: a cycle allocates nothing either.
    assert_eq!(planner_allocations, 0, "the planning cycles allocated");
}
