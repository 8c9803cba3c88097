//! The jump sets of section III-B, III-C and III-F: the constants [`Sets`], the throw sets
//! `S_r→u = {W_r ≤ c_r→u}` and `S_ur→r`, `S_ru→r` (`|W| ≤ c` in a box of half-width ρ around
//! the saddle), the catch sets `D_c` (`V ≤ c`) and the leaving sets `D_r` (`V ≥ ĉ`, τ ≥ τ_*),
//! and [`Hybrid::jump_with_plan`], the jump table of the [supervisor](super) in its priority
//! order. Energies in J-like units of θ, angles in rad, τ in s. Allocation-free; called by
//! [`Hybrid::step_elapsed`] every period and by the throw design's start sampling.

use super::Hybrid;
use super::mode::{Mode, Q, Reason};
use crate::plan::Plan;
use pendubot_model::{Equilibrium, State, Theta, delta};

/// The constants of the jump sets (section III-B, III-C; values of the paper in
/// `config/sets.toml`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sets {
    /// ĉ_u: leave κ_u when `V_u ≥ ĉ_u`.
    pub c_hat_u: f64,
    /// c_u: catch at `A_u` when `V_u ≤ c_u`.
    pub c_u: f64,
    /// ĉ_r: leave κ_r when `V_r ≥ ĉ_r`.
    pub c_hat_r: f64,
    /// c_r: catch at `A_r` when `V_r ≤ c_r`.
    pub c_r: f64,
    /// c_r→u: `S_r→u = {W_r ≤ c_r→u}`.
    pub c_r_to_u: f64,
    /// c_ur→r: `S_ur→r = {|W_ur| ≤ c_ur→r} ∩ box(A_ur, ρ_ur)`.
    pub c_ur_to_r: f64,
    /// c_ru→r: `S_ru→r = {|W_ru| ≤ c_ru→r} ∩ box(A_ru, ρ_ru)`.
    pub c_ru_to_r: f64,
    /// ρ_ur: half-width of the angle box around `A_ur`, rad.
    pub rho_ur: f64,
    /// ρ_ru: half-width of the angle box around `A_ru`, rad.
    pub rho_ru: f64,
    /// τ_r→u: time-out of α_r→u, s.
    pub tau_r_to_u: f64,
    /// τ_ur→r: time-out of α_ur→r, s.
    pub tau_ur_to_r: f64,
    /// τ_ru→r: time-out of α_ru→r, s.
    pub tau_ru_to_r: f64,
}

/// `x ∈ S_r→u = {W_r ≤ c}` (section III-C): the throw set of α_r→u. The one definition, used by
/// the supervisor and by the throw design's start sampling.
#[inline]
pub fn in_s_r_to_u(theta: &Theta, c: f64, x: &State) -> bool {
    theta.w_r(x) <= c
}

/// `x ∈ S = {|W| ≤ c} ∩ box(A, ρ)` at a saddle `A` (`A_ur`: `S_ur→r` with `W_ur`; `A_ru`:
/// `S_ru→r` with `W_ru`; see `docs/conventions.md`). The one definition, used by the supervisor
/// and by the throw design. Any other node: false.
#[inline]
pub fn in_saddle_set(theta: &Theta, at: Equilibrium, c: f64, rho: f64, x: &State) -> bool {
    let w = match at {
        Equilibrium::UpRest => theta.w_ur(x),
        Equilibrium::RestUp => theta.w_ru(x),
        _ => return false,
    };
    let d = delta(x, &at.state());
    w.abs() <= c && d[0].abs() <= rho && d[2].abs() <= rho
}

impl Hybrid {
    /// `x ∈ S_ur→r`.
    pub fn in_s_ur_to_r(&self, x: &State) -> bool {
        let s = &self.params.sets;
        in_saddle_set(
            &self.params.theta,
            Equilibrium::UpRest,
            s.c_ur_to_r,
            s.rho_ur,
            x,
        )
    }

    /// `x ∈ S_ru→r`.
    pub fn in_s_ru_to_r(&self, x: &State) -> bool {
        let s = &self.params.sets;
        in_saddle_set(
            &self.params.theta,
            Equilibrium::RestUp,
            s.c_ru_to_r,
            s.rho_ru,
            x,
        )
    }

    /// `x ∈ S_r→u`.
    pub fn in_s_r_to_u(&self, x: &State) -> bool {
        in_s_r_to_u(&self.params.theta, self.params.sets.c_r_to_u, x)
    }

    /// The jump (if any) from `mode` at `x̂` with timer `tau`: the sets D_t, D_c, D_r in the
    /// priority order of the module documentation.
    pub fn jump_from(&self, mode: Mode, x: &State, tau: f64) -> Option<(Mode, Reason)> {
        self.jump_with_plan(mode, x, tau, self.time(), None)
    }

    /// [`Hybrid::jump_from`] with the planner's latest plan at loop time `t`.
    pub fn jump_with_plan(
        &self,
        mode: Mode,
        x: &State,
        tau: f64,
        t: f64,
        plan: Option<&Plan>,
    ) -> Option<(Mode, Reason)> {
        let s = &self.params.sets;
        let v_u = self.params.kappa_u.v(x);
        let v_r = self.params.kappa_r.v(x);
        let p = mode.p;
        let planned = |x: &State| !self.hold && self.in_s_plan(x, t, plan);
        let recorded = !self.waits_for_plan(t, tau);
        match mode.q {
            Q::CatchUpright if v_u >= s.c_hat_u => {
                Some((Mode { q: Q::Recovery, p }, Reason::LeaveUpright))
            }
            Q::CatchRest if v_r >= s.c_hat_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::LeaveRest))
            }
            Q::Recovery if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::CatchRest | Q::Recovery if planned(x) => {
                Some((Mode { q: Q::Planned, p }, Reason::PlanEntry))
            }
            Q::Planned if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::Planned => self
                .plan_lost(x, t, tau, plan)
                .map(|why| (Mode { q: Q::Recovery, p }, why)),
            Q::CatchRest if recorded && !self.hold && self.in_s_r_to_u(x) => {
                Some((Mode { q: Q::ThrowRToU, p }, Reason::ThrowFromRest))
            }
            Q::ThrowRToU if v_u <= s.c_u => Some((
                Mode {
                    q: Q::CatchUpright,
                    p,
                },
                Reason::CatchUpright,
            )),
            Q::ThrowRToU if tau >= s.tau_r_to_u => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutRToU))
            }
            Q::ThrowFromSaddle if v_r <= s.c_r => {
                Some((Mode { q: Q::CatchRest, p }, Reason::CatchRest))
            }
            Q::ThrowFromSaddle if p == 1 && tau >= s.tau_ur_to_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutUrToR))
            }
            Q::ThrowFromSaddle if p == 2 && tau >= s.tau_ru_to_r => {
                Some((Mode { q: Q::Recovery, p }, Reason::TimeOutRuToR))
            }
            Q::Recovery if v_r <= s.c_r => Some((Mode { q: Q::CatchRest, p }, Reason::CatchRest)),
            Q::Recovery if recorded && self.in_s_ur_to_r(x) => Some((
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 1,
                },
                Reason::ThrowFromUr,
            )),
            Q::Recovery if recorded && self.in_s_ru_to_r(x) => Some((
                Mode {
                    q: Q::ThrowFromSaddle,
                    p: 2,
                },
                Reason::ThrowFromRu,
            )),
            _ => None,
        }
    }
}
