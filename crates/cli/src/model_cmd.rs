//! `pendubot model linearize --at upright|rest|ur|ru [--json]`.

use crate::common::ConfigArgs;
use anyhow::Result;
use clap::Subcommand;
use pendubot_config::ScheduleRequirement;
use pendubot_model::Equilibrium;

#[derive(Subcommand, Debug)]
pub enum ModelCommand {
    /// The linearization ẋ = F (x − A) + G u at an equilibrium (eq. 4 at upright, eq. 5 at rest).
    Linearize {
        /// upright | rest | ur | ru
        #[arg(long, value_parser = crate::args::equilibrium)]
        at: Equilibrium,
        /// Print {"A": [[4x4]], "B": [4]} as JSON.
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        config: ConfigArgs,
    },
}

pub fn run(cmd: &ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Linearize { at, json, config } => {
            let eq = *at;
            let c = config.load(ScheduleRequirement::Ignored)?;
            let (f, g) = c.plant.linearize(eq);
            let a: Vec<Vec<f64>> = (0..4)
                .map(|i| (0..4).map(|j| f[(i, j)]).collect())
                .collect();
            let b: Vec<f64> = g.iter().copied().collect();
            if *json {
                outln!("{}", serde_json::json!({ "A": a, "B": b }));
            } else {
                outln!(
                    "linearization at A_{} = {:?} (state [φ1, φ̇1, φ2, φ̇2])",
                    eq.name(),
                    eq.state().as_slice()
                );
                outln!("F =");
                for row in &a {
                    outln!(
                        "  [{}]",
                        row.iter()
                            .map(|v| format!("{v:9.4}"))
                            .collect::<Vec<_>>()
                            .join(" ")
                    );
                }
                outln!(
                    "G = [{}]",
                    b.iter()
                        .map(|v| format!("{v:.4}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            Ok(())
        }
    }
}
