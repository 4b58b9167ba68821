//! Evaluators: score a policy on a grid of test targets and report the result as a scorecard
//! in the layout of the paper's Table 1 (`[min, max] ~ mean` per metric), beside the human
//! reference row, with the trajectories and a plot of the end-effector paths; and the
//! evaluator role that scores every policy version a run publishes ([`worker`]).

pub mod error;
pub mod plot;
pub mod worker;

pub use armprior_bus::ScorecardMessage;
/// The grid and its evaluation live in the pure core, so they serve without the bus too.
pub use armprior_common::evaluation::{evaluate, evaluate_split, Episode, Evaluation};
pub use armprior_common::grid::{grid_targets, GridSpec};
/// The scorecard tables live in the pure core, so the bus's scorecard message can carry them.
pub use armprior_common::scorecard::{self, MetricTable, Row, Scorecard, Stat};
pub use error::{Error, Result};
pub use worker::sac_agent_name;
