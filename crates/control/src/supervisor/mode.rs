//! The discrete part of ξ = (x̂, q, p, τ) of section III-F: the logic variable q ([`Q`]), the
//! path p, their pair [`Mode`] with its names, and a jump's [`Reason`] (which set of eq. (9)'s
//! table fired) and [`Jump`]. Plain values: no state, no units; the logs and summaries carry
//! q and p as numbers and the reason as text. Used by the supervisor, the loop's records and
//! every tool that names a mode.

/// The logic variable q of section III-F (and q = 3, the planned throw of issue 14), with the
/// paper's values ([`Q::value`]; the logs and summaries carry the number), and q = 4, the
/// identification excitation, which is not a mode of the supervisor but of the loop that runs
/// [`crate::Excite`] instead of it.
///
/// Ask what a q is with [`Q::is_catch`], [`Q::is_throw`], … rather than by its number: the
/// signs follow the paper (catches negative, throws positive) but the excitation and the
/// planned throw are not the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(i8)]
pub enum Q {
    /// −3: caught at `A_u` by κ_u.
    CatchUpright = -3,
    /// −2: caught at `A_r` by κ_r.
    CatchRest = -2,
    /// 0: recovery by κ0.
    Recovery = 0,
    /// 1: a throw from node 1 of path p (α_ur→r for p = 1, α_ru→r for p = 2).
    ThrowFromSaddle = 1,
    /// 2: the throw α_r→u from node 2.
    ThrowRToU = 2,
    /// 3: the planned throw α_plan (not in the paper).
    Planned = 3,
    /// 4: the open-loop identification excitation of section III-A (not in the paper's
    /// supervisor; logs written before issue 20 carry it as q = 0, p = 0, see [`Mode::EXCITE`]).
    Excite = 4,
}

impl Q {
    /// The paper's number.
    pub const fn value(self) -> i8 {
        self as i8
    }

    /// The q of a number; None for a value the supervisor does not have.
    pub const fn from_value(q: i8) -> Option<Q> {
        match q {
            -3 => Some(Q::CatchUpright),
            -2 => Some(Q::CatchRest),
            0 => Some(Q::Recovery),
            1 => Some(Q::ThrowFromSaddle),
            2 => Some(Q::ThrowRToU),
            3 => Some(Q::Planned),
            4 => Some(Q::Excite),
            _ => None,
        }
    }

    /// A catch: κ_u at `A_u` (−3) or κ_r at `A_r` (−2).
    pub const fn is_catch(self) -> bool {
        matches!(self, Q::CatchUpright | Q::CatchRest)
    }

    /// A throw: a recorded one (1, 2) or the planned one (3).
    pub const fn is_throw(self) -> bool {
        matches!(self, Q::ThrowFromSaddle | Q::ThrowRToU | Q::Planned)
    }

    /// A recorded throw of the paper, α_ur→r, α_ru→r or α_r→u (1, 2): one of the families.
    pub const fn is_recorded_throw(self) -> bool {
        matches!(self, Q::ThrowFromSaddle | Q::ThrowRToU)
    }

    /// Recovery by κ0 (0).
    pub const fn is_recovery(self) -> bool {
        matches!(self, Q::Recovery)
    }

    /// The upright catch κ_u (−3): the goal of the swing-up.
    pub const fn is_upright(self) -> bool {
        matches!(self, Q::CatchUpright)
    }

    /// The planned throw α_plan (3).
    pub const fn is_planned(self) -> bool {
        matches!(self, Q::Planned)
    }

    /// The identification excitation (4).
    pub const fn is_excite(self) -> bool {
        matches!(self, Q::Excite)
    }
}

impl From<Q> for i8 {
    fn from(q: Q) -> i8 {
        q.value()
    }
}

impl std::fmt::Display for Q {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.value())
    }
}

/// The discrete part of ξ: the logic variables q and p.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Mode {
    /// q ∈ {−3, −2, 0, 1, 2, 3}, or 4 in the excitation.
    pub q: Q,
    /// p ∈ {1, 2}; 0 in the excitation, which has no path.
    pub p: u8,
}

impl Mode {
    /// Recovery on path 1: the initial mode.
    pub const START: Mode = Mode {
        q: Q::Recovery,
        p: 1,
    };

    /// The identification excitation (q = 4, p = 0), logged throughout an excite run.
    pub const EXCITE: Mode = Mode { q: Q::Excite, p: 0 };

