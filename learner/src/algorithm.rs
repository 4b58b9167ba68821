//! What the learner role trains: any [`Algorithm`] (SAC's networks and uniform replay, in the
//! `sac` crate; PlaNet's world model and sequence replay, in the `planner` crate), the
//! [`Schedule`] that tells the role when it updates and publishes, and the [`Stat`]s its
//! updates report.

use std::path::Path;

use armprior_bus::TransitionBatch;
use armprior_common::config::Algo;
use armprior_common::Config;
use rand_chacha::ChaCha8Rng;

use crate::checkpoint::Counters;
use crate::Result;

/// When an algorithm updates and publishes, from its config section.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Transitions before the first update.
    pub learning_starts: u64,
    /// Updates per transition taken in past `learning_starts`.
    pub update_to_data_ratio: f64,
    /// Weights go out every this many updates.
    pub weight_publish_period: u64,
}

impl Schedule {
    /// The updates a run of `steps` transitions takes in all: `update_to_data_ratio` for each
    /// transition past `learning_starts` (what [`crate::schedule::Scheduler`] owes, summed).
    pub fn updates_by(&self, steps: u64) -> u64 {
        (steps.saturating_sub(self.learning_starts) as f64 * self.update_to_data_ratio).floor()
            as u64
    }
}

/// How a learning-curve row shows a statistic over the updates since the row before.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Summary {
    /// Their mean.
    Mean,
    /// The largest, so a spike between rows shows (PlaNet's `grad_norm_max`).
    Max,
}

/// One update statistic: its learning-curve column (and live-metrics name) and its summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stat {
    pub name: &'static str,
    pub summary: Summary,
}

impl Stat {
    pub const fn mean(name: &'static str) -> Self {
        Self {
            name,
            summary: Summary::Mean,
        }
    }

    pub const fn max(name: &'static str) -> Self {
        Self {
            name,
            summary: Summary::Max,
        }
    }
}

/// The statistics of an update, without their values: an algorithm's curve columns, from the
/// same list its updates report, so the two cannot differ.
pub fn columns(statistics: Vec<(Stat, f64)>) -> Vec<Stat> {
    statistics.into_iter().map(|(stat, _)| stat).collect()
}

/// A learning algorithm as the learner role drives it: a replay, an update, weights to
/// publish and a checkpoint.
pub trait Algorithm: Sized {
    /// A fresh learner from the run's config.
    fn create(config: &Config) -> Result<Self>;
    /// The learner saved in checkpoint folder `dir`, whose counters are `counters`.
    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self>;
    fn algo(&self) -> Algo;
    /// When it updates and publishes, from its section of `config`.
    fn schedule(config: &Config) -> Schedule;
    /// Stores the first `n` transitions of a validated batch; the algorithm decides what
    /// `terminated` and `truncated` mean for its targets.
    fn push_batch(&mut self, batch: &TransitionBatch, n: usize);
    /// Transitions stored.
    fn buffer_len(&self) -> usize;
    /// One update; each of its statistics with its value.
    fn update(&mut self, rng: &mut ChaCha8Rng) -> Vec<(Stat, f64)>;
    /// Updates taken so far.
    fn updates(&self) -> u64;
    /// The statistics its updates report, in the learning curve's column order.
    fn stats(&self) -> Vec<Stat>;
    /// The weights message actors and evaluators take, encoded (the role seals it), naming
    /// the `learner` session that sends it; with the version it carries (the role publishes
    /// the versions it sent, which scorecards are checked against).
    fn weights_message(&self, learner: &str, env_steps: u64, last: bool) -> Result<(u64, Vec<u8>)>;
    /// Writes the learner's whole state (networks, optimisers, replay) into `dir`.
    fn save(&self, dir: &Path) -> Result<()>;
    /// Writes what `armprior eval --policy RUN_DIR` reads into the run folder `out`.
    fn export(&self, out: &Path) -> Result<()>;
}
