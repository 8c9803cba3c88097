//! The record types the loop logs. All are `Copy` and of fixed size (strings are
//! `&'static str`), so pushing one never allocates.
//!
//! State order and units follow `pendubot-model`: x = [φ1, φ̇1, φ2, φ̇2] (rad, rad/s), φ1 from
//! upright, φ2 relative to link 1, torque in N·m, `t` in s since the run start.

use serde::{Deserialize, Serialize};

/// One period of the loop: estimate, measurement, command and supervisor state.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StateSample {
    /// Time since the run start, s.
    pub t: f64,
    /// Estimated state x̂ = [φ1, φ̇1, φ2, φ̇2].
    pub x_hat: [f64; 4],
    /// Measured [φ1, φ2], rad.
    pub phi_meas: [f64; 2],
    /// Commanded torque u, N·m.
    pub u: f64,
    /// Supervisor mode q.
    pub q: i8,
    /// Supervisor logic variable p.
    pub p: u8,
    /// Supervisor timer τ, s.
    pub tau: f64,
    /// V_u(x̂): Lyapunov function at the upright equilibrium.
    pub v_u: f64,
    /// V_r(x̂): Lyapunov function at rest.
    pub v_r: f64,
    /// W_r(x̂): energy relative to A_r.
    pub w_r: f64,
}

/// A jump of the hybrid supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ModeChange {
    /// Time since the run start, s.
    pub t: f64,
    /// Mode before the jump.
    #[serde(rename = "from")]
    pub from_q: i8,
    /// Mode after the jump.
    #[serde(rename = "to")]
    pub to_q: i8,
    /// Logic variable p after the jump.
    pub p: u8,
    /// Why it jumped.
    pub reason: &'static str,
}

/// Summary statistics of a duration, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Stats {
    /// Minimum.
    pub min: u64,
    /// Median.
    pub p50: u64,
    /// 99th percentile.
    pub p99: u64,
    /// Maximum.
    pub max: u64,
}

/// Timing of the loop over one window (about 1 s).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TimingSnapshot {
    /// Time since the run start at the end of the window, s.
    pub t: f64,
    /// Cycles run in the window.
    pub cycles: u64,
    /// Overruns in the window.
    pub overruns: u64,
    /// Deadlines skipped in the window.
    pub skipped: u64,
    /// Log records dropped since the start (the writer raises it to the count it knows of).
    pub drops: u64,
    /// Wake-up latency, ns.
    pub latency_ns: Stats,
    /// Compute time of the loop body, ns.
    pub compute_ns: Stats,
}

/// Severity of a [`LogEvent`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Level {
    /// Informational.
    Info,
    /// Something degraded; the run goes on.
    Warn,
    /// A fault.
    Error,
}

impl Level {
    /// The `foxglove.LogLevel` value (INFO = 2, WARNING = 3, ERROR = 4).
    pub fn foxglove(self) -> u8 {
        match self {
            Level::Info => 2,
            Level::Warn => 3,
            Level::Error => 4,
        }
    }

    /// The level of a `foxglove.LogLevel` value (DEBUG maps to Info, FATAL to Error).
    pub fn from_foxglove(v: u8) -> Option<Level> {
        match v {
            1 | 2 => Some(Level::Info),
            3 => Some(Level::Warn),
            4 | 5 => Some(Level::Error),
            _ => None,
        }
    }
}

/// A warning, fault or note from the loop, with one number attached.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogEvent {
    /// Time since the run start, s.
    pub t: f64,
    /// Severity.
    pub level: Level,
    /// What happened.
    pub message: &'static str,
    /// A value that goes with it (NaN if none); written after the message.
    pub value: f64,
}

/// A change of the daemon's (issue 21): a state transition, a command applied or refused, a
/// live parameter set; with who asked. `/pendubot/event`, and a `/log` line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DaemonEvent {
    /// Time since the run start, s.
    pub t: f64,
    /// `"state"` (a transition), `"refused"` (a command not allowed now), `"parameter"`.
    pub kind: &'static str,
    /// The state before (`"disarmed"`, `"armed"`, `"stopping"`, `"faulted"`).
    pub from: &'static str,
    /// The state after (the same as `from` for a refusal or a parameter).
    pub to: &'static str,
    /// The command (`"arm"`, `"swing-up"`, …, `"set"`), the fault or the live key.
    pub command: &'static str,
    /// Who asked: `"ctl"`, `"foxglove"`, `"start"` (`daemon.start`), `"loop"` (a fault, the
    /// excitation's end).
    pub source: &'static str,
    /// Why, or the goal armed.
    pub detail: &'static str,
    /// A value that goes with it (a parameter's new value; NaN if none).
    pub value: f64,
}

/// Anything the loop logs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Record {
    /// `/pendubot/state`.
    State(StateSample),
    /// `/pendubot/mode`.
    Mode(ModeChange),
    /// `/pendubot/timing`.
    Timing(TimingSnapshot),
    /// `/log`.
    Log(LogEvent),
    /// `/pendubot/event` (and a `/log` line).
    Event(DaemonEvent),
}

impl Record {
    /// The record's time since the run start, s.
    pub fn t(&self) -> f64 {
        match self {
            Record::State(s) => s.t,
            Record::Mode(m) => m.t,
            Record::Timing(t) => t.t,
            Record::Log(l) => l.t,
            Record::Event(e) => e.t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_are_small_enough_to_copy_through_a_queue() {
        // Fixed size, no heap: a regression guard against adding a String or Vec.
        assert!(
            std::mem::size_of::<Record>() <= 160,
            "{}",
            std::mem::size_of::<Record>()
        );
    }

    #[test]
    fn foxglove_levels_round_trip() {
        for l in [Level::Info, Level::Warn, Level::Error] {
            assert_eq!(Level::from_foxglove(l.foxglove()), Some(l));
        }
        assert_eq!(Level::from_foxglove(0), None);
    }
}
