//! The Soft Actor-Critic learner on libtorch (tch): the replay buffer, the networks and one
//! flat update, the export of the policy for the pure-Rust forward pass actors run, and the
//! learner role that feeds it from the bus ([`role`]).

pub mod adam;
pub mod replay;
pub mod role;
pub mod sac;

pub use replay::{Batch, ReplayBuffer};
pub use sac::{Sac, UpdateStats};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("bus: {0}")]
    Bus(String),
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
