//! The throw-and-catch hybrid controller of sections II and III of the paper, as plain structs
//! with `step` methods: no I/O, no allocation and no panics in `step`, so the same code runs in
//! the daemon's real-time loop, in `pendubot sim` and in the Monte Carlo tests.
//!
//! * [`laws`]: the local stabilizers κ_u, κ_r (section III-B), the bootstrap κ0 (III-D), and the
//!   partial feedback linearization with PD outer loop used to design throws (III-C, eq. 8).
//! * [`schedule`]: the throws α_r→u, α_ur→r, α_ru→r: nominal trajectories x*(τ), u*(τ) with a
//!   time-varying LQR gain K(τ), tracked in closed loop (or replayed open-loop as in the paper).
//! * [`excitation`]: the open-loop identification excitation of section III-A (it runs in the
//!   loop, so it lives here; the fit of θ from its logs is `pendubot-identify`), and
//!   [`excite`], that excitation with its observer as a loop law.
//! * [`law`]: the [`Law`] trait the one control path (`pendubot_runner::ControlLoop`) runs:
//!   [`Hybrid`] and [`Excite`].
//! * [`safety`]: the latching per-period safety monitor of the loop (`[safety]`).
//! * [`operate`]: the daemon's states, commands and live parameters (issue 21), and
//!   [`operate::Operated`], the daemon's law: the hybrid controller with `hold` and the
//!   excitation on command.
//! * [`observer`]: the nonlinear observer `x̂' = f(x̂, u) + L (y − ŷ)` (III-E).
//! * [`predictor`]: a bank of those observers over assumed loop delays, the delay learnt in
//!   the throws and the estimate predicted across it (issue 19, not in the paper).
//! * [`velocity_filter`]: the model-covered low-pass of the laws' velocity input (issue 19).
//! * [`supervisor`]: the logic variables q, p and the timer τ, the jump sets D_t, D_c, D_r and
//!   their update laws (III-F), and the output κ_c of eq. (9).
//!
//! State order, units and the angle-wrapping rule are those of `pendubot-model`.
#![cfg_attr(
    not(test),
    deny(clippy::unwrap_used, clippy::expect_used, clippy::panic)
)]

pub mod excitation;
pub mod excite;
pub mod law;
pub mod laws;
pub mod observer;
pub mod operate;
pub mod plan;
pub mod predictor;
pub mod safety;
pub mod schedule;
pub mod supervisor;
pub mod velocity_filter;

pub use excite::{EXCITE_MODE, Excite};
pub use law::{Estimate, Law};
pub use laws::{Bootstrap, FrictionCompensation, PdThrow, Pfl, Stabilizer};
pub use observer::Observer;
pub use plan::{Objective, Plan, PlanRules, PlannerConfig, PlannerSettings};
pub use schedule::{Schedule, Tracking};
pub use supervisor::{Hybrid, HybridParams, Jump, Mode, Output, Q, Reason, Sets};
