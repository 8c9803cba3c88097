use super::*;
use crate::Q;
use crate::supervisor::tests::paper_params;
use pendubot_model::Equilibrium;

fn excite(duration_s: f64) -> Excite {
    crate::excite::tests::law_of(1.0, duration_s, 5.0)
}

fn rest_y() -> Vector2<f64> {
    let r = Equilibrium::Rest.state();
    Vector2::new(r[0], r[2])
}

fn operated() -> Operated {
    Operated::new(Hybrid::new(paper_params()), Some(excite(0.05)))
}

#[test]
fn names_read_back() {
    for (name, c) in Command::NAMED {
        assert_eq!(Command::from_name(name), Some(c));
        assert_eq!(c.name(), name);
    }
    assert_eq!(Command::from_name("launch"), None);
    for s in [
        DaemonState::Disarmed,
        DaemonState::Armed,
        DaemonState::Stopping,
        DaemonState::Faulted,
    ] {
        assert_eq!(DaemonState::from_u8(s.as_u8()), Some(s));
    }
    for g in [Goal::Hold, Goal::SwingUp, Goal::Excite] {
        assert_eq!(Goal::from_u8(g.as_u8()), Some(g));
    }
}

#[test]
fn disarmed_it_observes_with_zero_torque_and_wants_no_plan() {
    let mut law = operated();
    for _ in 0..1000 {
        assert_eq!(law.observe(rest_y(), 1).u, 0.0);
    }
    assert!(!law.estimate().unwrap().wants_plan);
    assert!(law.at_rest());
}

#[test]
fn hold_never_throws_and_swing_up_does() {
    let mut law = operated();
    law.observe(rest_y(), 1);
    law.start_goal(Goal::Hold).unwrap();
    let first = law.step(rest_y(), 1, None);
    assert_eq!(first.jump.map(|j| j.reason), Some(Reason::Armed));
    for _ in 0..400 {
        assert!(!law.step(rest_y(), 1, None).mode.q.is_throw());
    }
    law.start_goal(Goal::SwingUp).unwrap();
    let thrown = (0..400).any(|_| law.step(rest_y(), 1, None).mode.q.is_throw());
    assert!(thrown);
    // In the throw: hold and excite are refused with the reason.
    assert!(law.start_goal(Goal::Hold).unwrap_err().contains("throw"));
    assert!(law.start_goal(Goal::Excite).unwrap_err().contains("throw"));
    // A disarm goes back to recovery in the next period, with zero torque.
    let o = law.observe(rest_y(), 1);
    assert_eq!(o.u, 0.0);
    assert_eq!(o.jump.map(|j| j.reason), Some(Reason::Disarmed));
    assert_eq!(o.mode.q, Q::Recovery);
}

#[test]
fn the_excitation_runs_from_rest_ends_and_runs_again() {
    let mut law = operated();
    law.observe(rest_y(), 1);
    law.start_goal(Goal::Excite).unwrap();
    let mut us = Vec::new();
    let mut n = 0;
    while !law.goal_done() {
        let o = law.step(rest_y(), 1, None);
        assert_eq!(o.mode, EXCITE_MODE);
        us.push(o.u);
        n += 1;
        assert!(n < 1000, "the excitation never ended");
    }
    assert!(us.iter().any(|u| *u != 0.0));
    assert!(
        law.start_goal(Goal::Hold).is_err(),
        "excitation still in force"
    );
    law.observe(rest_y(), 1);
    assert!(!law.exciting());
    law.start_goal(Goal::Excite).unwrap();
    let again: Vec<f64> = (0..us.len())
        .map(|_| law.step(rest_y(), 1, None).u)
        .collect();
    assert_eq!(again, us, "each excite starts the seeded excitation afresh");
}

#[test]
fn excite_is_refused_without_a_template_or_away_from_rest() {
    let mut law = Operated::new(Hybrid::new(paper_params()), None);
    law.observe(rest_y(), 1);
    assert!(
        law.start_goal(Goal::Excite)
            .unwrap_err()
            .contains("[excite]")
    );
    let mut law = operated();
    law.observe(Vector2::new(0.0, 0.0), 1);
    assert!(law.start_goal(Goal::Excite).unwrap_err().contains("rest"));
}

#[test]
fn live_parameters_apply_and_read_back() {
    let mut law = operated();
    law.set_param(Param::FamilyRetries(3)).unwrap();
    assert_eq!(law.param("throw.family_retries"), Some(3.0));
    assert_eq!(law.param("planner.enabled"), Some(0.0));
    assert!(law.set_param(Param::PlannerEnabled(true)).is_err());
    assert!(law.set_param(Param::PlannerEnabled(false)).is_ok());
    assert_eq!(law.param("no.such"), None);
}
