//! The evaluator role: takes policy versions from the bus, scores each on the grid, publishes
//! the scorecard JSON on `armprior/<run>/scorecards/<policy_version>` and writes it into the
//! run folder (`scorecards/<policy_version>.json`).
//!
//! The learner publishes weights every few dozen updates; scoring every version would cost
//! more than training, so the worker scores the first version at or past each multiple of
//! `train.eval_period` environment steps (the learner publishes one exactly there) and the
//! run's last version. On the last one it also writes the final `scorecard.json` and
//! `scorecard.md` (the trained row beside the random and human rows) and returns.
//!
//! It scores with any [`Agent`]: SAC's deterministic policy, or PlaNet's planner without
//! exploration noise. A planning evaluator takes new decision-time cost weights from
//! `armprior/<run>/planner/costs` and scores the current model again with them at once, so
//! one Zenoh put shows the new weights' scorecard.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use armprior_bus::{
    self as bus, Agent, ArmPolicy, EvaluatorMetrics, Keys, RejectCounts, ScorecardMessage, Session,
    Verify, WeightsUpdate, JSON_SCHEMA,
};
use armprior_common::{Config, RandomPolicy, Validated};

use crate::error::io_error;
use crate::{evaluate, grid_targets, Result, Scorecard};

/// The scorecard row name of a trained SAC policy: the same whether the evaluator scores it
/// during a run or `armprior eval --policy RUN_DIR` scores it later.
pub fn sac_agent_name(config: &Config) -> String {
    armprior_common::policy_net::sac_agent_name(&config.costs)
}

/// Scores `agent` (its current weights, acting without exploration) on the config's grid.
pub fn score(
    config: &Config,
    agent: &mut dyn Agent,
    update: WeightsUpdate,
    run: &str,
    with_random: bool,
) -> Result<ScorecardMessage> {
    let (targets, _) = grid_targets(&config.env, &config.eval);
    let seed = config.train.seed;
    let mut policy = ArmPolicy { agent, arm: 0 };
    let trained = evaluate(config, &mut policy, &targets, seed, |_| {})?;
    let planner_costs = policy
        .agent
        .cost_weights()
        .map_or_else(|| "none".to_owned(), |w| w.label());
    let mut rows = vec![trained.row()];
    if with_random {
        let mut random = RandomPolicy::new(seed);
        rows.push(evaluate(config, &mut random, &targets, seed, |_| {})?.row());
    }
    Ok(ScorecardMessage {
        schema: JSON_SCHEMA,
        run: run.to_owned(),
        policy_version: update.version,
        env_steps: update.env_steps,
        last: update.last,
        planner_costs,
        success_rate: trained.success_rate(),
        scorecard: Scorecard::with_human(rows),
    })
}

/// Who an evaluator is and what it trusts.
#[derive(Debug, Clone, Copy)]
pub struct WorkerOptions<'a> {
    /// The run folder the scorecards are written into (none: only published).
    pub out: Option<&'a Path>,
    /// Id on the bus.
    pub id: &'a str,
    /// What weights must be signed with.
    pub verify: Verify,
    /// Messages refused before the evaluator began (replies to its config query), counted
    /// in its metrics with the rest.
    pub refused_before: RejectCounts,
}

/// Runs an evaluator with `agent` until the run's last policy is scored (returned) or `stop`
/// is set.
pub fn run(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    agent: &mut dyn Agent,
    options: WorkerOptions<'_>,
    stop: &AtomicBool,
) -> Result<Option<ScorecardMessage>> {
    let WorkerOptions {
        out,
        id,
        verify,
        refused_before,
    } = options;
    // Before the weights subscription, whose late-joiner cache answers at once.
    let mut gate = bus::WeightsGate::watch(session, keys, verify)?;
    let weights = bus::subscribe_weights(session, keys, config.train.algo, 64)?;
    let costs = bus::subscribe(session, &keys.planner_costs(), 16)?;
    let _alive = bus::alive(session, keys, "evaluator", id)?;
    let metrics_key = keys.metrics("evaluator", id);
    let period = config.train.eval_period;
    let mut next_due = 0u64;
    let mut rejected = refused_before;
    let mut scored = 0u64;
    let mut current: Option<WeightsUpdate> = None;
    let mut refusals = bus::RefusalLog::new("a weights message");
    let mut cost_refusals = bus::RefusalLog::new("cost weights");
    if let Some(out) = out {
        let dir = out.join("scorecards");
        std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    }

    while !stop.load(Ordering::Relaxed) {
        // New decision-time costs: score the current model again with them at once.
        let rescore = bus::take_cost_weights(&costs, agent, &mut rejected, &mut cost_refusals, id)
            && current.is_some();
        let update = if rescore {
            current.expect("rescoring needs a model")
        } else {
            // Only the newest message matters: what queued up meanwhile is skipped.
            let Some((_, newest)) = weights.newest(Duration::from_millis(100)) else {
                continue;
            };
            let update = match agent.apply_weights(&newest, &mut gate) {
                Ok(update) => update,
                Err(refused) => {
                    refused.count(&mut rejected);
                    refusals.refused(id, &refused);
                    continue;
                }
            };
            current = Some(update);
            if !update.last && update.env_steps < next_due {
                continue;
            }
            next_due = (update.env_steps / period + 1) * period;
            update
        };
        let _span = tracing::info_span!("evaluation", version = update.version).entered();
        let card = match score(config, agent, update, keys.run(), update.last) {
            Ok(card) => card,
            Err(e) => {
                rejected.bad_value += 1;
                tracing::warn!("evaluator could not score version {}: {e}", update.version);
                continue;
            }
        };
        scored += 1;
        bus::put_json_reliable(session, &keys.scorecard(card.policy_version), &card)?;
        let metrics = EvaluatorMetrics {
            schema: JSON_SCHEMA,
            run: keys.run().to_owned(),
            role: "evaluator".into(),
            id: id.to_owned(),
            scored,
            policy_version: card.policy_version,
            env_steps: card.env_steps,
            success_rate: card.success_rate,
            planner_costs: card.planner_costs.clone(),
            rejected,
            inbox_dropped: weights.dropped() + costs.dropped(),
        };
        bus::put_json(session, &metrics_key, &metrics);
        let json = serde_json::to_vec_pretty(&card)?;
        if let Some(out) = out {
            let name = match card.planner_costs.as_str() {
                "none" => format!("{}.json", card.policy_version),
                costs => format!("{}-{costs}.json", card.policy_version),
            };
            let path: PathBuf = out.join("scorecards").join(name);
            std::fs::write(&path, &json).map_err(io_error(&path))?;
            if card.last {
                write_final(out, &card.scorecard)?;
            }
        }
        tracing::info!(
            version = card.policy_version,
            env_steps = card.env_steps,
            success = card.success_rate,
            costs = %card.planner_costs,
            "scored"
        );
        if card.last {
            return Ok(Some(card));
        }
    }
    Ok(None)
}

/// `scorecard.json` and `scorecard.md` in the run folder.
pub fn write_final(out: &Path, card: &Scorecard) -> Result<()> {
    let json = out.join("scorecard.json");
    std::fs::write(&json, serde_json::to_string_pretty(card)? + "\n").map_err(io_error(&json))?;
    let md = out.join("scorecard.md");
    std::fs::write(&md, card.to_markdown()).map_err(io_error(&md))?;
    Ok(())
}
