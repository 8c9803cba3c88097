//! The daemon's state machine in-process, on the loop (issue 21): commands through the
//! mailbox at a period boundary, on the simulated board, with synthetic cycles (no clock, no
//! sleeping). The process tests of `pendubot ctl` are in `ctl`.

use std::ops::ControlFlow;

use pendubot_control::Law;
use pendubot_control::operate::{Command, DaemonState, Operated, Param};
use pendubot_daq::Board;
use pendubot_daq::sim::SimBoard;
use pendubot_log::{Record, RingSink};
use pendubot_model::Equilibrium;
use pendubot_planner::NoPlans;
use pendubot_rt::Cycle;
use pendubot_rt::alloc_count::{allocations_on_this_thread, is_installed};
use pendubot_runner::runtime::Operator;
use pendubot_runner::runtime::mailbox::{Post, Request, mailbox};
use pendubot_runner::{ControlLoop, Runtime};
use proptest::prelude::*;

use super::{Fixture, TS};

const PERIOD_NS: u64 = 500_000;

type Core = Runtime<SimBoard, Operated, RingSink, NoPlans>;

/// The daemon's law and loop on the simulated board at rest, disarmed, with its mailbox.
fn daemon(cfg: &pendubot_config::Config, start_armed: bool) -> (Core, Post, RingSink2) {
    let board = SimBoard::new(cfg.sim.clone(), TS, Equilibrium::Rest.state(), Vec::new()).unwrap();
    let ec = cfg.excitation_config(0.5);
    let ex = pendubot_control::excitation::Excitation::new(&ec, 1).unwrap();
    let excite = cfg.excite_law(ex, board.torque_limit_nm());
    let law = Operated::new(
        pendubot_control::Hybrid::new(cfg.hybrid_params().unwrap()),
        Some(excite),
    );
    let (sink, rx) = RingSink::with_capacity(1 << 17);
    let (post, mb) = mailbox(64);
    let core = Runtime::new(ControlLoop::new(board, law), NoPlans, sink, PERIOD_NS)
        .with_operator(Operator::new(mb, start_armed));
    (core, post, rx)
}

type RingSink2 = pendubot_log::RingReceiver;

fn cycle(k: u64) -> Cycle {
    Cycle {
        index: k,
        deadline_ns: k * PERIOD_NS,
        woke_ns: k * PERIOD_NS,
        wake_latency_ns: 0,
        prev_compute_ns: 0,
        window: None,
    }
}

/// One period of `core` at index `k`; whether the loop goes on.
fn step(core: &mut Core, k: u64) -> bool {
    core.cycle(&cycle(k), &mut |_, _| ControlFlow::Continue(()))
        .is_continue()
}

fn send(post: &mut Post, id: u64, command: Command) {
    post.send(Request {
        id,
        source: "test",
        command,
    })
    .unwrap();
}

/// The torque the simulated board applies and whether its amplifier is on, checked against
/// the daemon's state: only an armed daemon drives the motor.
fn check_safe(core: &Core) -> Result<(), String> {
    let b = &core.ctrl.board;
    let state = core.daemon_state();
    if state != DaemonState::Armed && (b.applied_torque() != 0.0 || b.amplifier_enabled()) {
        return Err(format!(
            "{state:?} with {} N·m applied, amplifier on: {}",
            b.applied_torque(),
            b.amplifier_enabled()
        ));
    }
    Ok(())
}

