//! The library half of the `pendubot` command line: its plots ([`plot`]), usable without the
//! binary (e.g. from a notebook's Rust kernel or another tool).

pub mod plot;
