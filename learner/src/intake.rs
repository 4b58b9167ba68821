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

/// What the intake holds every batch to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checks {
    /// The values the run's task can produce.
    pub values: TransitionBounds,
    /// The largest sequence gap a real actor can leave: it never has more than
    /// `bus.max_in_flight` transitions (so batches) unacknowledged.
    pub max_gap: u64,
}

impl Checks {
    pub fn new(config: &armprior_common::Config) -> Self {
        Self {
            values: TransitionBounds::new(&config.env, &config.costs),
            max_gap: config.bus.max_in_flight,
        }
    }
}

/// Decodes, validates (against `checks` too) and stores one transitions message: the
/// learner's whole intake path, public so the bus benchmark times exactly it. `store` gets
/// the validated batch and how many of its transitions fit the step budget. `acked` maps each
/// actor to one past its last sequence number. A gap counts as lost batches; a gap larger
/// than any real actor leaves, or a sequence number going backwards (other than a restart at
/// 0), is refused, so a forged number cannot corrupt the counters or the flow control.
pub fn ingest(
    bytes: &[u8],
    checks: &Checks,
    store: &mut dyn FnMut(&TransitionBatch, usize),
    counters: &mut Counters,
    acked: &mut BTreeMap<String, u64>,
    budget: u64,
) -> Result<Ingested, Reject> {
    let batch: TransitionBatch = bus::decode(bytes)?;
    batch.validate_within(&checks.values)?;
    let lost = match acked.get(&batch.actor) {
        None => 0,
        // An actor restarted under the same id starts again at 0.
        Some(_) if batch.seq == 0 => 0,
        Some(&next) if batch.seq < next => {
            return Err(Reject::Stale {
                incoming: batch.seq,
                current: next,
            })
        }
        Some(&next) if batch.seq - next > checks.max_gap => {
            return Err(Reject::BadValue(format!(
                "sequence number {} after {next}: a gap no actor within the flow-control \
                 window of {} leaves",
                batch.seq, checks.max_gap
            )))
        }
        Some(&next) => batch.seq - next,
    };
    counters.batches_lost += lost;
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

    fn bounds() -> Checks {
        Checks {
            values: TransitionBounds::new(&EnvConfig::default(), &CostWeights::default()),
            max_gap: 256,
        }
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
    fn forged_and_replayed_sequence_numbers_are_refused_and_a_restart_starts_afresh() {
        let mut counters = Counters::default();
        let mut acked = BTreeMap::new();
        let take = |bytes: &[u8], counters: &mut Counters, acked: &mut BTreeMap<_, _>| {
            ingest(bytes, &bounds(), &mut |_, _| {}, counters, acked, u64::MAX)
        };
        take(&batch("a0", 0, 1), &mut counters, &mut acked).unwrap();
        take(&batch("a0", 1, 1), &mut counters, &mut acked).unwrap();
        // A forged jump of 1e15: refused, nothing counted as lost, the ack unchanged.
        let forged = take(
            &batch("a0", 1_000_000_000_000_000, 1),
            &mut counters,
            &mut acked,
        );
        assert!(matches!(forged, Err(Reject::BadValue(m)) if m.contains("flow-control")));
        assert_eq!((counters.batches_lost, acked["a0"]), (0, 2));
        // A replay of batch 1: stale.
        let replayed = take(&batch("a0", 1, 1), &mut counters, &mut acked);
        assert!(matches!(
            replayed,
            Err(Reject::Stale {
                incoming: 1,
                current: 2
            })
        ));
        // The largest real gap (256 batches) is lost batches, not a refusal.
        take(&batch("a0", 2 + 256, 1), &mut counters, &mut acked).unwrap();
        assert_eq!(counters.batches_lost, 256);
        // A restart under the same id: sequence 0 again, a fresh count.
        take(&batch("a0", 0, 1), &mut counters, &mut acked).unwrap();
        assert_eq!((counters.batches_lost, acked["a0"]), (256, 1));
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
