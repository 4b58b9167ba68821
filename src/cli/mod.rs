//! The subcommands, one module each, and the config arguments they share.

pub mod agents;
#[cfg(feature = "torch")]
pub mod busbench;
pub mod eval;
pub mod logging;
pub mod metrics;
#[cfg(feature = "torch")]
pub mod planbench;
pub mod roles;
pub mod rollout;
pub mod run_folder;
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
use armprior_common::{
    Algo, Config, ControlMode, CostWeights, DeviceChoice, PlannerKind, Validated,
};

/// Arguments every command that builds the arm shares: a config file, then overrides.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// TOML config file; fields it leaves out keep their documented defaults (a config
    /// armprior saved, with its `config_version`, is read whole with the meaning it was saved
    /// with).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// `config` is a file armprior wrote (a run folder's), so one without `config_version` is
    /// from an older build and is migrated, not filled with today's defaults.
    #[arg(skip)]
    pub saved: bool,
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
    /// The share of SAC's updates over which the costs ramp in, overriding the config's
    /// `sac.cost_warmup` (default 0.4); `0` trains with fixed weights, as the paper did.
    #[arg(long, value_name = "F")]
    pub cost_warmup: Option<f64>,
    /// PlaNet's planner, overriding the config's `planet.search.planner`: `icem`, `cem` (plain CEM at
    /// the config's numbers) or `paper` (the paper's CEM: 10 iterations of 1000 candidates,
    /// top 100, from N(0, 1), horizon 12).
    #[arg(long, value_name = "icem|cem|paper")]
    pub planner: Option<PlannerChoice>,
    /// Where libtorch computes, overriding the config's `train.device`: `cpu`, `cuda` or
    /// `auto` (the GPU when libtorch can use one).
    #[arg(long, value_name = "cpu|cuda|auto")]
    pub device: Option<DeviceChoice>,
}

/// The `--planner` choices: a planner kind, or the paper's whole CEM setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlannerChoice {
    Kind(PlannerKind),
    Paper,
}

impl std::str::FromStr for PlannerChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "icem" => Ok(Self::Kind(PlannerKind::Icem)),
            "cem" => Ok(Self::Kind(PlannerKind::Cem)),
            "paper" => Ok(Self::Paper),
            other => Err(format!(
                "planner {other:?}: expected \"icem\", \"cem\" or \"paper\""
            )),
        }
    }
}

impl std::fmt::Display for PlannerChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Kind(PlannerKind::Icem) => "icem",
            Self::Kind(PlannerKind::Cem) => "cem",
            Self::Paper => "paper",
        })
    }
}

impl PlannerChoice {
    pub fn apply(self, planet: &mut armprior_common::PlanetConfig) {
        match self {
            Self::Kind(kind) => planet.search.planner = kind,
            Self::Paper => planet.use_paper_planner(),
        }
    }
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
        // PlaNet's budget defaults differ from SAC's, so --algo is known before the file is read.
        let mut config = match &self.config {
            Some(path) if self.saved => Config::read_saved(path)?,
            Some(path) => Config::read_for(path, self.algo)?,
            None => Config::defaults_for(self.algo.unwrap_or_default()),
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
        if let Some(warmup) = self.cost_warmup {
            config.sac.cost_warmup = warmup;
        }
        if let Some(planner) = self.planner {
            planner.apply(&mut config.planet);
        }
        if let Some(device) = self.device {
            config.train.device = device;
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
