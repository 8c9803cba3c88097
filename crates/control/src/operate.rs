//! The daemon's operation (issue 21, not in the paper): its states ([`DaemonState`]), the
//! commands that reach the loop ([`Command`]), the goals an armed controller pursues
//! ([`Goal`]), the live parameters ([`Param`]), and [`Operated`], the daemon's law: the hybrid
//! controller, with `hold`, and the identification excitation on command.
//!
//! Plain values and one [`crate::Law`]: the state machine that applies commands at a period
//! boundary is the runtime's (`pendubot_runner::runtime::operator`), the transport is the
//! daemon's. Every name here is what `pendubot ctl`, the logs and the JSON replies carry.
//!
//! Real-time contract: nothing here allocates, does I/O or panics; [`Operated::start_goal`]
//! copies the excitation it starts from a template made at start-up.

use crate::law::{Estimate, Law};
use crate::{EXCITE_MODE, Excite, Hybrid, Mode, Output, Plan, Reason};
use nalgebra::Vector2;

/// The daemon's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum DaemonState {
    /// Zero torque and the amplifier off; the observer, the log and the live view run.
    Disarmed = 0,
    /// The controller runs towards its [`Goal`].
    Armed = 1,
    /// The safe stop, then the daemon exits.
    Stopping = 2,
    /// A fault (safety monitor, non-finite estimate) zeroed the output; latched until `reset`.
    Faulted = 3,
}

impl DaemonState {
    /// The state's name: `"disarmed"`, `"armed"`, `"stopping"`, `"faulted"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            DaemonState::Disarmed => "disarmed",
            DaemonState::Armed => "armed",
            DaemonState::Stopping => "stopping",
            DaemonState::Faulted => "faulted",
        }
    }

    /// The state of [`DaemonState::as_u8`]'s number.
    pub const fn from_u8(v: u8) -> Option<DaemonState> {
        match v {
            0 => Some(DaemonState::Disarmed),
            1 => Some(DaemonState::Armed),
            2 => Some(DaemonState::Stopping),
            3 => Some(DaemonState::Faulted),
            _ => None,
        }
    }

    /// Its number (for an atomic).
    pub const fn as_u8(self) -> u8 {
        self as u8
    }

    /// Whether the motor may be driven.
    pub const fn drives(self) -> bool {
        matches!(self, DaemonState::Armed)
    }
}

/// What an armed controller does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Goal {
    /// κ_r at rest: the supervisor starts no throw towards `A_u` (`arm`, `hold`).
    Hold = 1,
    /// The paper's swing-up (what the daemon did at start before issue 21).
    SwingUp = 2,
    /// The identification excitation of section III-A, under the safety monitor.
    Excite = 3,
}

impl Goal {
    /// `"hold"`, `"swing-up"`, `"excite"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Goal::Hold => "hold",
            Goal::SwingUp => "swing-up",
            Goal::Excite => "excite",
        }
    }

    /// The goal of [`Goal::as_u8`]'s number.
    pub const fn from_u8(v: u8) -> Option<Goal> {
        match v {
            1 => Some(Goal::Hold),
            2 => Some(Goal::SwingUp),
            3 => Some(Goal::Excite),
            _ => None,
        }
    }

    /// Its number (for an atomic; 0 is "none").
    pub const fn as_u8(self) -> u8 {
        self as u8
    }
}

/// A live parameter with its new value, validated as its TOML key is
/// (`pendubot_config::live`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Param {
    /// `planner.enabled`.
    PlannerEnabled(bool),
    /// `planner.max_misses`.
    PlannerMaxMisses(u32),
    /// `planner.backoff_s`.
    PlannerBackoffS(f64),
    /// `throw.family_retries`.
    FamilyRetries(u8),
    /// `live.state_rate_hz` (applied by the live view, outside the loop).
    LiveStateRateHz(f64),
}