#[test]
fn disarmed_at_start_it_applies_no_torque_and_swing_up_arms_it() {
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (mut core, mut post, _rx) = daemon(&cfg, false);
    for k in 0..4000 {
        assert!(step(&mut core, k));
        check_safe(&core).unwrap();
        assert!(!core.ctrl.board.amplifier_enabled());
    }
    send(&mut post, 1, Command::SwingUp);
    assert!(step(&mut core, 4000));
    let r = post.reply().unwrap();
    assert_eq!(
        (r.id, r.result, r.state),
        (1, Ok("swing-up"), DaemonState::Armed)
    );
    assert!(core.ctrl.board.amplifier_enabled());
    // It throws within a few seconds.
    let thrown = (4001..12_000).any(|k| {
        step(&mut core, k);
        core.ctrl.law.mode().q.is_throw()
    });
    assert!(thrown);
    // Disarm: zero torque and the amplifier off in the period that took the command.
    send(&mut post, 2, Command::Disarm);
    assert!(step(&mut core, 12_000));
    assert_eq!(post.reply().unwrap().state, DaemonState::Disarmed);
    assert_eq!(core.ctrl.board.applied_torque(), 0.0);
    assert!(!core.ctrl.board.amplifier_enabled());
}

#[test]
fn refusals_name_their_reason_and_stop_ends_the_loop() {
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (mut core, mut post, mut rx) = daemon(&cfg, false);
    let mut k = 0;
    let mut ask = |core: &mut Core, post: &mut Post, c: Command| {
        send(post, k, c);
        let going = step(core, k);
        k += 1;
        (going, post.reply().unwrap())
    };
    let (_, r) = ask(&mut core, &mut post, Command::Reset);
    assert_eq!(r.result, Err("not faulted: nothing to reset"));
    let (_, r) = ask(&mut core, &mut post, Command::Arm);
    assert!(r.result.is_ok());
    let (_, r) = ask(&mut core, &mut post, Command::Arm);
    assert!(r.result.unwrap_err().contains("already armed"));
    let (_, r) = ask(
        &mut core,
        &mut post,
        Command::Set(Param::PlannerEnabled(true)),
    );
    assert!(r.result.is_ok() || r.result.unwrap_err().contains("restart"));
    let (_, r) = ask(&mut core, &mut post, Command::Set(Param::FamilyRetries(2)));
    assert!(r.result.is_ok());
    assert_eq!(core.ctrl.law.param("throw.family_retries"), Some(2.0));
    let (going, r) = ask(&mut core, &mut post, Command::Stop);
    assert!(!going);
    assert_eq!(r.state, DaemonState::Stopping);
    assert!(!core.ctrl.board.amplifier_enabled());
    // Every transition, refusal and parameter is an event.
    let events: Vec<_> = rx
        .try_iter()
        .filter_map(|e| match e.record {
            Record::Event(ev) => Some(ev),
            _ => None,
        })
        .collect();
    let kinds: Vec<(&str, &str)> = events.iter().map(|e| (e.kind, e.command)).collect();
    assert!(kinds.contains(&("refused", "reset")), "{kinds:?}");
    assert!(kinds.contains(&("state", "arm")), "{kinds:?}");
    assert!(
        kinds.contains(&("parameter", "throw.family_retries")),
        "{kinds:?}"
    );
    assert!(kinds.contains(&("state", "stop")), "{kinds:?}");
    assert!(events.iter().all(|e| e.source == "test"));
}

#[test]
fn a_safety_trip_latches_faulted_until_a_reset_at_rest() {
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (core, mut post, _rx) = daemon(&cfg, false);
    // A monitor that trips on the first real motion.
    let mon = pendubot_control::safety::SafetyMonitor::new(
        &pendubot_control::safety::SafetyConfig {
            max_joint_speed_rad_s: 200.0,
            speed_limit_rad_s: 0.5,
        },
        TS,
    )
    .unwrap();
    let mut core = {
        let mut c = core;
        c.ctrl.safety = Some(mon);
        c
    };
    send(&mut post, 1, Command::SwingUp);
    let mut k = 0;
    while core.daemon_state() != DaemonState::Faulted {
        assert!(step(&mut core, k), "the loop ended instead of latching");
        check_safe(&core).unwrap();
        k += 1;
        assert!(k < 20_000, "never tripped");
    }
    // Faulted: zero, amplifier off, commands refused but for disarm and reset.
    send(&mut post, 2, Command::SwingUp);
    step(&mut core, k);
    k += 1;
    let _ = post.reply();
    let r = post.reply().unwrap();
    assert!(r.result.unwrap_err().contains("reset first"));
    // Not at rest yet: refused with the reason.
    if !core.ctrl.law.at_rest() {
        send(&mut post, 9, Command::Reset);
        step(&mut core, k);
        k += 1;
        assert!(
            post.reply()
                .unwrap()
                .result
                .unwrap_err()
                .contains("not at rest")
        );
    }
    // Once the arm has come to rest (unpowered), the reset clears the fault.
    for _ in 0..240_000 {
        if core.ctrl.law.at_rest() {
            break;
        }
        step(&mut core, k);
        check_safe(&core).unwrap();
        k += 1;
    }
    assert!(core.ctrl.law.at_rest(), "not at rest after 120 s");
    send(&mut post, 3, Command::Reset);
    step(&mut core, k);
    assert_eq!(post.reply().unwrap().state, DaemonState::Disarmed);
}

