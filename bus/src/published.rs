//! Which policy versions a run's learner published, so that a scorecard is believed only for
//! weights that exist. The learner puts a [`PublishedVersions`] message on
//! `armprior/<run>/learner/published` with every weights message it publishes (its latest
//! [`PublishedVersions::WINDOW`] versions, so a receiver that misses one message misses no
//! version); the learner's final wait, `armprior watch` and a sweep's live table keep a
//! [`Ledger`] of them and [`Ledger::judge`] each scorecard against it.
//!
//! What this closes: evaluator credentials (or, on a plain bus, anyone) can no longer make a
//! watcher or the learner believe a scorecard for a version that was never published, such
//! as "policy 999999 after 10^9 steps, final". What it cannot close: an evaluator of a run
//! scores that run's real versions, and can still misreport their scores.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::messages::ScorecardMessage;

/// One weights message the learner published.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct PublishedVersion {
    pub version: u64,
    pub env_steps: u64,
    /// The run's last weights.
    pub last: bool,
}

/// The learner's latest published versions, postcard on `armprior/<run>/learner/published`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PublishedVersions {
    /// The publishing learner's Zenoh session id (believed only while it is a live learner).
    pub learner: String,
    /// Oldest first; at most [`Self::WINDOW`].
    pub versions: Vec<PublishedVersion>,
}

impl PublishedVersions {
    /// Versions each message repeats: at the default 50 updates a version, a window of 16 is
    /// some 800 updates, seconds of training, against a message a version.
    pub const WINDOW: usize = 16;

    /// Adds `published` and drops the oldest beyond the window.
    pub fn push(&mut self, published: PublishedVersion) {
        self.versions.push(published);
        let excess = self.versions.len().saturating_sub(Self::WINDOW);
        self.versions.drain(..excess);
    }
}

/// What a receiver makes of a scorecard.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Verdict {
    /// The learner published these weights (version, steps, and `last` if the card says so).
    Published,
    /// Newer than anything published so far: it may be confirmed by the next message.
    NotYet,
    /// Older than the first version this receiver heard of: it joined after that version was
    /// published, and can neither confirm nor refute it.
    BeforeJoining,
    /// Within what the receiver has heard, and not published: forged, or misreported.
    NotPublished(String),
}

/// The versions a receiver has heard the learner publish, keyed by (version, steps).
#[derive(Debug, Clone, Default)]
pub struct Ledger {
    published: BTreeMap<(u64, u64), bool>,
    /// The learner's last weights, once heard of.
    last: Option<(u64, u64)>,
}

impl Ledger {
    pub fn record(&mut self, published: &PublishedVersion) {
        let last = self
            .published
            .entry((published.version, published.env_steps))
            .or_insert(false);
        *last |= published.last;
        if published.last {
            self.last = Some((published.version, published.env_steps));
        }
    }

    pub fn record_all(&mut self, message: &PublishedVersions) {
        for published in &message.versions {
            self.record(published);
        }
    }

    /// Whether the learner's last weights have been heard of.
    pub fn finished(&self) -> bool {
        self.last.is_some()
    }

    pub fn judge(&self, card: &ScorecardMessage) -> Verdict {
        let (version, steps) = (card.policy_version, card.env_steps);
        if let Some(&last) = self.published.get(&(version, steps)) {
            return match (card.last && !last, self.last) {
                (false, _) => Verdict::Published,
                // Claimed final, heard of only as a regular version so far: the learner sends
                // its last weights again with `last`, and the evaluator's final card can come
                // before the message that says so (seen in tests/sweep.rs).
                (true, None) => Verdict::NotYet,
                (true, Some(_)) => Verdict::NotPublished(format!(
                    "version {version} was published, but not as the run's last weights"
                )),
            };
        }
        let Some((&(oldest, _), _)) = self.published.first_key_value() else {
            return Verdict::NotYet;
        };
        let newest = self.published.keys().map(|&(v, _)| v).max().unwrap_or(0);
        match self.last {
            Some((last, _)) if version > last || card.last => {
                return Verdict::NotPublished(format!(
                    "the run's last weights are version {last}; no version {version} at \
                     {steps} steps follows them"
                ))
            }
            _ => {}
        }
        if version > newest {
            Verdict::NotYet
        } else if version < oldest {
            Verdict::BeforeJoining
        } else {
            Verdict::NotPublished(format!(
                "no weights of version {version} at {steps} steps were published"
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::scorecard::Scorecard;

    fn card(version: u64, env_steps: u64, last: bool) -> ScorecardMessage {
        ScorecardMessage {
            schema: 1,
            run: "r".into(),
            policy_version: version,
            env_steps,
            last,
            planner_costs: "none".into(),
            success_rate: 1.0,
            scorecard: Scorecard::with_human([]),
        }
    }

    fn published(version: u64, env_steps: u64, last: bool) -> PublishedVersion {
        PublishedVersion {
            version,
            env_steps,
            last,
        }
    }

    #[test]
    fn a_forged_final_scorecard_is_refused_and_the_real_one_confirmed() {
        let mut ledger = Ledger::default();
        // Nothing heard yet: a card waits.
        assert_eq!(ledger.judge(&card(50, 250, false)), Verdict::NotYet);
        let mut message = PublishedVersions::default();
        for v in 1..=20 {
            message.push(published(50 * v, 250 * v, false));
        }
        // The window keeps the latest 16: versions 250..=1000.
        assert_eq!(message.versions.len(), 16);
        assert_eq!(message.versions[0].version, 250);
        ledger.record_all(&message);
        assert_eq!(ledger.judge(&card(500, 2500, false)), Verdict::Published);
        // The probe's forgery: ahead of everything published, so not believed (yet).
        assert_eq!(
            ledger.judge(&card(999_999, 1_000_000_000, true)),
            Verdict::NotYet
        );
        // A real version with the wrong steps is refused.
        assert!(matches!(
            ledger.judge(&card(500, 9999, false)),
            Verdict::NotPublished(_)
        ));
        // Claimed final before the learner's last weights are heard of: it may yet be (the
        // evaluator's final card can come before the learner's message saying so).
        assert_eq!(ledger.judge(&card(1000, 5000, true)), Verdict::NotYet);
        // Before this receiver heard of anything: neither confirmed nor refuted.
        assert_eq!(ledger.judge(&card(100, 500, false)), Verdict::BeforeJoining);
        // The last weights (the same version sent again with `last`) end the run: the real
        // final card is confirmed, and the forged one is now refused for good.
        ledger.record(&published(1000, 5000, true));
        assert!(ledger.finished());
        assert_eq!(ledger.judge(&card(1000, 5000, true)), Verdict::Published);
        assert!(matches!(
            ledger.judge(&card(999_999, 1_000_000_000, true)),
            Verdict::NotPublished(_)
        ));
        // So is a real earlier version claimed as final.
        assert!(matches!(
            ledger.judge(&card(500, 2500, true)),
            Verdict::NotPublished(_)
        ));
    }
}