impl Param {
    /// The TOML key.
    pub const fn key(self) -> &'static str {
        match self {
            Param::PlannerEnabled(_) => "planner.enabled",
            Param::PlannerMaxMisses(_) => "planner.max_misses",
            Param::PlannerBackoffS(_) => "planner.backoff_s",
            Param::FamilyRetries(_) => "throw.family_retries",
            Param::LiveStateRateHz(_) => "live.state_rate_hz",
        }
    }

    /// The value as a number (a boolean as 0 or 1).
    pub fn value(self) -> f64 {
        match self {
            Param::PlannerEnabled(b) => f64::from(u8::from(b)),
            Param::PlannerMaxMisses(n) => f64::from(n),
            Param::PlannerBackoffS(s) | Param::LiveStateRateHz(s) => s,
            Param::FamilyRetries(n) => f64::from(n),
        }
    }
}

/// A command to the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Amplifier on, κ_r holding at rest ([`Goal::Hold`]).
    Arm,
    /// Zero torque and the amplifier off within the period.
    Disarm,
    /// Arm and swing up ([`Goal::SwingUp`]).
    SwingUp,
    /// κ_r at rest ([`Goal::Hold`]); arms if disarmed.
    Hold,
    /// The identification excitation ([`Goal::Excite`]); arms if disarmed.
    Excite,
    /// The safe stop, then exit.
    Stop,
    /// Clears a fault (needs the arm at rest).
    Reset,
    /// Sets a live parameter.
    Set(Param),
}

impl Command {
    /// The commands by name, as `pendubot ctl` spells them (`status`, `get` and `set` are
    /// answered outside the loop).
    pub const NAMED: [(&'static str, Command); 7] = [
        ("arm", Command::Arm),
        ("disarm", Command::Disarm),
        ("swing-up", Command::SwingUp),
        ("hold", Command::Hold),
        ("excite", Command::Excite),
        ("stop", Command::Stop),
        ("reset", Command::Reset),
    ];

    /// The command named `name`.
    pub fn from_name(name: &str) -> Option<Command> {
        Command::NAMED
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, c)| *c)
    }

    /// The command's name (`"set"` for a parameter).
    pub fn name(self) -> &'static str {
        match self {
            Command::Set(_) => "set",
            c => Command::NAMED
                .iter()
                .find(|(_, k)| *k == c)
                .map_or("?", |(n, _)| n),
        }
    }
}

/// The daemon's law: the hybrid controller, its goal, and the excitation on command.
#[derive(Debug, Clone)]
pub struct Operated {
    hybrid: Hybrid,
    excite: Option<Excite>,
    running: Option<Excite>,
    driving: bool,
    goal: Goal,
}

impl Operated {
    /// `hybrid`, with `excite` as the template of each `excite` command (None: `excite` is
    /// refused). Disarmed until [`Law::start_goal`].
    pub fn new(hybrid: Hybrid, excite: Option<Excite>) -> Operated {
        Operated {
            hybrid,
            excite,
            running: None,
            driving: false,
            goal: Goal::Hold,
        }
    }

    /// The hybrid controller.
    pub fn hybrid(&self) -> &Hybrid {
        &self.hybrid
    }

    /// Whether an excitation runs.
    pub fn exciting(&self) -> bool {
        self.running.is_some()
    }
}

impl Law for Operated {
    #[inline]
    fn step(&mut self, y: Vector2<f64>, periods: u32, plan: Option<&Plan>) -> Output {
        self.driving = true;
        let Some(ex) = self.running.as_mut() else {
            return self.hybrid.step_elapsed(y, periods, plan);
        };
        // The hybrid's observer follows the excitation (and the loop time runs on).
        let seen = self.hybrid.observe_elapsed(y, periods);
        let mut out = ex.step(y, periods, None);
        self.hybrid.applied(out.u);
        if let Some(j) = out.jump.as_mut()
            && j.reason == Reason::ExcitationStart
        {
            j.from = seen.mode;
        }
        out
    }

