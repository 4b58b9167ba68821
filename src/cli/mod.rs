//! The subcommands, one module each, and the config arguments they share.

pub mod agents;
#[cfg(feature = "torch")]
pub mod busbench;
pub mod eval;
pub mod metrics;
#[cfg(feature = "torch")]
pub mod planbench;
pub mod roles;
#[cfg(feature = "torch")]
pub mod sacbench;
pub mod secure;
pub mod simbench;
pub mod stop;
#[cfg(feature = "torch")]
pub mod train;

use std::path::PathBuf;

use anyhow::Context as _;
use armprior_common::config::SacVariant;
use armprior_common::{Algo, Config, ControlMode, CostWeights, Validated};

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
    /// Which SAC, overriding the config's `sac.variant`: `sac` (the paper's, with target
    /// critics) or `crossq`.
    #[arg(long, value_name = "sac|crossq")]
    pub sac_variant: Option<SacVariant>,
}

impl ConfigArgs {
    /// The config file (or the defaults), then the command-line overrides, validated once.
    pub fn resolve(&self) -> anyhow::Result<Validated<Config>> {
        self.resolve_with(|_| {})
    }

    /// The same with a command's own overrides applied last, before the one validation.
    pub fn resolve_with(
        &self,
        overrides: impl FnOnce(&mut Config),
    ) -> anyhow::Result<Validated<Config>> {
        let mut config = match &self.config {
            Some(path) => Config::read(path)?,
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
        if let Some(variant) = self.sac_variant {
            config.sac.variant = variant;
        }
        overrides(&mut config);
        config.validated().context("after command-line overrides")
    }
}

/// libtorch's intra-op threads for this process, and an allocator that keeps freed memory
/// (`armprior_learner::keep_freed_memory`); a build without libtorch has neither to set.
pub fn set_torch_threads(threads: i32) {
    #[cfg(feature = "torch")]
    {
        tch::set_num_threads(threads);
        armprior_learner::keep_freed_memory();
    }
    #[cfg(not(feature = "torch"))]
    let _ = threads;
}

/// The error of a command that needs libtorch in a build without it.
#[cfg(not(feature = "torch"))]
pub fn needs_torch(what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{what} needs libtorch, and this armprior was built without it \
         (--no-default-features): run ./scripts/setup.sh, then build with the default features \
         (cargo install --path .)"
    )
}

/// The arguments of a command this build cannot run (it needs libtorch): taken as they come,
/// so the command reports what is missing instead of a parse error.
#[cfg(not(feature = "torch"))]
#[derive(clap::Args, Debug)]
pub struct Unavailable {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true, hide = true)]
    pub args: Vec<String>,
}
