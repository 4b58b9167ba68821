//! The Soft Actor-Critic learner on libtorch (tch): the replay buffer, the networks and one
//! flat update, and the export of the policy for the pure-Rust forward pass actors run.

pub mod replay;
pub mod sac;

pub use replay::{Batch, ReplayBuffer};
pub use sac::{Sac, UpdateStats};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
