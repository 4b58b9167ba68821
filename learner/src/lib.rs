//! The learner role and what it trains: the generic role loop ([`role`]) with its intake,
//! scheduling, learning curve and checkpoints, the [`Algorithm`] trait it drives, the libtorch
//! helpers every algorithm shares ([`adam`]), and Soft Actor-Critic ([`sac`]). PlaNet's model
//! trainer (the `planner` crate) is the other algorithm; it uses the role and the helpers, not
//! SAC.

pub mod adam;
pub mod algorithm;
pub mod checkpoint;
pub mod curve;
pub mod intake;
pub mod role;
pub mod sac;
pub mod schedule;

pub use algorithm::{Algorithm, Schedule};
pub use checkpoint::{read_counters, Counters};
pub use role::LearnerOptions;
pub use sac::{Batch, ReplayBuffer, Sac, SacLearner, UpdateStats};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// The training statistics went non-finite: the networks are broken.
    #[error("training diverged: {0}")]
    Diverged(String),
    #[error(transparent)]
    Bus(#[from] armprior_bus::Error),
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
    /// An error of an algorithm outside this crate (PlaNet's), kept whole with its source.
    #[error(transparent)]
    Algorithm(Box<dyn std::error::Error + Send + Sync>),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
