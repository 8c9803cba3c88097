//! `bench limit`'s bound (issue 24, item 3): the shortest horizon the planner's iLQR reaches the
//! catch set in, under the torque limit, confirmed by simulation.

use pendubot_control::HybridParams;
use pendubot_model::Equilibrium;
use pendubot_runner::bench::{LimitOptions, LimitProblem};

fn params() -> HybridParams {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    pendubot_config::load(&path, &[], pendubot_config::ScheduleRequirement::Required)
        .unwrap()
        .hybrid_params()
        .unwrap()
}

#[test]
fn from_rest_the_bound_is_near_the_collocation_minimum_and_grows_as_the_limit_falls() {
    let p = params();
    let opts = LimitOptions::default();
    let rest = Equilibrium::Rest.state();
    let at = |u_max: f64| LimitProblem::new(&p, p.theta, u_max, &opts).min_time(&rest);
    let full = at(10.0).expect("from rest with 10 N·m");
    // Direct collocation (IPOPT) gives 0.248 s for this plant and limit (issue 24); an
    // optimizer can only find a longer time, and ours on a 2.5 ms grid not much longer.
    println!("from rest: {full:.4} s at 10 N·m");
    assert!((0.24..=0.33).contains(&full), "{full}");
    let weaker = at(5.0).expect("from rest with 5 N·m");
    println!("from rest: {weaker:.4} s at 5 N·m");
    assert!(weaker > full + 0.02, "{weaker} vs {full}");
    // A feasible horizon is feasible, and one well below the bound is not.
    let problem = LimitProblem::new(&p, p.theta, 10.0, &opts);
    assert!(problem.feasible(&rest, full));
    assert!(!problem.feasible(&rest, 0.6 * full));
}

#[test]
fn a_start_the_limit_cannot_swing_up_is_reported_not_given_a_number() {
    let p = params();
    let opts = LimitOptions {
        t_max_s: 1.0,
        ..LimitOptions::default()
    };
    // 0.05 N·m cannot lift the arm from rest in a second.
    let weak = LimitProblem::new(&p, p.theta, 0.05, &opts);
    assert_eq!(weak.min_time(&Equilibrium::Rest.state()), None);
    // Already in the catch set: zero.
    let full = LimitProblem::new(&p, p.theta, 10.0, &opts);
    assert_eq!(full.min_time(&Equilibrium::Upright.state()), Some(0.0));
}
