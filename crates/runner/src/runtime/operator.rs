//! The daemon's state machine in the loop (issue 21): `disarmed`, `armed`, `stopping`,
//! `faulted` ([`DaemonState`]), the commands of the [`mailbox`](super::mailbox) applied at a
//! period boundary, and the latching of a fault.
//!
//! | state | command | becomes | refused when |
//! | --- | --- | --- | --- |
//! | disarmed | `arm`, `hold` | armed, κ_r at rest | — |
//! | disarmed | `swing-up` | armed, the swing-up | — |
//! | disarmed | `excite` | armed, the excitation | not at rest, no `[excite]` |
//! | armed | `swing-up`, `hold`, `excite` | armed, that goal | the law says why (a throw in progress, upright, an excitation running) |
//! | armed | `arm` | — | always: already armed |
//! | armed | `disarm` | disarmed (zero, amplifier off, this period) | — |
//! | faulted | `reset` | disarmed | not at rest (`V_r > c_r`) |
//! | faulted | `arm`, `swing-up`, `hold`, `excite` | — | always: `reset` first |
//! | any | `stop` | stopping: the safe stop, then the loop ends | — |
//! | any but stopping | `set` | the same, the parameter applied | the law says why |
//!
//! A safety-monitor trip or a non-finite estimate while armed latches `faulted` (the output
//! was zeroed and the amplifier disabled before the fault was seen; the loop runs on, observer
//! and log included); board, clock and timing faults still end the loop. An excitation that
//! ends disarms. Every transition, refusal and parameter is a [`DaemonEvent`] on
//! `/pendubot/event` (and `/log`) and in [`Shared`](super::Shared).
//!
//! Real-time contract: applying a command allocates nothing, locks nothing and makes no
//! system call (the mailbox is wait-free; the events are `Copy`).

use super::Runtime;
use super::mailbox::{Mailbox, PER_PERIOD, Reply, Request};
use crate::LoopFault;
use pendubot_control::Law;
use pendubot_control::operate::{Command, DaemonState, Goal, Param};
use pendubot_daq::Board;
use pendubot_log::{DaemonEvent, LogSink, Record};
use pendubot_planner::PlanSource;
use std::ops::ControlFlow;
use std::sync::atomic::Ordering;

/// The state machine and its mailbox.
#[derive(Debug)]
pub struct Operator {
    mailbox: Mailbox,
    state: DaemonState,
    start: Option<Goal>,
}

impl Operator {
    /// Disarmed, taking commands from `mailbox`; with `start_armed` (`daemon.start =
    /// "armed"`) the swing-up is armed before the first period.
    pub fn new(mailbox: Mailbox, start_armed: bool) -> Operator {
        Operator {
            mailbox,
            state: DaemonState::Disarmed,
            start: start_armed.then_some(Goal::SwingUp),
        }
    }

    /// The state.
    pub fn state(&self) -> DaemonState {
        self.state
    }
}

