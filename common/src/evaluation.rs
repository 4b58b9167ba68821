//! Run a policy once toward every grid target and collect trajectories, metrics and the row.
//! Here in the core, not in the evaluator role's crate, so that whatever scores a policy
//! without the bus (the CLI's `eval`, the Python package's `armprior.evaluate`) scores it
//! the same way.

use crate::kinematics::Vec2;
use crate::scorecard::{MetricTable, Row};
use crate::{compute_metrics, Config, Metrics, Policy, ReachEnv, Result, Trajectory};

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

/// [`evaluate`] with the targets split into contiguous shares, one per policy in `policies`,
/// each share on its own thread. Episode i still uses seed `seed + i` and every policy is
/// reset per episode, so the result is the one sequential evaluation with `policies[0]`
/// would give (the policies must be equal: copies of one trained agent). `on_episode` is
/// called from the worker threads, one at a time.
pub fn evaluate_split(
    config: &Config,
    policies: &mut [Box<dyn Policy + Send>],
    targets: &[Vec2],
    seed: u64,
    on_episode: impl FnMut(&Episode) + Send,
) -> Result<Evaluation> {
    let Some(first) = policies.first() else {
        return Err(crate::Error::Evaluation(
            "an evaluation needs at least one policy".into(),
        ));
    };
    let agent = first.name();
    let share = targets.len().div_ceil(policies.len()).max(1);
    let on_episode = std::sync::Mutex::new(on_episode);
    let parts: Vec<Result<Evaluation>> = std::thread::scope(|scope| {
        let workers: Vec<_> = policies
            .iter_mut()
            .zip(targets.chunks(share))
            .enumerate()
            .map(|(w, (policy, chunk))| {
                let on_episode = &on_episode;
                let start = seed.wrapping_add((w * share) as u64);
                scope.spawn(move || {
                    evaluate(config, policy.as_mut(), chunk, start, |episode| {
                        // A poisoned lock only means another worker's progress display
                        // panicked; the episodes are still good.
                        let mut callback = on_episode.lock().unwrap_or_else(|e| e.into_inner());
                        (*callback)(episode);
                    })
                })
            })
            .collect();
        workers
            .into_iter()
            .map(|worker| {
                worker.join().unwrap_or_else(|_| {
                    Err(crate::Error::Evaluation(
                        "an evaluation worker panicked".into(),
                    ))
                })
            })
            .collect()
    });
    let mut episodes = Vec::with_capacity(targets.len());
    for part in parts {
        episodes.extend(part?.episodes);
    }
    Ok(Evaluation { agent, episodes })
}

/// `episodes.csv` of an evaluation: one row per agent and target, `episode` numbering them as
/// the trajectory files do, with every metric of that episode. The scorecard's means are over
/// these rows, and two policies scored on the same grid pair up by `episode` for per-target
/// comparisons. An absent metric (its column was not recorded) is an empty cell.
pub fn episodes_csv(evaluations: &[Evaluation]) -> Result<String> {
    let csv_error = |e: csv::Error| crate::Error::Csv(format!("writing episodes.csv: {e}"));
    let mut writer = csv::Writer::from_writer(Vec::new());
    let header = [
        "agent", "episode", "target_x", "target_y", "success", "steps", "return",
    ];
    writer
        .write_record(header.into_iter().chain(crate::METRIC_NAMES))
        .map_err(csv_error)?;
    for evaluation in evaluations {
        for (i, e) in evaluation.episodes.iter().enumerate() {
            let mut row = vec![
                evaluation.agent.clone(),
                i.to_string(),
                e.target[0].to_string(),
                e.target[1].to_string(),
                e.success.to_string(),
                e.steps.to_string(),
                e.episode_return.to_string(),
            ];
            row.extend(
                e.metrics
                    .as_array()
                    .iter()
                    .map(|m| m.map_or(String::new(), |v| v.to_string())),
            );
            writer.write_record(&row).map_err(csv_error)?;
        }
    }
    let bytes = writer
        .into_inner()
        .map_err(|e| crate::Error::Csv(format!("writing episodes.csv: {e}")))?;
    Ok(String::from_utf8(bytes).expect("the rows are UTF-8 strings"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RandomPolicy;

    #[test]
    fn a_split_evaluation_gives_the_episodes_of_the_sequential_one() {
        // The random policy reseeds from each episode's seed, so an episode's actions depend
        // only on its index: three workers over 10 targets (shares of 4, 4, 2) must give the
        // very episodes, in order, of one sequential run.
        let config = Config::default();
        let (targets, _) = crate::grid::grid_targets(&config.env, &config.eval);
        let targets = &targets[..10];
        let sequential = evaluate(&config, &mut RandomPolicy::new(0), targets, 5, |_| {}).unwrap();
        let mut policies: Vec<Box<dyn Policy + Send>> = (0..3)
            .map(|_| Box::new(RandomPolicy::new(0)) as Box<dyn Policy + Send>)
            .collect();
        let mut calls = 0;
        let split = evaluate_split(&config, &mut policies, targets, 5, |_| calls += 1).unwrap();
        assert_eq!(calls, 10);
        assert_eq!(split.agent, "random");
        let key = |e: &Episode| (e.target, e.success, e.steps, e.episode_return, e.metrics);
        let a: Vec<_> = sequential.episodes.iter().map(key).collect();
        let b: Vec<_> = split.episodes.iter().map(key).collect();
        assert_eq!(a, b);
    }
}
