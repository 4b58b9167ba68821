//! PlaNet with decision-time costs: the recurrent state-space model ([`model`]), the sequence
//! replay that keeps episode boundaries ([`replay`]), the model trainer ([`trainer`]), the
//! search over action sequences (iCEM and the paper's CEM, [`search`]), the planning agent
//! that runs it on the model and adds the human-prior costs at decision time ([`agent`]),
//! and the model trainer's place in the learner role ([`algorithm`]).

pub mod agent;
pub mod algorithm;
pub mod model;
pub mod replay;
pub mod search;
pub mod trainer;

pub use agent::PlanningAgent;
pub use model::{Rssm, Sizes};
pub use replay::SequenceReplay;
pub use trainer::{ModelTrainer, TrainStats};

/// The learner role's error: PlaNet's model, trainer and planner fail with the same type
/// the role and SAC do, so nothing crossing the role's boundary is wrapped twice.
pub use armprior_learner::{Error, Result};
