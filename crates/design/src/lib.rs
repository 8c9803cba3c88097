//! Offline design of the controller's pieces (section III of the paper): the ZOH
//! discretization and discrete LQR behind κ_u and κ_r ([`lqr`]), and — in later modules — the
//! throw search and recording and the basin estimates.
//!
//! Nothing here runs in the real-time loop: these are tools whose results are written to the
//! configuration and loaded by the controller.

pub mod basins;
pub mod configured;
pub mod friction;
pub mod lqr;
pub mod observer;
pub mod robust;
pub mod throws;
pub mod tvlqr;
