//! `pendubot board check` and `pendubot board calibrate-zero`: what a lab runs first on a new
//! rig (docs/hardware.md). Both open the board named by `board.kind` through the opener the
//! daemon uses (`pendubot_boards`) and never enable the amplifier; the tools themselves
//! are [`pendubot::board_check`].

use crate::common::ConfigArgs;
use anyhow::{Result, anyhow, bail};
use clap::Subcommand;
use pendubot::board_check::{ZeroOffsets, board_check, calibrate_zero};
use pendubot_boards::{self as boards, OpenedBoard, WithBoard};
use pendubot_config::{BoardKind, Config, ScheduleRequirement, update_file};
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

fn check<B: OpenedBoard>(board: &mut B, seconds: f64) -> Result<()> {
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

/// `board check` on whichever board was opened.
struct Check {
    seconds: f64,
}

impl WithBoard for Check {
    type Output = Result<()>;
    fn with<B: OpenedBoard>(self, mut board: B) -> Result<()> {
        check(&mut board, self.seconds)
    }
}

/// `board calibrate-zero` on whichever board was opened.
struct Calibrate;

impl WithBoard for Calibrate {
    type Output = Result<ZeroOffsets>;
    fn with<B: OpenedBoard>(self, mut board: B) -> Result<ZeroOffsets> {
        calibrate_zero(&mut board).map_err(|e| anyhow!("{e}"))
    }
}

/// Opens the board of `[board]` through the opener the daemon uses, and runs `tool` on it. A
/// board that cannot be opened is a refusal (exit 3), with the opener's message.
fn with_board<V: WithBoard>(c: &Config, tool: V) -> Result<V::Output> {
    boards::open(
        &c.board,
        &c.sim,
        c.ts(),
        Equilibrium::Rest.state(),
        Vec::new(),
        tool,
    )
    .map_err(|e| anyhow::Error::new(crate::common::Refused(e.to_string())))
}

pub fn run(cmd: &BoardCommand) -> Result<()> {
    match cmd {
        BoardCommand::Check { seconds, config } => {
            if !(*seconds > 0.0 && seconds.is_finite()) {
                return Err(crate::common::usage("--seconds must be positive"));
            }
            let c = config.load(ScheduleRequirement::Ignored)?;
            with_board(&c, Check { seconds: *seconds })?
        }
        BoardCommand::CalibrateZero { write, config } => {
            let c = config.load(ScheduleRequirement::Ignored)?;
            if c.board.kind() == BoardKind::Sim {
                bail!("board.kind = \"sim\": the simulated board needs no calibration")
            }
            let offsets = with_board(&c, Calibrate)??;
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
