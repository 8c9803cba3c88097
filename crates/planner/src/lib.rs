//! The online trajectory planner of issue 14: clamped iLQR on the controller's model from the
//! estimate x̂ to the upright catch set ([`ilqr`]), driven in virtual time next to a simulated
//! loop ([`drive`]) or on its own thread next to the daemon's loop ([`handoff`]).
//!
//! The planner never runs in the loop. The loop only reads the latest complete plan, through
//! a triple buffer of preallocated plans: no lock, no allocation, no system call.

pub mod admission;
pub mod budget;
pub mod drive;
pub mod handoff;
pub mod ilqr;

pub use admission::{Admission, NoPlans, PlanSource, Planning};
pub use budget::{Budget, check_fits};
pub use drive::VirtualPlanner;
pub use ilqr::{Cycle, Planner, Target};
