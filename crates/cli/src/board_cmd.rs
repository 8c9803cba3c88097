//! `pendubot board check` and `pendubot board calibrate-zero`: what a lab runs first on a new
//! rig (docs/hardware.md). Both open the board named by `board.kind` and never enable the
//! amplifier.

use crate::common::ConfigArgs;
use anyhow::{Result, anyhow, bail};
use clap::Subcommand;
use pendubot_config::{BoardKind, Config, ScheduleRequirement, update_file};
use pendubot_daq::check::{Describe, board_check, calibrate_zero};
use pendubot_daq::comedi::ComediBoard;
use pendubot_daq::quanser::QuanserBoard;
use pendubot_daq::sim::SimBoard;
use pendubot_model::Equilibrium;
use std::time::Duration;

#[derive(Subcommand, Debug)]
pub enum BoardCommand {
    /// Open the board, print the encoder angles live with the amplifier disabled, and report
    /// what is wired and what fails.
    Check {
        /// How long to print the angles, s.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        #[command(flatten)]
        config: ConfigArgs,
    },
    /// Record the encoder zero offsets with the arm hanging still at rest (A_r).
    CalibrateZero {
        /// Write them to board.joint1/2.zero_offset_counts in the main configuration file.
        #[arg(long)]
        write: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

fn check<B: pendubot_daq::Board + Describe>(board: &mut B, seconds: f64) -> Result<()> {
    let report = board_check(
        board,
        Duration::from_secs_f64(seconds),
        &mut std::io::stdout().lock(),
    )?;
    if report.ok() {
        Ok(())
    } else {
        bail!("the board check found a problem (see above)")
    }
}

/// Opens the Quanser board of `[board.quanser_hil]`.
fn open_quanser(c: &Config) -> Result<QuanserBoard> {
    let (bc, rig) = c.hardware()?;
    let hil = bc.quanser_hil.as_ref().ok_or_else(|| {
        anyhow!(
            "{}: key `board.quanser_hil`: missing",
            c.files.main.display()
        )
    })?;
    let period = Duration::from_micros(u64::from(c.rt.period_us));
    QuanserBoard::open(hil, &rig, period).map_err(|e| {
        anyhow::Error::new(crate::common::Refused(format!(
            "opening the Quanser board: {e}"
        )))
    })
}

/// Opens the comedi board of `[board.comedi]`.
fn open_comedi(c: &Config) -> Result<ComediBoard> {
    let (bc, rig) = c.hardware()?;
    let cc = bc
        .comedi
        .as_ref()
        .ok_or_else(|| anyhow!("{}: key `board.comedi`: missing", c.files.main.display()))?;
    ComediBoard::open(cc, &rig).map_err(|e| {
        anyhow::Error::new(crate::common::Refused(format!(
            "opening the comedi board: {e}"
        )))
    })
}

pub fn run(cmd: &BoardCommand) -> Result<()> {
    match cmd {
        BoardCommand::Check { seconds, config } => {
            if !(*seconds > 0.0 && seconds.is_finite()) {
                return Err(crate::common::usage("--seconds must be positive"));
            }
            let c = config.load(ScheduleRequirement::Ignored)?;
            match c.board.kind {
                BoardKind::Sim => {
                    let mut b = SimBoard::new(
                        c.sim.clone(),
                        c.ts(),
                        Equilibrium::Rest.state(),
                        Vec::new(),
                    )?;
                    check(&mut b, *seconds)
                }
                BoardKind::QuanserHil => {
                    let mut b = open_quanser(&c)?;
                    check(&mut b, *seconds)
                }
                BoardKind::Comedi => {
                    let mut b = open_comedi(&c)?;
                    check(&mut b, *seconds)
                }
            }
        }
        BoardCommand::CalibrateZero { write, config } => {
            let c = config.load(ScheduleRequirement::Ignored)?;
            let offsets = match c.board.kind {
                BoardKind::Sim => {
                    bail!("board.kind = \"sim\": the simulated board needs no calibration")
                }
                BoardKind::QuanserHil => {
                    let mut b = open_quanser(&c)?;
                    calibrate_zero(&mut b).map_err(|e| anyhow!("{e}"))?
                }
                BoardKind::Comedi => {
                    let mut b = open_comedi(&c)?;
                    calibrate_zero(&mut b).map_err(|e| anyhow!("{e}"))?
                }
            };
            {
                use std::io::Write;
                std::io::stdout()
                    .write_all(offsets.to_toml().as_bytes())
                    .map_err(|e| anyhow::Error::new(crate::common::StdoutError(e)))?;
            }
            if *write {
                update_file(
                    &c.files.main,
                    &[
                        (
                            "board.joint1.zero_offset_counts",
                            toml_edit::value(offsets.joint1),
                        ),
                        (
                            "board.joint2.zero_offset_counts",
                            toml_edit::value(offsets.joint2),
                        ),
                    ],
                )?;
                errln!("wrote the zero offsets to {}", c.files.main.display());
            }
            Ok(())
        }
    }
}
