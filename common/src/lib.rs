//! The pure core of armprior: the reaching arm on rapier3d, the five human-prior costs, the
//! task reward, the movement metrics, the reference policies, the policy forward pass, the
//! grid evaluation, the scorecard tables, the learning curve's file and the typed config.
//! Nothing here does I/O beyond reading or writing, on request, the files it defines (a
//! config, a learning curve, a trajectory, a run's policy), reads a clock, or draws randomness
//! it was not seeded with; the bus is the `armprior-bus` crate.

// Index loops read like the matrix maths they implement (as in rapier itself).
#![allow(clippy::needless_range_loop)]

pub mod arm;
pub mod bounds;
pub mod config;
pub mod costs;
pub mod curve;
pub mod env;
pub mod error;
pub mod evaluation;
pub mod grid;
pub mod hash;
pub mod kinematics;
pub mod loss;
pub mod metrics;
pub mod policy;
pub mod policy_net;
pub mod scorecard;
pub mod seeds;
pub mod sparc;
pub mod trajectory;
pub mod transition;

pub use config::{
    Algo, Config, ControlMode, DeviceChoice, Plane, PlanetConfig, PlannerKind, SearchConfig,
    Validated,
};
pub use costs::{CostTerms, CostWeights, COST_NAMES};
pub use env::{Observation, ReachEnv, Step, ACTION_DIM, OBS_DIM};
pub use error::{Error, Result};
pub use metrics::{compute_metrics, Metrics, METRIC_NAMES};
pub use policy::{Policy, RandomPolicy, ScriptedPolicy};
pub use trajectory::Trajectory;

/// Degrees of freedom of the arm.
pub const N_JOINTS: usize = 3;