    fn mode(&self) -> Mode {
        if self.running.is_some() {
            EXCITE_MODE
        } else {
            self.hybrid.mode()
        }
    }

    #[inline]
    fn estimate(&self) -> Option<Estimate> {
        let mut e = self.hybrid.estimate()?;
        e.wants_plan &= self.driving && self.running.is_none() && self.goal == Goal::SwingUp;
        Some(e)
    }

    fn observe(&mut self, y: Vector2<f64>, periods: u32) -> Output {
        if self.driving {
            self.driving = false;
            let from = self.mode();
            let was_exciting = self.running.take().is_some();
            self.hybrid.idle();
            let mut out = self.hybrid.observe_elapsed(y, periods);
            if was_exciting && let Some(j) = out.jump.as_mut() {
                j.from = from;
            }
            return out;
        }
        self.hybrid.observe_elapsed(y, periods)
    }

    fn start_goal(&mut self, goal: Goal) -> Result<(), &'static str> {
        let mode = self.hybrid.mode();
        if self.running.is_some() && self.driving {
            return Err("an excitation is running: disarm it first");
        }
        let in_throw = self.driving && mode.q.is_throw();
        match goal {
            Goal::Hold if in_throw => {
                return Err("a throw is in progress: wait for its catch, or disarm");
            }
            Goal::Hold if self.driving && mode.q.is_upright() => {
                return Err(
                    "the arm is caught upright: hold is kappa_r at rest; disarm lets it down",
                );
            }
            Goal::Excite if in_throw => {
                return Err("armed in a throw: the excitation starts from rest; disarm first");
            }
            Goal::Excite if self.driving && self.goal == Goal::SwingUp => {
                return Err("armed in a swing-up: the excitation starts from rest; disarm first");
            }
            Goal::Excite if !self.hybrid.at_rest() => {
                return Err("the arm is not at rest (V_r > c_r): the excitation starts from rest");
            }
            Goal::Excite => {
                let Some(template) = &self.excite else {
                    return Err("no excitation: [excite] is not valid for this configuration");
                };
                self.running = Some(template.clone());
            }
            Goal::Hold | Goal::SwingUp => {}
        }
        self.hybrid.set_hold(goal == Goal::Hold);
        if !self.driving && goal != Goal::Excite {
            self.hybrid.armed();
        }
        self.goal = goal;
        Ok(())
    }

    fn goal(&self) -> Option<Goal> {
        Some(self.goal)
    }

    fn goal_done(&self) -> bool {
        self.running.as_ref().is_some_and(Excite::is_finished)
    }

    fn at_rest(&self) -> bool {
        self.hybrid.at_rest()
    }

    fn restart_observer(&mut self) {
        self.hybrid.restart_observer();
    }

    fn set_param(&mut self, p: Param) -> Result<(), &'static str> {
        match p {
            Param::PlannerEnabled(on) => self.hybrid.set_planner_enabled(on),
            Param::PlannerMaxMisses(n) => {
                self.hybrid.set_plan_retry(Some(n), None);
                Ok(())
            }
            Param::PlannerBackoffS(s) => {
                self.hybrid.set_plan_retry(None, Some(s));
                Ok(())
            }
            Param::FamilyRetries(n) => {
                self.hybrid.set_family_retries(n);
                Ok(())
            }
            Param::LiveStateRateHz(_) => {
                Err("live.state_rate_hz is the live view's, not the loop's")
            }
        }
    }

    fn param(&self, key: &str) -> Option<f64> {
        let rules = self.hybrid.plan_rules();
        match key {
            "planner.enabled" => Some(f64::from(u8::from(self.hybrid.planner_enabled()))),
            "planner.max_misses" => rules.map(|r| f64::from(r.max_misses)),
            "planner.backoff_s" => rules.map(|r| r.backoff_s),
            "throw.family_retries" => Some(f64::from(self.hybrid.params().family_retries)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests;
