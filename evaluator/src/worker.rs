//! The evaluator role: takes policy versions from the bus, scores each on the grid, publishes
//! the scorecard JSON on `armprior/<run>/scorecards/<policy_version>` and writes it into the
//! run folder (`scorecards/<policy_version>.json`).
//!
//! The learner publishes weights every few dozen updates; scoring every version would cost
//! more than training, so the worker scores the first version at or past each multiple of
//! `train.eval_period` environment steps (the learner publishes one exactly there) and the
//! run's last version. On the last one it also writes the final `scorecard.json` and
//! `scorecard.md` (the trained row beside the random and human rows), and `episodes.csv`
//! (every episode of that evaluation, as `armprior eval` writes it, so that two runs scored
//! on the same grid compare target by target), and returns.
//!
//! It scores with any [`Agent`]: SAC's deterministic policy, or PlaNet's planner without
//! exploration noise. A planning evaluator takes new decision-time cost weights from
//! `armprior/<run>/planner/costs` and scores the current model again with them at once, so
//! one Zenoh put shows the new weights' scorecard.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use armprior_agent::{Agent, ArmPolicy, WeightsUpdate};
use armprior_bus::{
    self as bus, EvaluatorMetrics, Keys, RejectCounts, ScorecardMessage, Session, Verify,
    JSON_SCHEMA,
};
use armprior_common::{Config, RandomPolicy, Validated};

use crate::error::io_error;
use crate::{evaluate, grid_targets, Evaluation, Result, Scorecard};

/// The scorecard row name of a trained SAC policy: the same whether the evaluator scores it
/// during a run or `armprior eval --policy RUN_DIR` scores it later.
pub fn sac_agent_name(config: &Config) -> String {
    armprior_common::policy_net::sac_agent_name(&config.costs)
}

/// A scored policy version: its card, and the evaluations it was made from (the trained
/// agent's, then the random policy's where scored beside it).
pub struct Scored {
    pub card: ScorecardMessage,
    pub evaluations: Vec<Evaluation>,
}

