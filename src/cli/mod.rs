//! The subcommands, one module each, and the config arguments they share.

pub mod agents;
pub mod busbench;
pub mod curve;
pub mod eval;
pub mod metrics;
pub mod planbench;
pub mod roles;
pub mod sacbench;
pub mod simbench;
pub mod train;

use std::path::PathBuf;

use anyhow::Context as _;
use armprior_common::{Algo, Config, ControlMode, CostWeights};

/// Arguments every command that builds the arm shares: a config file, then overrides.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// TOML config file; fields it leaves out keep their documented defaults.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Control mode, overriding the config's `env.control`.
    #[arg(long, value_name = "torque|velocity")]
    pub control: Option<ControlMode>,
    /// Cost weights, e.g. `energy=0.1,smoothness=0.5`, overriding the config's `[costs]`
    /// (SAC: in the training reward; PlaNet: in the planner's objective at decision time).
    #[arg(long, value_name = "NAME=W,...")]
    pub costs: Option<String>,
    /// Learning algorithm, overriding the config's `train.algo`.
    #[arg(long, value_name = "sac|planet")]
    pub algo: Option<Algo>,
}

impl ConfigArgs {
    /// The config file (or the defaults), then the command-line overrides, validated once.
    pub fn resolve(&self) -> anyhow::Result<Config> {
        let mut config = match &self.config {
            Some(path) => Config::load(path)?,
            None => Config::default(),
        };
        if let Some(control) = self.control {
            config.env.control = control;
        }
        if let Some(costs) = &self.costs {
            config.costs = CostWeights::parse(costs)?;
        }
        if let Some(algo) = self.algo {
            config.train.algo = algo;
        }
        config.validate().context("after command-line overrides")?;
        Ok(config)
    }
}
