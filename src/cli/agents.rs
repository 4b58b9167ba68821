//! Which agent and which learner a run's roles use, from its `train.algo`: the one place the
//! CLI chooses between SAC and PlaNet.

use std::sync::atomic::AtomicBool;

use armprior_bus::{Agent, Keys, LearnerMetrics, SacAgent, Session};
use armprior_common::{Algo, Config, Validated};
use armprior_learner::{Counters, LearnerOptions, SacLearner};
use armprior_planner::algorithm::PlanetLearner;
use armprior_planner::PlanningAgent;

/// An exploring agent for actor `id`: SAC's stochastic policy, or the planner with
/// `planet.exploration_noise`, planning with the config's cost weights.
pub fn actor_agent(config: &Config, id: &str) -> Box<dyn Agent> {
    match config.train.algo {
        Algo::Sac => Box::new(SacAgent::new(
            "sac",
            true,
            armprior_actor::episode_seed(config.train.seed, id, u64::MAX - 1),
        )),
        Algo::Planet => Box::new(PlanningAgent::new(
            &config.planet,
            &config.env,
            config.costs,
            true,
        )),
    }
}

/// The agent an evaluator scores: SAC's deterministic policy, or the planner without noise.
pub fn evaluator_agent(config: &Config) -> Box<dyn Agent> {
    match config.train.algo {
        Algo::Sac => Box::new(SacAgent::new(
            armprior_evaluator::worker::sac_agent_name(config),
            false,
            0,
        )),
        Algo::Planet => Box::new(PlanningAgent::new(
            &config.planet,
            &config.env,
            config.costs,
            false,
        )),
    }
}

/// Runs the learner role of the run's algorithm: SAC's, or PlaNet's model trainer.
pub fn run_learner(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &LearnerOptions,
    stop: &AtomicBool,
    on_log: impl FnMut(&LearnerMetrics, Option<f64>),
) -> armprior_learner::Result<Counters> {
    match config.train.algo {
        Algo::Sac => {
            armprior_learner::role::run::<SacLearner>(session, keys, config, options, stop, on_log)
        }
        Algo::Planet => armprior_learner::role::run::<PlanetLearner>(
            session, keys, config, options, stop, on_log,
        ),
    }
}