    /// The mode a log or a summary carries as numbers; None for a pair no controller has
    /// (a damaged or foreign log). q = 0 with p = 0 is the excitation as logs written before
    /// issue 20 carry it: the supervisor's recovery always has a path, p ∈ {1, 2}.
    pub const fn from_values(q: i8, p: u8) -> Option<Mode> {
        match (Q::from_value(q), p) {
            (Some(Q::Recovery), 0) | (Some(Q::Excite), _) => Some(Mode::EXCITE),
            (Some(q), _) => Some(Mode { q, p }),
            (None, _) => None,
        }
    }

    /// The mode's name and its short symbol: the one table every tool names modes from.
    const fn names(self) -> (&'static str, &'static str) {
        match (self.q, self.p) {
            (Q::CatchUpright, _) => ("catch upright (kappa_u)", "κu"),
            (Q::CatchRest, _) => ("catch rest (kappa_r)", "κr"),
            (Q::Recovery, _) => ("recovery (kappa_0)", "κ0"),
            (Q::ThrowFromSaddle, 1) => ("throw ur->r", "ur→r"),
            (Q::ThrowFromSaddle, _) => ("throw ru->r", "ru→r"),
            (Q::ThrowRToU, _) => ("throw r->u", "r→u"),
            (Q::Planned, _) => ("planned throw (alpha_plan)", "plan"),
            (Q::Excite, _) => ("identification excitation", "excite"),
        }
    }

    /// A human name for the mode, in ASCII: "catch upright (kappa_u)", "throw r->u", … (the
    /// CLI's text, the daemon's STATUS and log lines).
    pub const fn name(self) -> &'static str {
        self.names().0
    }

    /// A short symbol for the mode, as the paper's figures label it: "κu", "r→u", "plan", …
    /// (plot labels).
    pub const fn symbol(self) -> &'static str {
        self.names().1
    }

    /// [`Mode::name`] of the numbers a log or a summary carries; "invalid mode" for a pair no
    /// controller has.
    pub const fn name_of(q: i8, p: u8) -> &'static str {
        match Mode::from_values(q, p) {
            Some(m) => m.name(),
            None => "invalid mode",
        }
    }

    /// [`Mode::symbol`] of the numbers a log or a summary carries; "?" for a pair no
    /// controller has.
    pub const fn symbol_of(q: i8, p: u8) -> &'static str {
        match Mode::from_values(q, p) {
            Some(m) => m.symbol(),
            None => "?",
        }
    }
}

/// Which set fired: a jump's reason as a value, printed in the paper's notation
/// ([`Reason::as_str`]; the logs and the JSON summaries carry that text).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reason {
    /// The first period: the observer starts at the measured angles.
    Start,
    /// `D_3^r`: V_u ≥ ĉ_u, κ_u is left.
    LeaveUpright,
    /// `D_2^r`: V_r ≥ ĉ_r, κ_r is left.
    LeaveRest,
    /// `S_r→u`: W_r ≤ c_r→u, α_r→u starts.
    ThrowFromRest,
    /// `D_3^c`: V_u ≤ c_u, caught by κ_u.
    CatchUpright,
    /// `D_2^c`: V_r ≤ c_r, caught by κ_r.
    CatchRest,
    /// τ ≥ τ_r→u: α_r→u timed out.
    TimeOutRToU,
    /// τ ≥ τ_ur→r: α_ur→r timed out.
    TimeOutUrToR,
    /// τ ≥ τ_ru→r: α_ru→r timed out.
    TimeOutRuToR,
    /// `S_ur→r`: α_ur→r starts.
    ThrowFromUr,
    /// `S_ru→r`: α_ru→r starts.
    ThrowFromRu,
    /// `S_plan`: the planned throw starts (issue 14).
    PlanEntry,
    /// The planned throw's plan went stale.
    PlanStale,
    /// The planned throw's tracking error left the funnel.
    PlanFunnel,
    /// τ ≥ τ_plan: the planned throw timed out.
    PlanTimeOut,
    /// The excitation of section III-A started (excite mode, no supervisor).
    ExcitationStart,
    /// The excitation ended; the output is zero from here on.
    ExcitationDone,
    /// The daemon was armed (issue 21): the supervisor runs from here on.
    Armed,
    /// The daemon was disarmed or faulted (issue 21): zero torque, back to recovery.
    Disarmed,
}

