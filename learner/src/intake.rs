//! The learner's intake: one transitions message decoded, validated and stored, with the
//! actor's sequence numbers and sent count checked for lost batches and transitions.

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

/// What the learner knows of one actor session's stream (an actor's id on the bus ends in its
/// Zenoh session id, so a restarted actor is a new stream).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stream {
    /// One past the last sequence number taken in: the acknowledgement.
    pub next: u64,
    /// Transitions of it accounted for: arrived (before the step budget cut them), or
    /// counted as lost.
    pub accounted: u64,
}

/// The streams by actor id.
pub type Streams = BTreeMap<String, Stream>;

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

/// Decodes, validates (against `checks` too) and stores one transitions message that came on
/// `key`: the learner's whole intake path, public so the bus benchmark times exactly it.
/// `store` gets the validated batch and how many of its transitions fit the step budget.
/// A gap in the sequence counts as lost batches, and the transitions the sent count says they
/// held as lost transitions. Refused, so a forged number cannot corrupt the counters or the
/// flow control: a batch whose actor is not the one its key names, a sequence number going
/// backwards (a replay), a gap larger than any real actor leaves, and a sent count that does
/// not add up.
pub fn ingest(
    bytes: &[u8],
    key: &str,
    checks: &Checks,
    store: &mut dyn FnMut(&TransitionBatch, usize),
    counters: &mut Counters,
    streams: &mut Streams,
    budget: u64,
) -> Result<Ingested, Reject> {
    let batch: TransitionBatch = bus::decode(bytes)?;
    if key.rsplit('/').next() != Some(batch.actor.as_str()) {
        return Err(Reject::BadValue(format!(
            "a batch of actor {:?} on key {key}",
            batch.actor
        )));
    }
    batch.validate_within(&checks.values)?;
    let len = batch.len() as u64;
    let stream = streams.get(&batch.actor).copied();
    if let Some(s) = stream.filter(|s| batch.seq < s.next) {
        return Err(Reject::Stale {
            incoming: batch.seq,
            current: s.next,
        });
    }
    // What this batch's sent count says went missing before it (a stream first seen now
    // started before this learner did: nothing of it is counted).
    let missing = batch
        .sent
        .checked_sub(len)
        .and_then(|before| before.checked_sub(stream.map_or(before, |s| s.accounted)));
    let (lost, missing) = match (stream, missing) {
        (_, None) => {
            return Err(Reject::BadValue(format!(
                "sent count {} below the {} transitions that arrived",
                batch.sent,
                stream.map_or(0, |s| s.accounted) + len
            )))
        }
        (None, Some(_)) => (0, 0),
        (Some(s), Some(missing))
            if batch.seq - s.next > checks.max_gap || missing > checks.max_gap =>
        {
            return Err(Reject::BadValue(format!(
                "sequence number {} after {} ({missing} transitions missing): a gap no actor \
                 within the flow-control window of {} leaves",
                batch.seq, s.next, checks.max_gap
            )))
        }
        (Some(s), Some(missing)) if (batch.seq == s.next) != (missing == 0) => {
            return Err(Reject::BadValue(format!(
                "sequence number {} after {} with {missing} transitions missing",
                batch.seq, s.next
            )))
        }
        (Some(s), Some(missing)) => (batch.seq - s.next, missing),
    };
    counters.batches_lost += lost;
    counters.transitions_lost += missing;
    streams.insert(
        batch.actor.clone(),
        Stream {
            next: batch.seq + 1,
            // Everything the actor sent so far, arrived or lost; for a stream first seen now,
            // what it sent before is some earlier learner's business.
            accounted: batch.sent,
        },
    );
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

    /// Batch `seq` of `n` transitions from `actor`, which has sent `sent` in all with it.
    fn batch(actor: &str, seq: u64, n: usize, sent: u64) -> Vec<u8> {
        let mut b = TransitionBatch::new(actor, seq);
        b.sent = sent;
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

    const KEY: &str = "armprior/r/transitions/a0";

    #[test]
    fn intake_cuts_at_the_budget_and_counts_gaps_as_lost() {
        let mut counters = Counters::default();
        let mut streams = Streams::new();
        let mut stored = Vec::new();
        let mut store = |_: &TransitionBatch, n: usize| stored.push(n);
        let mut take = |bytes: &[u8], counters: &mut Counters, streams: &mut Streams| {
            ingest(bytes, KEY, &bounds(), &mut store, counters, streams, 50)
        };
        // 32 + 32 transitions against a budget of 50: the second batch is cut to 18.
        take(&batch("a0", 0, 32, 32), &mut counters, &mut streams).unwrap();
        // seq 3 after seq 0: batches 1 and 2 (20 + 12 transitions, by the sent count
        // 96 = 32 + 32 lost + 32) were lost.
        let second = take(&batch("a0", 3, 32, 96), &mut counters, &mut streams);
        assert_eq!(second.unwrap().taken, 18);
        assert_eq!(counters.env_steps, 50);
        assert_eq!((counters.batches_lost, counters.transitions_lost), (2, 32));
        assert_eq!((counters.episodes, counters.successes), (2, 2));
        assert_eq!(
            streams["a0"],
            Stream {
                next: 4,
                accounted: 96
            }
        );
        let garbage = take(
            &[bus::WIRE_VERSION as u8, 9, 9],
            &mut counters,
            &mut streams,
        );
        assert!(matches!(garbage, Err(Reject::Garbage(_))));
        assert_eq!(stored, vec![32, 18]);
    }

    #[test]
    fn forged_and_replayed_sequence_numbers_and_sent_counts_are_refused() {
        let mut counters = Counters::default();
        let mut streams = Streams::new();
        let take = |bytes: &[u8], counters: &mut Counters, streams: &mut Streams| {
            ingest(
                bytes,
                KEY,
                &bounds(),
                &mut |_, _| {},
                counters,
                streams,
                u64::MAX,
            )
        };
        take(&batch("a0", 0, 1, 1), &mut counters, &mut streams).unwrap();
        take(&batch("a0", 1, 1, 2), &mut counters, &mut streams).unwrap();
        // A forged jump of 1e15 (the probe's attack): refused, nothing counted as lost,
        // the acknowledgement unchanged.
        let forged = take(
            &batch("a0", 1_000_000_000_000_000, 1, 3),
            &mut counters,
            &mut streams,
        );
        assert!(matches!(forged, Err(Reject::BadValue(m)) if m.contains("flow-control")));
        // So are a sent count of 1e15 and one that claims a loss with no gap.
        let forged = take(&batch("a0", 2, 1, 1 << 50), &mut counters, &mut streams);
        assert!(matches!(forged, Err(Reject::BadValue(_))));
        let forged = take(&batch("a0", 2, 1, 10), &mut counters, &mut streams);
        assert!(matches!(forged, Err(Reject::BadValue(m)) if m.contains("missing")));
        // A batch on another actor's key.
        let wrong = ingest(
            &batch("a1", 0, 1, 1),
            KEY,
            &bounds(),
            &mut |_, _| {},
            &mut counters,
            &mut streams,
            u64::MAX,
        );
        assert!(matches!(wrong, Err(Reject::BadValue(m)) if m.contains("on key")));
        assert_eq!((counters.batches_lost, counters.transitions_lost), (0, 0));
        assert_eq!(streams["a0"].next, 2);
        // A replay of batch 1, or of batch 0 (sequence 0 is no restart: a restarted actor
        // is a new session, so a new id): stale.
        for seq in [1, 0] {
            let replayed = take(&batch("a0", seq, 1, seq + 1), &mut counters, &mut streams);
            assert_eq!(
                replayed,
                Err(Reject::Stale {
                    incoming: seq,
                    current: 2
                })
            );
        }
        // The largest real gap (256 batches of one transition) is lost, not refused.
        take(
            &batch("a0", 2 + 256, 1, 2 + 256 + 1),
            &mut counters,
            &mut streams,
        )
        .unwrap();
        assert_eq!(
            (counters.batches_lost, counters.transitions_lost),
            (256, 256)
        );
    }

    #[test]
    fn a_reward_the_task_cannot_produce_is_refused_and_stores_nothing() {
        let mut forged = TransitionBatch::new("evil", 0);
        forged.push(&transition(1e30));
        let mut counters = Counters::default();
        let mut stored = 0;
        forged.sent = 1;
        let result = ingest(
            &bus::encode(&forged),
            "armprior/r/transitions/evil",
            &bounds(),
            &mut |_, n| stored += n,
            &mut counters,
            &mut Streams::new(),
            1000,
        );
        assert!(
            matches!(result, Err(Reject::BadValue(m)) if m.contains("beyond the task's bound"))
        );
        assert_eq!((stored, counters.env_steps), (0, 0));
    }
}
