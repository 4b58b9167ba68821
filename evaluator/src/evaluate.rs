//! Run a policy once toward every grid target and collect trajectories, metrics and the row.

use armprior_common::kinematics::Vec2;
use armprior_common::{compute_metrics, Config, Metrics, Policy, ReachEnv, Trajectory};

use crate::scorecard::{MetricTable, Row};
use crate::Result;

/// One evaluation episode.
#[derive(Debug, Clone)]
pub struct Episode {
    pub target: Vec2,
    /// Reached the target within T steps.
    pub success: bool,
    /// Control steps taken.
    pub steps: u32,
    /// Sum of rewards (task reward minus the configured costs).
    pub episode_return: f64,
    pub trajectory: Trajectory,
    pub metrics: Metrics,
}

/// All episodes of one policy on one grid.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub agent: String,
    pub episodes: Vec<Episode>,
}

impl Evaluation {
    pub fn success_rate(&self) -> f64 {
        if self.episodes.is_empty() {
            return 0.0;
        }
        let reached = self.episodes.iter().filter(|e| e.success).count();
        reached as f64 / self.episodes.len() as f64
    }

    /// The scorecard row: every metric over all episodes, successful or not.
    pub fn row(&self) -> Row {
        Row {
            agent: self.agent.clone(),
            episodes: self.episodes.len(),
            success_rate: Some(self.success_rate()),
            metrics: MetricTable::summarise(self.episodes.iter().map(|e| &e.metrics)),
        }
    }
}

/// Run `policy` toward each of `targets`; episode i uses seed `seed + i`. `on_episode` is
/// called after each episode (for a progress display).
pub fn evaluate(
    config: &Config,
    policy: &mut dyn Policy,
    targets: &[Vec2],
    seed: u64,
    mut on_episode: impl FnMut(&Episode),
) -> Result<Evaluation> {
    let _span =
        tracing::info_span!("evaluate", agent = %policy.name(), targets = targets.len()).entered();
    let mut env = ReachEnv::new(config.env.clone(), config.costs);
    let dt = config.env.control_period;
    let capacity = config.env.episode_steps as usize + 1;
    let mut episodes = Vec::with_capacity(targets.len());
    for (i, &target) in targets.iter().enumerate() {
        let episode_seed = seed.wrapping_add(i as u64);
        let (mut obs, _) = env.reset_to(episode_seed, target)?;
        policy.reset(episode_seed);
        let mut trajectory = Trajectory::for_simulation(capacity);
        trajectory.push_observation(0.0, &obs);
        let mut episode_return = 0.0;
        let (success, steps) = loop {
            let step = env.step(&policy.act(&obs))?;
            obs = step.obs;
            episode_return += step.reward;
            trajectory.push_observation(f64::from(step.info.elapsed_steps) * dt, &obs);
            if step.terminated || step.truncated {
                break (step.terminated, step.info.elapsed_steps);
            }
        };
        let metrics = compute_metrics(&trajectory, target, &config.metrics)?;
        let episode = Episode {
            target,
            success,
            steps,
            episode_return,
            trajectory,
            metrics,
        };
        tracing::debug!(
            target = ?episode.target,
            success,
            steps,
            episode_return,
            "eval/episode"
        );
        on_episode(&episode);
        episodes.push(episode);
    }
    Ok(Evaluation {
        agent: policy.name(),
        episodes,
    })
}
