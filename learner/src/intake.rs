//! The learner's intake: one transitions message decoded, validated and stored, with the
//! actor's sequence numbers checked for lost batches.

use std::collections::BTreeMap;

use armprior_bus::{self as bus, Reject, TransitionBatch};
use armprior_common::bounds::TransitionBounds;

use crate::checkpoint::Counters;

/// What one batch brought in.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ingested {
    /// Transitions stored (a batch past the step budget is cut).
    pub taken: u64,
    pub episodes: u64,
    pub successes: u64,
    pub returns: f64,
}

/// Decodes, validates (against the run's `bounds` too) and stores one transitions message:
/// the learner's whole intake path, public so the bus benchmark times exactly it. `store`
/// gets the validated batch and how many of its transitions fit the step budget. `acked`
/// maps each actor to one past its last sequence number; gaps count as lost batches.
pub fn ingest(
    bytes: &[u8],
    bounds: &TransitionBounds,
    store: &mut dyn FnMut(&TransitionBatch, usize),
    counters: &mut Counters,
    acked: &mut BTreeMap<String, u64>,
    budget: u64,
) -> Result<Ingested, Reject> {
    let batch: TransitionBatch = bus::decode(bytes)?;
    batch.validate_within(bounds)?;
    if let Some(&next) = acked.get(&batch.actor) {
        counters.batches_lost += batch.seq.saturating_sub(next);
    }
    acked.insert(batch.actor.clone(), batch.seq + 1);
    let room = budget.saturating_sub(counters.env_steps) as usize;
    let taken = batch.len().min(room);
    store(&batch, taken);
    counters.env_steps += taken as u64;
    let ingested = Ingested {
        taken: taken as u64,
        episodes: batch.episodes.len() as u64,
        successes: batch.episodes.iter().filter(|e| e.success).count() as u64,
        returns: batch.episodes.iter().map(|e| e.episode_return).sum(),
    };
    counters.episodes += ingested.episodes;
    counters.successes += ingested.successes;
    Ok(ingested)
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_bus::EpisodeSummary;
    use armprior_common::config::EnvConfig;
    use armprior_common::costs::CostWeights;
    use armprior_common::env::{ACTION_DIM, OBS_DIM};
    use armprior_common::transition::Transition;

    fn bounds() -> TransitionBounds {
        TransitionBounds::new(&EnvConfig::default(), &CostWeights::default())
    }

    fn transition(reward: f32) -> Transition {
        Transition {
            obs: [0.1; OBS_DIM],
            action: [0.0; ACTION_DIM],
            reward,
            next_obs: [0.2; OBS_DIM],
            terminated: false,
            truncated: false,
        }
    }

    fn batch(actor: &str, seq: u64, n: usize) -> Vec<u8> {
        let mut b = TransitionBatch::new(actor, seq);
        for _ in 0..n {
            b.push(&transition(0.5));
        }
        b.episodes.push(EpisodeSummary {
            seed: 1,
            steps: 3,
            episode_return: 0.25,
            success: true,
        });
        bus::encode(&b)
    }

    #[test]
    fn intake_cuts_at_the_budget_and_counts_gaps_as_lost() {
        let mut counters = Counters::default();
        let mut acked = BTreeMap::new();
        let mut stored = Vec::new();
        let mut store = |_: &TransitionBatch, n: usize| stored.push(n);
        // 32 + 32 transitions against a budget of 50: the second batch is cut to 18.
        ingest(
            &batch("a0", 0, 32),
            &bounds(),
            &mut store,
            &mut counters,
            &mut acked,
            50,
        )
        .unwrap();
        // seq 3 after seq 0: batches 1 and 2 were lost.
        let second = ingest(
            &batch("a0", 3, 32),
            &bounds(),
            &mut store,
            &mut counters,
            &mut acked,
            50,
        );
        assert_eq!(second.unwrap().taken, 18);
        assert_eq!(counters.env_steps, 50);
        assert_eq!(counters.batches_lost, 2);
        assert_eq!((counters.episodes, counters.successes), (2, 2));
        assert_eq!(acked["a0"], 4);
        let garbage = ingest(
            &[2, 9, 9],
            &bounds(),
            &mut store,
            &mut counters,
            &mut acked,
            50,
        );
        assert!(matches!(garbage, Err(Reject::Garbage(_))));
        assert_eq!(stored, vec![32, 18]);
    }

    #[test]
    fn a_reward_the_task_cannot_produce_is_refused_and_stores_nothing() {
        let mut forged = TransitionBatch::new("evil", 0);
        forged.push(&transition(1e30));
        let mut counters = Counters::default();
        let mut stored = 0;
        let result = ingest(
            &bus::encode(&forged),
            &bounds(),
            &mut |_, n| stored += n,
            &mut counters,
            &mut BTreeMap::new(),
            1000,
        );
        assert!(
            matches!(result, Err(Reject::BadValue(m)) if m.contains("beyond the task's bound"))
        );
        assert_eq!((stored, counters.env_steps), (0, 0));
    }
}
