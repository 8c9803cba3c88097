//! The discrete part of ξ = (x̂, q, p, τ) of section III-F: the logic variable q ([`Q`]), the
//! path p, their pair [`Mode`] with its names, and a jump's [`Reason`] (which set of eq. (9)'s
//! table fired) and [`Jump`]. Plain values: no state, no units; the logs and summaries carry
//! q and p as numbers and the reason as text. Used by the supervisor, the loop's records and
//! every tool that names a mode.

/// The logic variable q of section III-F (and q = 3, the planned throw of issue 14), with the
/// paper's values ([`Q::value`]; the logs and summaries carry the number).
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
            _ => None,
        }
    }
}

impl From<Q> for i8 {
    fn from(q: Q) -> i8 {
        q.value()
    }
}

impl PartialEq<i8> for Q {
    fn eq(&self, other: &i8) -> bool {
        self.value() == *other
    }
}

impl PartialOrd<i8> for Q {
    fn partial_cmp(&self, other: &i8) -> Option<std::cmp::Ordering> {
        self.value().partial_cmp(other)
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
    /// q ∈ {−3, −2, 0, 1, 2, 3}.
    pub q: Q,
    /// p ∈ {1, 2}.
    pub p: u8,
}

impl Mode {
    /// Recovery on path 1: the initial mode.
    pub const START: Mode = Mode {
        q: Q::Recovery,
        p: 1,
    };

    /// A human name for the mode: "catch upright", "throw r->u", …
    pub fn name(self) -> &'static str {
        match (self.q, self.p) {
            (Q::CatchUpright, _) => "catch upright (kappa_u)",
            (Q::CatchRest, _) => "catch rest (kappa_r)",
            (Q::Recovery, _) => "recovery (kappa_0)",
            (Q::ThrowFromSaddle, 1) => "throw ur->r",
            (Q::ThrowFromSaddle, _) => "throw ru->r",
            (Q::ThrowRToU, _) => "throw r->u",
            (Q::Planned, _) => "planned throw (alpha_plan)",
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
