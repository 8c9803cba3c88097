//! `pendubot plot LOG.mcap -o FIG.png`: the run as the paper's Figure 4 — three stacked panels
//! over time, φ1 (red), φ2 (blue) and the mode q (black), with every mode change marked by a
//! vertical line through all panels and labelled in the q panel.
//!
//! Angles are wrapped to (−π/2, 3π/2] for display, so that both upright (0) and hanging (π)
//! lie inside the axis (a line is broken where the wrapped angle jumps),
//! the estimate x̂ drawn solid and the measured angle drawn thin and light beneath it.
//!
//! Text uses DejaVu Sans compiled into the binary (`assets/fonts`, Bitstream Vera licence,
//! which permits redistribution), through plotters' `ab_glyph` feature with its `ttf` feature
//! off: plotters then has no way to look up system fonts, so the plot works identically on a
//! headless machine with no fonts installed.

use crate::log_cmd::open_log;
use anyhow::Result;
use clap::Args;
use pendubot::plot::{draw_log, register_font};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// The MCAP log.
    pub log: PathBuf,
    /// The PNG to write (its folder must exist).
    #[arg(short = 'o', long = "output", value_name = "FIG.png", value_parser = crate::output::png_file)]
    pub output: PathBuf,
    /// Image width, px (300…10000).
    #[arg(long, default_value_t = 1200, value_parser = clap::value_parser!(u32).range(300..=10_000))]
    pub width: u32,
    /// Image height, px (300…10000).
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=10_000))]
    pub height: u32,
    /// Read what precedes damage in a truncated file instead of failing.
    #[arg(long)]
    pub tolerant: bool,
    /// Also draw, in a right-hand column, the arm (tip trace, the pose at each mode change
    /// and at the end) and V_u, V_r, W_r: a still of the Foxglove layout.
    #[arg(long)]
    pub dashboard: bool,
}

pub fn run(args: &PlotArgs) -> Result<()> {
    let log = open_log(&args.log, args.tolerant)?;
    register_font()?;
    draw_log(
        &log,
        &args.output,
        (args.width, args.height),
        args.dashboard,
    )?;
    errln!(
        "wrote {} ({} states, {} mode changes)",
        args.output.display(),
        log.states.len(),
        log.modes.len()
    );
    Ok(())
}
