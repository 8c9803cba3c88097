//! `pendubot design lqr|throws|basins`.

use crate::common::ConfigArgs;
use anyhow::{Context, Result};
use clap::Subcommand;
use pendubot_config::{ScheduleRequirement, float_array, float_matrix, update_file};
use pendubot_design::lqr::{LqrDesign, LqrWeights, design};
use pendubot_model::Equilibrium;

#[derive(Subcommand, Debug)]
pub enum DesignCommand {
    /// κ_u and κ_r by discrete LQR on the ZOH discretization (section III-B).
    Lqr {
        /// Print {"upright": {"K", "P"}, "rest": {...}} as JSON.
        #[arg(long)]
        json: bool,
        /// Write K and P into the gains file, keeping everything else in it.
        #[arg(long)]
        write: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

fn matrix_rows(d: &LqrDesign) -> [[f64; 4]; 4] {
    let mut m = [[0.0; 4]; 4];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = d.p[(i, j)];
        }
    }
    m
}

pub fn run(cmd: &DesignCommand) -> Result<()> {
    match cmd {
        DesignCommand::Lqr {
            json,
            write,
            config,
        } => {
            let c = config.load(ScheduleRequirement::Optional)?;
            let w = LqrWeights {
                q_diag: c.gains.lqr_q,
                r: c.gains.lqr_r,
                ts: c.ts(),
            };
            let up = design(&c.plant, Equilibrium::Upright, &w).context("designing κ_u")?;
            let rest = design(&c.plant, Equilibrium::Rest, &w).context("designing κ_r")?;
            if *json {
                let node = |d: &LqrDesign| serde_json::json!({ "K": d.k, "P": matrix_rows(d) });
                println!(
                    "{}",
                    serde_json::json!({ "upright": node(&up), "rest": node(&rest) })
                );
            } else {
                for (name, d) in [("κ_u (upright)", &up), ("κ_r (rest)", &rest)] {
                    println!(
                        "{name}: K = [{}]",
                        d.k.iter()
                            .map(|v| format!("{v:.4}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                    println!("  P =");
                    for row in matrix_rows(d) {
                        println!(
                            "    [{}]",
                            row.iter()
                                .map(|v| format!("{v:12.1}"))
                                .collect::<Vec<_>>()
                                .join(" ")
                        );
                    }
                    let mut moduli: Vec<f64> = d.poles.iter().map(|z| z.norm()).collect();
                    moduli.sort_by(f64::total_cmp);
                    println!(
                        "  closed-loop pole moduli: {}",
                        moduli
                            .iter()
                            .map(|v| format!("{v:.5}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
            }
            if *write {
                update_file(
                    &c.files.gains,
                    &[
                        ("upright.k", float_array(&up.k)),
                        ("upright.p", float_matrix(&matrix_rows(&up))),
                        ("rest.k", float_array(&rest.k)),
                        ("rest.p", float_matrix(&matrix_rows(&rest))),
                    ],
                )?;
                eprintln!(
                    "wrote K and P of κ_u and κ_r to {}",
                    c.files.gains.display()
                );
            }
            Ok(())
        }
    }
}