impl Reason {
    /// The reason in the paper's notation, e.g. `"D_c: V_u <= c_u"`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Reason::Start => "start",
            Reason::LeaveUpright => "D_r: V_u >= c^_u",
            Reason::LeaveRest => "D_r: V_r >= c^_r",
            Reason::ThrowFromRest => "D_t: W_r <= c_r->u",
            Reason::CatchUpright => "D_c: V_u <= c_u",
            Reason::CatchRest => "D_c: V_r <= c_r",
            Reason::TimeOutRToU => "D_r: tau >= tau_r->u",
            Reason::TimeOutUrToR => "D_r: tau >= tau_ur->r",
            Reason::TimeOutRuToR => "D_r: tau >= tau_ru->r",
            Reason::ThrowFromUr => "D_t: x in S_ur->r",
            Reason::ThrowFromRu => "D_t: x in S_ru->r",
            Reason::PlanEntry => "D_t: x in S_plan",
            Reason::PlanStale => "D_r: plan stale",
            Reason::PlanFunnel => "D_r: tracking error out of the funnel",
            Reason::PlanTimeOut => "D_r: tau >= tau_plan",
            Reason::ExcitationStart => "start: excitation",
            Reason::ExcitationDone => "excitation done: zero torque",
            Reason::Armed => "armed",
            Reason::Disarmed => "disarmed: zero torque",
        }
    }

    /// Whether it is a throw's time-out (a recorded throw's or the planned throw's τ).
    pub const fn is_time_out(self) -> bool {
        matches!(
            self,
            Reason::TimeOutRToU | Reason::TimeOutUrToR | Reason::TimeOutRuToR | Reason::PlanTimeOut
        )
    }
}

impl std::fmt::Display for Reason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A jump of the supervisor, with the set that fired.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// The mode before.
    pub from: Mode,
    /// The mode after.
    pub to: Mode,
    /// Which jump set fired.
    pub reason: Reason,
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Q; 7] = [
        Q::CatchUpright,
        Q::CatchRest,
        Q::Recovery,
        Q::ThrowFromSaddle,
        Q::ThrowRToU,
        Q::Planned,
        Q::Excite,
    ];

    #[test]
    fn every_q_reads_back_from_its_number_and_is_one_kind() {
        for q in ALL {
            assert_eq!(Q::from_value(q.value()), Some(q));
            let kinds = [q.is_catch(), q.is_throw(), q.is_recovery(), q.is_excite()];
            assert_eq!(kinds.iter().filter(|k| **k).count(), 1, "{q:?}");
        }
        assert_eq!(
            Q::from_value(-1),
            None,
            "q = −1 would be the catch at node 1"
        );
        assert!(Q::Planned.is_throw() && !Q::Planned.is_recorded_throw());
        assert!(Q::ThrowRToU.is_recorded_throw() && Q::ThrowFromSaddle.is_recorded_throw());
    }

    #[test]
    fn every_mode_has_its_own_name_and_symbol() {
        let modes: Vec<Mode> = ALL
            .iter()
            .flat_map(|&q| [Mode { q, p: 1 }, Mode { q, p: 2 }])
            .filter(|m| m.q != Q::Excite)
            .chain([Mode::EXCITE])
            .collect();
        let names: std::collections::HashSet<_> = modes.iter().map(|m| m.name()).collect();
        let symbols: std::collections::HashSet<_> = modes.iter().map(|m| m.symbol()).collect();
        // Only the throw from node 1 depends on p.
        assert_eq!(names.len(), 8);
        assert_eq!(symbols.len(), 8);
        assert_eq!(Mode::symbol_of(3, 1), "plan");
        assert_eq!(Mode::name_of(3, 1), "planned throw (alpha_plan)");
        assert_eq!(Mode::name_of(7, 1), "invalid mode");
        assert_eq!(Mode::symbol_of(-1, 1), "?");
    }

    #[test]
    fn the_excitation_reads_the_same_from_new_and_old_logs() {
        assert_eq!(Mode::from_values(4, 0), Some(Mode::EXCITE));
        // Before issue 20 the excitation was logged as q = 0, p = 0.
        assert_eq!(Mode::from_values(0, 0), Some(Mode::EXCITE));
        assert_eq!(Mode::name_of(0, 0), "identification excitation");
        // Recovery always has a path.
        assert_eq!(Mode::from_values(0, 1), Some(Mode::START));
        assert_eq!(Mode::symbol_of(0, 2), "κ0");
    }
}
