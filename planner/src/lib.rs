//! PlaNet with decision-time costs: the recurrent state-space model ([`model`]), the sequence
//! replay that keeps episode boundaries ([`replay`]), the model trainer ([`trainer`]), the
//! CEM planner that adds the human-prior costs at decision time ([`cem`]), and the model
//! trainer's place in the learner role ([`algorithm`]).

pub mod algorithm;
pub mod cem;
pub mod model;
pub mod replay;
pub mod trainer;

pub use cem::{CemSettings, PlanningAgent};
pub use model::{Rssm, Sizes};
pub use replay::SequenceReplay;
pub use trainer::{ModelTrainer, TrainStats};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    #[error("model weights: {0}")]
    Weights(String),
    #[error(transparent)]
    Learner(#[from] armprior_learner::Error),
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