#[test]
fn commands_in_flight_allocate_nothing_in_the_loop() {
    assert!(is_installed(), "the counting allocator is not installed");
    let _machine = super::shared();
    let f = Fixture::new();
    let cfg = f.load(&[]);
    let (mut core, mut post, _rx) = daemon(&cfg, false);
    for k in 0..200 {
        step(&mut core, k);
    }
    let script = [
        Command::Excite,
        Command::Disarm,
        Command::Arm,
        Command::Set(Param::PlannerBackoffS(3.0)),
        Command::SwingUp,
        Command::Hold,
        Command::Excite,
        Command::Reset,
        Command::Disarm,
        Command::SwingUp,
    ];
    let before = allocations_on_this_thread();
    for k in 200..8200u64 {
        if k % 400 == 0 {
            send(&mut post, k, script[(k / 400) as usize % script.len()]);
        }
        step(&mut core, k);
        while post.reply().is_some() {}
    }
    assert_eq!(allocations_on_this_thread() - before, 0);
}

/// A command, weighted towards the ones that move the arm.
fn any_command() -> impl Strategy<Value = Command> {
    prop_oneof![
        3 => Just(Command::SwingUp),
        2 => Just(Command::Arm),
        2 => Just(Command::Hold),
        2 => Just(Command::Excite),
        3 => Just(Command::Disarm),
        1 => Just(Command::Reset),
        1 => Just(Command::Set(Param::PlannerEnabled(false))),
        1 => Just(Command::Set(Param::FamilyRetries(0))),
        1 => Just(Command::Stop),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// 1000 random command sequences, each command some periods after the last: the torque
    /// is zero and the amplifier off whenever the daemon is not armed (a running excite is
    /// armed), and a disarm takes effect in the period that received it.
    #[test]
    fn random_commands_never_drive_the_motor_outside_armed(
        cmds in proptest::collection::vec((any_command(), 1u64..300), 1..12),
    ) {
        let cfg = config();
        let (mut core, mut post, _rx) = daemon(cfg, false);
        let mut k = 0;
        for (i, (c, gap)) in cmds.into_iter().enumerate() {
            send(&mut post, i as u64, c);
            for j in 0..gap {
                let going = step(&mut core, k);
                k += 1;
                if j == 0
                    && c == Command::Disarm
                    && post.reply().is_some_and(|r| r.result.is_ok())
                {
                    prop_assert!(!core.ctrl.board.amplifier_enabled());
                    prop_assert_eq!(core.ctrl.board.applied_torque(), 0.0);
                }
                while post.reply().is_some() {}
                if let Err(e) = check_safe(&core) {
                    return Err(TestCaseError::fail(e));
                }
                if !going {
                    prop_assert_eq!(c, Command::Stop);
                    prop_assert!(!core.ctrl.board.amplifier_enabled());
                    return Ok(());
                }
            }
        }
    }
}

/// The repository configuration, loaded once for the proptest's cases (the daemon reads
/// nothing from its files once loaded).
fn config() -> &'static pendubot_config::Config {
    static CFG: std::sync::OnceLock<pendubot_config::Config> = std::sync::OnceLock::new();
    CFG.get_or_init(|| Fixture::new().load(&[]))
}
