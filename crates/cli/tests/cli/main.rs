//! Integration tests of the `pendubot` command line, as one test binary (one link instead of
//! five): the helpers every module uses are in `common`.
//!
//! - `commands`: the contract of `sim`, `model`, `design lqr` and `board` (docs/cli.md);
//! - `bench`: `pendubot bench` on small N;
//! - `logs`: `identify`, `plot`, `log` and the Foxglove layout on logs `sim` writes;
//! - `hardening`: the regression tests of issue 13;
//! - `hardening2`: those of issue 23's command-line rows, and the proptest of usage errors;
//! - `board_check`: the interactive board tools on the stand-in HIL library;
//! - `wiring`: the wiring check on the stand-in HIL library, miswired three ways;
//! - `commission`: `pendubot commission` on a hidden simulated plant, killed and resumed;
//! - `commission_hil`: `pendubot commission` on the stand-in HIL card (confirmation, board lock,
//!   the amplifier only while the arm moves).

mod bench;
mod board_check;
mod commands;
mod commission;
mod commission_hil;
mod common;
mod config_ranges;
mod ctl;
mod hardening;
mod hardening2;
mod log_checks;
mod logs;
mod planner_budget;
mod protocols;
mod wiring;