/// Scores `agent` (its current weights, acting without exploration) on the config's grid.
pub fn score(
    config: &Config,
    agent: &mut dyn Agent,
    update: WeightsUpdate,
    run: &str,
    with_random: bool,
) -> Result<Scored> {
    let (targets, _) = grid_targets(&config.env, &config.eval);
    let seed = config.train.seed;
    let mut policy = ArmPolicy { agent, arm: 0 };
    let trained = evaluate(config, &mut policy, &targets, seed, |_| {})?;
    let planner_costs = policy
        .agent
        .cost_weights()
        .map_or_else(|| "none".to_owned(), |w| w.label());
    let success_rate = trained.success_rate();
    let mut evaluations = vec![trained];
    if with_random {
        let mut random = RandomPolicy::new(seed);
        evaluations.push(evaluate(config, &mut random, &targets, seed, |_| {})?);
    }
    let card = ScorecardMessage {
        schema: JSON_SCHEMA,
        run: run.to_owned(),
        policy_version: update.version,
        env_steps: update.env_steps,
        last: update.last,
        planner_costs,
        success_rate,
        scorecard: Scorecard::with_human(evaluations.iter().map(Evaluation::row)),
    };
    Ok(Scored { card, evaluations })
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
/// is set: take the next version due (or a rescoring with new cost weights), score it,
/// publish the card and the evaluator's metrics, write the card into the run folder.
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
    let gate = bus::WeightsGate::watch(session, keys, verify)?;
    let weights = bus::subscribe_weights(session, keys, config.train.algo, 64)?;
    let costs = bus::subscribe(session, &keys.planner_costs(), 16)?;
    let _alive = bus::alive(session, keys, "evaluator", id)?;
    let metrics_key = keys.metrics("evaluator", id);
    if let Some(out) = out {
        let dir = out.join("scorecards");
        std::fs::create_dir_all(&dir).map_err(io_error(&dir))?;
    }
    let mut due = Due::new(gate, config.train.eval_period, id, refused_before);

    while !stop.load(Ordering::Relaxed) {
        let Some(update) = due.next(agent, &weights, &costs) else {
            continue;
        };
        let _span = tracing::info_span!("evaluation", version = update.version).entered();
        let Scored { card, evaluations } =
            match score(config, agent, update, keys.run(), update.last) {
                Ok(scored) => scored,
                Err(e) => {
                    due.rejected.bad_value += 1;
                    tracing::warn!("evaluator could not score version {}: {e}", update.version);
                    continue;
                }
            };
        due.scored += 1;
        bus::put_json_reliable(session, &keys.scorecard(card.policy_version), &card)?;
        let dropped = weights.dropped() + costs.dropped();
        bus::put_json(session, &metrics_key, &due.metrics(keys, &card, dropped));
        if let Some(out) = out {
            write_card(out, &card, &evaluations)?;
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

/// Which weights an evaluator scores next, and what it has scored and refused so far.
struct Due<'a> {
    gate: bus::WeightsGate,
    /// `train.eval_period`: the first version at or past each multiple is scored.
    period: u64,
    next_due: u64,
    /// The weights in use, rescored when new decision-time cost weights arrive.
    current: Option<WeightsUpdate>,
    id: &'a str,
    scored: u64,
    rejected: RejectCounts,
    refusals: bus::RefusalLog,
    cost_refusals: bus::RefusalLog,
}

impl<'a> Due<'a> {
    fn new(gate: bus::WeightsGate, period: u64, id: &'a str, refused_before: RejectCounts) -> Self {
        Self {
            gate,
            period,
            next_due: 0,
            current: None,
            id,
            scored: 0,
            rejected: refused_before,
            refusals: bus::RefusalLog::new("a weights message"),
            cost_refusals: bus::RefusalLog::new("cost weights"),
        }
    }

    /// The weights to score now, if any (waiting up to 100 ms for a message): the current
    /// ones again when new decision-time costs came in, else the newest weights message
    /// once applied, if it is due (or the run's last). A refused message is counted and
    /// changes nothing.
    fn next(
        &mut self,
        agent: &mut dyn Agent,
        weights: &bus::Inbox,
        costs: &bus::Inbox,
    ) -> Option<WeightsUpdate> {
        let new_costs = armprior_agent::take_cost_weights(
            costs,
            agent,
            &mut self.rejected,
            &mut self.cost_refusals,
            self.id,
        );
        if new_costs && self.current.is_some() {
            return self.current;
        }
        // Only the newest message matters: what queued up meanwhile is skipped.
        let (_, newest) = weights.newest(Duration::from_millis(100))?;
        let update = match agent.apply_weights(&newest, &mut self.gate) {
            Ok(update) => update,
            Err(refused) => {
                refused.count(&mut self.rejected);
                self.refusals.refused(self.id, &refused);
                return None;
            }
        };
        self.current = Some(update);
        if !update.last && update.env_steps < self.next_due {
            return None;
        }
        self.next_due = (update.env_steps / self.period + 1) * self.period;
        Some(update)
    }

    /// The evaluator's live metrics after scoring `card`.
    fn metrics(
        &self,
        keys: &Keys,
        card: &ScorecardMessage,
        inbox_dropped: u64,
    ) -> EvaluatorMetrics {
        EvaluatorMetrics {
            schema: JSON_SCHEMA,
            run: keys.run().to_owned(),
            role: "evaluator".into(),
            id: self.id.to_owned(),
            scored: self.scored,
            policy_version: card.policy_version,
            env_steps: card.env_steps,
            success_rate: card.success_rate,
            planner_costs: card.planner_costs.clone(),
            rejected: self.rejected,
            inbox_dropped,
        }
    }
}

/// `scorecards/<version>.json` (`<version>-<costs>.json` when scored with decision-time
/// costs) in the run folder, and on the run's last version the final scorecard and its
/// episodes.
fn write_card(out: &Path, card: &ScorecardMessage, evaluations: &[Evaluation]) -> Result<()> {
    let name = match card.planner_costs.as_str() {
        "none" => format!("{}.json", card.policy_version),
        costs => format!("{}-{costs}.json", card.policy_version),
    };
    let path: PathBuf = out.join("scorecards").join(name);
    std::fs::write(&path, serde_json::to_vec_pretty(card)?).map_err(io_error(&path))?;
    if card.last {
        write_final(out, &card.scorecard)?;
        let path = out.join("episodes.csv");
        let csv = armprior_common::evaluation::episodes_csv(evaluations)?;
        std::fs::write(&path, csv).map_err(io_error(&path))?;
    }
    Ok(())
}

/// `scorecard.json` and `scorecard.md` in the run folder.
pub fn write_final(out: &Path, card: &Scorecard) -> Result<()> {
    let json = out.join("scorecard.json");
    std::fs::write(&json, serde_json::to_string_pretty(card)? + "\n").map_err(io_error(&json))?;
    let md = out.join("scorecard.md");
    std::fs::write(&md, card.to_markdown()).map_err(io_error(&md))?;
    Ok(())
}
