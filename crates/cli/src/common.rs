//! Options every command that reads the configuration shares.

use anyhow::Result;
use clap::Args;
use pendubot_config::{Config, Override, ScheduleRequirement};
use std::path::PathBuf;

/// `--config PATH` and `--set KEY=VALUE`.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// The main configuration file.
    #[arg(long, default_value = "config/pendubot.toml")]
    pub config: PathBuf,
    /// Override a configuration key (VALUE is TOML), e.g. --set sim.plant.theta4=0.19.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ConfigArgs {
    /// Loads and validates the configuration.
    pub fn load(&self, schedules: ScheduleRequirement) -> Result<Config> {
        let overrides = self
            .set
            .iter()
            .map(|s| Override::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(pendubot_config::load(&self.config, &overrides, schedules)?)
    }
}

/// A progress bar on stderr for long work (hidden when stderr is not a terminal).
pub fn progress_bar(len: u64, what: &str) -> indicatif::ProgressBar {
    let pb = indicatif::ProgressBar::new(len);
    pb.set_style(
        indicatif::ProgressStyle::with_template("{msg:>14} [{bar:40}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}
