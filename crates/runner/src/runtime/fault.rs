//! Why a run stopped, and the faults that stop it: typed, so that a board fault keeps its
//! `ErrorKind` and its source all the way to the daemon's exit.

use crate::LoopFault;
use pendubot_daq::{BoardError, ErrorKind};

/// Why the runtime stopped.
#[derive(Debug)]
pub enum Stop<E: std::error::Error + 'static> {
    /// A stop was asked for (a signal, [`crate::runtime::Shared::stop`], a command).
    Requested,
    /// The run's duration was reached.
    Duration,
    /// The caller's observer ended the run (e.g. a simulation that ran away).
    Observer,
    /// A fault; the output is zero and the amplifier off.
    Fault(Fault<E>),
}

impl<E: std::error::Error + 'static> Stop<E> {
    /// Whether this stop is a clean one (the daemon exits 0).
    pub fn is_clean(&self) -> bool {
        matches!(self, Stop::Requested | Stop::Duration | Stop::Observer)
    }
}

/// A fault that stopped the loop.
#[derive(Debug, thiserror::Error)]
pub enum Fault<E: std::error::Error + 'static> {
    /// The control period failed: the board, a non-finite estimate, the safety monitor.
    #[error(transparent)]
    Period(#[from] LoopFault<E>),
    /// Too many consecutive overruns.
    #[error("{count} consecutive overruns (rt.max_consecutive_overruns)")]
    Overruns {
        /// Overruns in a row.
        count: u32,
    },
    /// A gap of more than `rt.max_gap_ms` between two periods (the process was stopped, the
    /// machine froze): control does not resume on a stale estimate.
    #[error("stall: {:.1} ms between two periods (rt.max_gap_ms)", *gap_ns as f64 * 1e-6)]
    Stall {
        /// The gap, ns.
        gap_ns: u64,
    },
    /// The clock failed.
    #[error("clock failed: {0}")]
    Clock(#[source] pendubot_rt::ClockError),
    /// The loop panicked.
    #[error("the control loop panicked: {0}")]
    Panic(String),
}

impl<E: BoardError> Fault<E> {
    /// The kind of the fault: the board's own kind for a board error, else
    /// [`ErrorKind::Fault`].
    pub fn kind(&self) -> ErrorKind {
        match self {
            Fault::Period(f) => f.kind(),
            _ => ErrorKind::Fault,
        }
    }
}

impl<E: std::error::Error + 'static> Fault<E> {
    /// The fixed `/log` message of this fault (no allocation: pushed from the loop).
    pub fn log_message(&self) -> &'static str {
        match self {
            Fault::Period(LoopFault::Board(_)) => "fault: board error; output zeroed",
            Fault::Period(LoopFault::Estimate) => "fault: non-finite estimate; output zeroed",
            Fault::Period(LoopFault::Safety(_)) => "fault: safety monitor tripped; output zeroed",
            Fault::Overruns { .. } => "fault: too many consecutive overruns; output zeroed",
            Fault::Stall { .. } => {
                "fault: stall, a gap between periods above rt.max_gap_ms; output zeroed"
            }
            Fault::Clock(_) => "fault: clock failed; output zeroed",
            Fault::Panic(_) => "fault: the loop panicked; output zeroed",
        }
    }
}
