//! Which agent and which learner a run's roles use, from its `train.algo`: the one place the
//! CLI chooses between SAC and PlaNet.

use armprior_agent::{Agent, SacAgent};
use armprior_common::{Algo, Config};
#[cfg(feature = "torch")]
use {
    armprior_bus::{Keys, LearnerMetrics, Session},
    armprior_common::Validated,
    armprior_learner::{Counters, LearnerOptions},
    armprior_planner::algorithm::PlanetLearner,
    armprior_planner::PlanningAgent,
    armprior_sac::SacLearner,
    std::sync::atomic::AtomicBool,
};

/// An exploring agent for actor `id`: SAC's stochastic policy, or the planner with
/// `planet.train.exploration_noise`, planning with the config's cost weights.
pub fn actor_agent(config: &Config, id: &str) -> anyhow::Result<Box<dyn Agent>> {
    Ok(match config.train.algo {
        Algo::Sac => Box::new(SacAgent::new(
            "sac",
            true,
            armprior_actor::episode_seed(config.train.seed, id, armprior_actor::POLICY_EPISODE),
        )),
        Algo::Planet => planning_agent(config, true)?,
    })
}

/// The agent an evaluator scores: SAC's deterministic policy, or the planner without noise.
pub fn evaluator_agent(config: &Config) -> anyhow::Result<Box<dyn Agent>> {
    Ok(match config.train.algo {
        Algo::Sac => Box::new(SacAgent::new(
            armprior_evaluator::worker::sac_agent_name(config),
            false,
            0,
        )),
        Algo::Planet => planning_agent(config, false)?,
    })
}

/// PlaNet's planner over libtorch, exploring or not.
fn planning_agent(config: &Config, explore: bool) -> anyhow::Result<Box<dyn Agent>> {
    #[cfg(feature = "torch")]
    return Ok(Box::new(PlanningAgent::new(
        &config.planet,
        &config.env,
        config.costs,
        explore,
        armprior_learner::device::resolve(config.train.device)?,
    )));
    #[cfg(not(feature = "torch"))]
    {
        let _ = (config, explore);
        Err(super::needs_torch("planning for a PlaNet run"))
    }
}

/// Runs the learner role of the run's algorithm: SAC's, or PlaNet's model trainer.
#[cfg(feature = "torch")]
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
