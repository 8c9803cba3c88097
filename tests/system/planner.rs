//! The online planner of issue 14 on the simulated board, with the design left nominal: the
//! knock-down protocol (resets to random poses) with the planner on and off, and the loop's
//! periods allocation-free while planned throws run.

use pendubot_control::Hybrid;
use pendubot_daq::sim::SimBoard;
use pendubot_log::NoLog;
use pendubot_planner::VirtualPlanner;
use pendubot_runner::bench::{GlobalOptions, KnockdownOptions, global, knockdown};
use pendubot_runner::sim::PlannerDriver;
use pendubot_runner::sim::period_ns;
use pendubot_runner::{ControlLoop, Runtime};
use system_tests::{bench, config};

fn knockdown_score(overrides: &[&str]) -> (f64, usize, usize, Option<f64>) {
    let c = config(overrides);
    let opts = KnockdownOptions {
        runs: 20,
        seed: 1,
        l1_m: 0.2,
        l2_m: 0.2,
        protocol: Default::default(),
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
    planned_throws_allocate_nothing(&[]);
}

/// Issue 24: the time objective's search (the ladder, the cut, the shorter horizons) and the
/// wait for a first plan reuse the planner's buffers too.
#[test]
fn time_optimal_planned_throws_allocate_nothing_in_the_loop() {
    planned_throws_allocate_nothing(&[
        "planner.objective=\"time\"",
        "planner.min_horizon_s=0.1",
        "planner.wait_s=0.035",
    ]);
}

fn planned_throws_allocate_nothing(overrides: &[&str]) {
    let c = config(overrides);
    let params = c.hybrid_params().unwrap();
    assert!(params.planner.is_some(), "the planner is on by default");
    let x0 = pendubot_model::State::new(1.8, 2.0, -1.0, -3.0);
    let board = SimBoard::new(c.sim.clone(), params.ts, x0, Vec::new()).unwrap();
    let ts = params.ts;
    let planner = VirtualPlanner::of(&params).unwrap();
    let lp = ControlLoop::new(board, Hybrid::new(params));
    // The one runtime, as `pendubot sim` runs it: each whole cycle is counted (the plan's
    // release, read in place, the control period, the planning cycle after it, the records).
    let mut rt = Runtime::new(lp, planner, NoLog, period_ns(ts)).with_duration(Some(5.0));
    let (qs, allocations) = crate::run_counting_allocations(&mut rt);
    assert!(rt.plans.published > 0, "no plan was published");
    assert!(
        qs.contains(&3) && qs.contains(&-3),
        "no planned throw landed: {qs:?}"
    );
    // The planner's buffers are all made at construction: a cycle allocates nothing either.
    assert_eq!(allocations, 0, "the runtime's cycles allocated");
}

/// Issue 20: what we benchmark is what runs. The daemon's planner thread (its hand-off, its
/// admission through the shared rules), in lockstep with the virtual clock, gives run for run
/// the same summaries as the virtual driver the benches use: the same modes at the same
/// periods, the same final states.
#[test]
fn the_daemons_planner_thread_gives_the_virtual_drivers_runs_exactly() {
    let c = config(&[]);
    let mut b = bench(&c);
    let opts = GlobalOptions {
        runs: 24,
        duration_s: 4.0,
        seed: 5,
    };
    let virt = global(&b, &opts, &|_| {}).unwrap();
    b.driver = PlannerDriver::Thread;
    let thread = global(&b, &opts, &|_| {}).unwrap();
    let planned = virt
        .results
        .iter()
        .filter(|r| r.summary.transitions.iter().any(|t| t.q == 3))
        .count();
    assert!(planned >= 6, "only {planned} runs used a planned throw");
    for (v, t) in virt.results.iter().zip(&thread.results) {
        assert_eq!(v.seed, t.seed);
        assert_eq!(
            v.summary, t.summary,
            "run {} differs between the drivers",
            v.seed
        );
    }
    assert_eq!(virt.success_rate, thread.success_rate);
}