/// What a command does in `state`, on `law` and the safety monitor: the new state and the
/// detail logged with it, or the reason it is refused.
fn apply<L: Law>(
    state: DaemonState,
    command: Command,
    law: &mut L,
    safety: Option<&mut pendubot_control::safety::SafetyMonitor>,
) -> Result<(DaemonState, &'static str), &'static str> {
    use DaemonState::{Armed, Disarmed, Faulted, Stopping};
    let goal = match command {
        Command::Arm | Command::Hold => Some(Goal::Hold),
        Command::SwingUp => Some(Goal::SwingUp),
        Command::Excite => Some(Goal::Excite),
        _ => None,
    };
    match (state, command) {
        (_, Command::Stop) => Ok((Stopping, "the safe stop, then exit")),
        (Stopping, _) => Err("the daemon is stopping"),
        (_, Command::Set(Param::LiveStateRateHz(_))) => Ok((state, "applied by the live view")),
        (_, Command::Set(p)) => law.set_param(p).map(|()| (state, "")),
        (Faulted, Command::Reset) if !law.at_rest() => {
            Err("the arm is not at rest (V_r > c_r): reset needs it at rest")
        }
        (Faulted, Command::Reset) => {
            if let Some(m) = safety {
                m.reset();
            }
            Ok((Disarmed, "fault cleared"))
        }
        (_, Command::Reset) => Err("not faulted: nothing to reset"),
        (Faulted, Command::Disarm) => Ok((Faulted, "already at zero torque (faulted)")),
        (Faulted, _) => Err("faulted: reset first (it needs the arm at rest)"),
        (Disarmed, Command::Disarm) => Ok((Disarmed, "already disarmed")),
        (Armed, Command::Disarm) => Ok((Disarmed, "zero torque, amplifier off")),
        (Armed, Command::Arm) => Err("already armed: swing-up, hold, excite or disarm"),
        (Disarmed | Armed, _) => {
            let goal = goal.ok_or("not a command of the loop")?;
            law.start_goal(goal).map(|()| (Armed, goal.as_str()))
        }
    }
}

impl<B: Board, L: Law, S: LogSink, P: PlanSource> Runtime<B, L, S, P> {
    /// Takes the daemon's commands through `operator` (see the module docs); without one, the
    /// runtime drives the motor from the first period, as `pendubot sim` and the benches do.
    pub fn with_operator(mut self, operator: Operator) -> Self {
        self.shared
            .state
            .store(operator.state.as_u8(), Ordering::Relaxed);
        self.operator = Some(operator);
        self
    }

    /// The daemon's state (armed throughout without an operator).
    pub fn daemon_state(&self) -> DaemonState {
        self.operator
            .as_ref()
            .map_or(DaemonState::Armed, Operator::state)
    }

    fn event(&mut self, e: DaemonEvent) {
        self.push(Record::Event(e));
    }

    fn set_state(
        &mut self,
        t: f64,
        to: DaemonState,
        command: &'static str,
        src: &'static str,
        detail: &'static str,
    ) {
        let Some(op) = self.operator.as_mut() else {
            return;
        };
        let from = op.state;
        op.state = to;
        self.shared.state.store(to.as_u8(), Ordering::Relaxed);
        let goal = self.ctrl.law.goal().filter(|_| to.drives());
        self.shared
            .goal
            .store(goal.map_or(0, Goal::as_u8), Ordering::Relaxed);
        if from != to || to.drives() {
            self.event(DaemonEvent {
                t,
                kind: "state",
                from: from.as_str(),
                to: to.as_str(),
                command,
                source: src,
                detail,
                value: f64::NAN,
            });
        }
    }

    /// At a period boundary: the start goal, then at most [`PER_PERIOD`] requests, each
    /// answered; an excitation that ended disarms. `Break` when `stop` was asked for.
    pub(super) fn operate(&mut self, t: f64) -> ControlFlow<()> {
        let Some(op) = self.operator.as_mut() else {
            return ControlFlow::Continue(());
        };
        if let Some(goal) = op.start.take() {
            match self.ctrl.law.start_goal(goal) {
                Ok(()) => self.set_state(
                    t,
                    DaemonState::Armed,
                    "swing-up",
                    "start",
                    "daemon.start = armed",
                ),
                Err(why) => self.event(DaemonEvent {
                    t,
                    kind: "refused",
                    from: DaemonState::Disarmed.as_str(),
                    to: DaemonState::Disarmed.as_str(),
                    command: "swing-up",
                    source: "start",
                    detail: why,
                    value: f64::NAN,
                }),
            }
        }
        for _ in 0..PER_PERIOD {
            let Some(op) = self.operator.as_mut() else {
                break;
            };
            let Some(rq) = op.mailbox.take() else {
                break;
            };
            let from = op.state;
            if self.request(t, rq, from).is_break() {
                return ControlFlow::Break(());
            }
        }
        if self.daemon_state().drives() && self.ctrl.law.goal_done() {
            self.set_state(
                t,
                DaemonState::Disarmed,
                "excite",
                "loop",
                "excitation done",
            );
        }
        ControlFlow::Continue(())
    }

    fn request(&mut self, t: f64, rq: Request, from: DaemonState) -> ControlFlow<()> {
        let result = apply(
            from,
            rq.command,
            &mut self.ctrl.law,
            self.ctrl.safety.as_mut(),
        );
        let name = match rq.command {
            Command::Set(p) => p.key(),
            c => c.name(),
        };
        let to = match result {
            Ok((to, detail)) => {
                if let Command::Set(p) = rq.command {
                    self.event(DaemonEvent {
                        t,
                        kind: "parameter",
                        from: from.as_str(),
                        to: from.as_str(),
                        command: name,
                        source: rq.source,
                        detail,
                        value: p.value(),
                    });
                } else {
                    self.set_state(t, to, name, rq.source, detail);
                }
                to
            }
            Err(why) => {
                self.event(DaemonEvent {
                    t,
                    kind: "refused",
                    from: from.as_str(),
                    to: from.as_str(),
                    command: name,
                    source: rq.source,
                    detail: why,
                    value: f64::NAN,
                });
                from
            }
        };
        if let Some(op) = self.operator.as_mut() {
            op.mailbox.answer(Reply {
                id: rq.id,
                result: result.map(|(_, d)| d),
                state: to,
                t,
            });
        }
        if to == DaemonState::Stopping {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    }

    /// A fault of an armed period that the operator latches (the safety monitor, a non-finite
    /// estimate): `faulted`, the observer restarted after a non-finite estimate. False when
    /// the fault ends the loop (no operator, a board fault).
    pub(super) fn latch(&mut self, t: f64, f: &LoopFault<B::Error>) -> bool {
        if self.operator.is_none() {
            return false;
        }
        let what = match f {
            LoopFault::Safety(_) => "safety monitor tripped; output zeroed",
            LoopFault::Estimate => {
                self.ctrl.law.restart_observer();
                "non-finite estimate; output zeroed"
            }
            LoopFault::Board(_) => return false,
        };
        self.set_state(t, DaemonState::Faulted, "fault", "loop", what);
        true
    }
}
