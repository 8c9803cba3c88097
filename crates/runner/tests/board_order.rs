//! The control period's conversation with the board, checked against an expectation list
//! (`pendubot_daq::testing::ExpectBoard`): a board double that fails on any call it was not told
//! to expect, or in another order, and on any expected call left unmade. The period must read,
//! then (the first time, after a good read) activate the board, then write, then reload the
//! watchdog; on any fault it must deactivate the board (zero, then the amplifier off) before it
//! returns the error.

use pendubot_control::Hybrid;
use pendubot_daq::Angles;
use pendubot_daq::testing::{Expect as Call, ExpectBoard, ExpectError};
use pendubot_runner::{ControlLoop, LoopFault};

/// The scripted failure.
const SCRIPTED: ExpectError = ExpectError::FAULT;

fn hybrid() -> Hybrid {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let c =
        pendubot_config::load(&path, &[], pendubot_config::ScheduleRequirement::Required).unwrap();
    Hybrid::new(c.hybrid_params().unwrap())
}

const AT_REST: Angles = Angles {
    phi1: std::f64::consts::PI,
    phi2: 0.0,
};

fn healthy() -> [Call; 3] {
    [
        Call::Read(Ok(AT_REST)),
        Call::Write(None, Ok(())),
        Call::Heartbeat(Ok(())),
    ]
}

/// The first period: the board is activated after the first good read, before the write.
fn first() -> Vec<Call> {
    vec![
        Call::Read(Ok(AT_REST)),
        Call::Activate(Ok(())),
        Call::Write(None, Ok(())),
        Call::Heartbeat(Ok(())),
    ]
}

const STOP: [Call; 1] = [Call::Deactivate(Ok(()))];

#[test]
fn a_healthy_period_reads_then_writes_then_reloads_the_watchdog() {
    let mut calls = first();
    calls.extend((0..2).flat_map(|_| healthy()));
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    for k in 0..3 {
        assert_eq!(lp.period().unwrap().k, k);
    }
    lp.board.done();
}

#[test]
fn a_failed_read_stops_safely_without_writing_the_command() {
    let mut calls = first();
    calls.push(Call::Read(Err(SCRIPTED)));
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    lp.period().unwrap();
    assert!(matches!(lp.period(), Err(LoopFault::Board(SCRIPTED))));
    lp.board.done();
}

#[test]
fn the_board_is_activated_only_after_a_good_read_and_again_after_a_stop() {
    // A failed first read: never activated, deactivated all the same.
    let mut calls = vec![Call::Read(Err(SCRIPTED))];
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    assert!(matches!(lp.period(), Err(LoopFault::Board(SCRIPTED))));
    assert!(!lp.is_active());
    lp.board.done();
    // An activation that fails: nothing is written.
    let mut calls = vec![Call::Read(Ok(AT_REST)), Call::Activate(Err(SCRIPTED))];
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    assert!(matches!(lp.period(), Err(LoopFault::Board(SCRIPTED))));
    lp.board.done();
    // After a deactivation the next good read activates again.
    let mut calls = first();
    calls.extend(STOP);
    calls.extend(first());
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    lp.period().unwrap();
    assert!(lp.is_active());
    lp.deactivate().unwrap();
    assert!(!lp.is_active());
    lp.period().unwrap();
    lp.board.done();
}

#[test]
fn a_failed_write_or_heartbeat_stops_safely() {
    let mut calls: Vec<Call> = vec![
        Call::Read(Ok(AT_REST)),
        Call::Activate(Ok(())),
        Call::Write(None, Err(SCRIPTED)),
    ];
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    assert!(matches!(lp.period(), Err(LoopFault::Board(SCRIPTED))));
    lp.board.done();

    let mut calls: Vec<Call> = vec![
        Call::Read(Ok(AT_REST)),
        Call::Activate(Ok(())),
        Call::Write(None, Ok(())),
        Call::Heartbeat(Err(SCRIPTED)),
    ];
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    assert!(matches!(lp.period(), Err(LoopFault::Board(SCRIPTED))));
    lp.board.done();
}

#[test]
fn a_non_finite_estimate_stops_safely_instead_of_writing() {
    let mut calls = first();
    calls.push(Call::Read(Ok(Angles {
        phi1: f64::NAN,
        phi2: 0.0,
    })));
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    lp.period().unwrap();
    assert!(matches!(lp.period(), Err(LoopFault::Estimate)));
    lp.board.done();
}

#[test]
fn the_double_itself_fails_on_a_missing_or_extra_call() {
    use std::panic::{AssertUnwindSafe, catch_unwind};
    // Expected but not made.
    let mut b = ExpectBoard::new(healthy());
    assert!(catch_unwind(AssertUnwindSafe(|| b.done())).is_err());
    // Made but not expected: the period fails at its first call (the read).
    let mut lp = ControlLoop::new(ExpectBoard::new([]), hybrid());
    assert!(catch_unwind(AssertUnwindSafe(|| lp.period())).is_err());
    // A write where a heartbeat was expected.
    let calls = [
        Call::Read(Ok(AT_REST)),
        Call::Activate(Ok(())),
        Call::Heartbeat(Ok(())),
    ];
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid());
    assert!(catch_unwind(AssertUnwindSafe(|| lp.period())).is_err());
}

#[test]
fn a_safety_trip_stops_safely_before_the_command_is_written() {
    use pendubot_control::safety::{SafetyConfig, SafetyMonitor};
    let cfg = SafetyConfig {
        max_joint_speed_rad_s: 60.0,
        speed_limit_rad_s: 40.0,
    };
    let mon = SafetyMonitor::new(&cfg, 0.0005).unwrap();
    let mut calls = first();
    // An encoder jump of 1 rad in one period: far more than 60 rad/s × 0.5 ms.
    calls.push(Call::Read(Ok(Angles {
        phi1: std::f64::consts::PI - 1.0,
        phi2: 0.0,
    })));
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), hybrid()).with_safety(mon);
    lp.period().unwrap();
    assert!(matches!(lp.period(), Err(LoopFault::Safety(_))));
    lp.board.done();
}

#[test]
fn the_excitation_law_runs_the_same_period_and_stops_safely_on_a_bad_estimate() {
    use pendubot_control::excitation::{Excitation, ExcitationConfig};
    use pendubot_control::{EXCITE_MODE, Reason};
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/pendubot.toml");
    let c =
        pendubot_config::load(&path, &[], pendubot_config::ScheduleRequirement::Required).unwrap();
    let ec = ExcitationConfig {
        ts: c.ts(),
        ..ExcitationConfig::PAPER
    };
    let law = c.excite_law(Excitation::new(&ec, 7).unwrap(), c.torque_limit_nm());
    let mut calls = first();
    calls.extend(healthy());
    calls.push(Call::Read(Ok(Angles {
        phi1: f64::NAN,
        phi2: 0.0,
    })));
    calls.extend(STOP);
    let mut lp = ControlLoop::new(ExpectBoard::new(calls), law);
    let first = lp.period().unwrap();
    assert_eq!(first.out.mode, EXCITE_MODE);
    assert_eq!(
        first.out.jump.map(|j| j.reason),
        Some(Reason::ExcitationStart)
    );
    assert!(first.out.u.abs() <= c.torque_limit_nm() && first.out.u != 0.0);
    assert!(lp.period().unwrap().out.jump.is_none());
    assert!(matches!(lp.period(), Err(LoopFault::Estimate)));
    lp.board.done();
}
