//! The library half of the `pendubot` command line: its plots ([`plot`]) and the interactive
//! board tools behind `pendubot board check` / `calibrate-zero` ([`board_check`]) and `board
//! wiring` ([`wiring`]), usable
//! without the binary (e.g. from a notebook's Rust kernel or another tool).

pub mod board_check;
pub mod plot;
pub mod wiring;
