//! `pendubot sim`: the hybrid controller on the simulated board (see docs/cli.md).

use crate::common::ConfigArgs;
use anyhow::Result;
use clap::Args;

#[derive(Args, Debug)]
pub struct SimArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
}

pub fn run(_args: &SimArgs) -> Result<()> {
    anyhow::bail!("pendubot sim is not wired yet")
}
