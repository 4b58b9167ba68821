//! What actors and evaluators believe of the learner. A learner declares its liveliness token
//! under its Zenoh session id (`armprior/<run>/alive/learner/<zid>`) and names that session in
//! every weights, model and progress message. A receiver ([`WeightsGate`]) takes a message
//! only from a session that is a live learner of the run, or the latest one to have come up
//! ([`Learners`]: its last weights are read after it exits), only with a version
//! not older than the last it took from that session, and (where it holds the learner's
//! public key) only signed by that key. So a replayed message of an earlier learner, a
//! learner that has gone, or a sender that merely decodes cannot stop the run (`last`,
//! `done`), roll the policy back or free an actor from flow control.
//!
//! On a plain bus anyone can read the live session id and copy it; the signature (and the
//! router's ACL, which lets only the learner put there) is what makes the weights the
//! learner's own. A restarted learner is a new session: its versions are ordered afresh, so a
//! learner resumed from an older checkpoint is followed, not refused as stale.

use std::collections::HashSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde::de::DeserializeOwned;

use crate::keys::Keys;
use crate::messages::{Progress, Stamp, Stamped};
use crate::trust::Verify;
use crate::wire::{self, Reject};
use crate::Result;

/// The Zenoh session id of `session`, as learners name themselves on the bus.
pub fn session_id(session: &zenoh::Session) -> String {
    session.zid().to_string()
}

/// The sessions a receiver believes: those whose token is up, and the latest learner to come
/// up even after its token has gone (its last weights and `done` arrive as it exits, and a
/// receiver busy scoring reads them later). A learner that has been superseded by a newer one
/// is no longer believed.
#[derive(Debug, Default)]
struct Believed {
    live: HashSet<String>,
    latest: Option<String>,
}

/// The run's learners: the session ids under `armprior/<run>/alive/learner/`, kept up to date
/// by a liveliness subscriber (with history, so those already up are known at once).
#[derive(Clone)]
pub struct Learners {
    believed: Arc<Mutex<Believed>>,
    _subscriber: Arc<zenoh::pubsub::Subscriber<()>>,
}

impl Learners {
    pub fn watch(session: &zenoh::Session, keys: &Keys) -> Result<Self> {
        let believed: Arc<Mutex<Believed>> = Arc::default();
        let set = believed.clone();
        let subscriber = crate::inbox::watch_role_with(session, keys, "learner", move |id, up| {
            let mut set = set.lock().unwrap_or_else(|p| p.into_inner());
            if up {
                set.live.insert(id.to_owned());
                set.latest = Some(id.to_owned());
            } else {
                set.live.remove(id);
            }
        })?;
        Ok(Self {
            believed,
            _subscriber: Arc::new(subscriber),
        })
    }

    /// Whether `learner` is up, or the latest to have come up.
    pub fn is_live(&self, learner: &str) -> bool {
        let set = self.believed.lock().unwrap_or_else(|p| p.into_inner());
        set.live.contains(learner) || set.latest.as_deref() == Some(learner)
    }

    /// Waits up to `wait` for `learner` to be believed; whether it is.
    pub fn wait_until_live(&self, learner: &str, wait: Duration) -> bool {
        let deadline = Instant::now() + wait;
        while !self.is_live(learner) {
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Waits up to `wait` for a learner to be known; whether one is.
    pub fn wait_for_one(&self, wait: Duration) -> bool {
        let deadline = Instant::now() + wait;
        loop {
            let set = self.believed.lock().unwrap_or_else(|p| p.into_inner());
            if set.latest.is_some() {
                return true;
            }
            drop(set);
            if Instant::now() >= deadline {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Whether a message naming session `learner` is believed: [`Learners`] on a bus, a fixed
/// set in tests.
pub trait LiveLearners {
    fn is_live(&self, learner: &str) -> bool;
}

impl LiveLearners for Learners {
    fn is_live(&self, learner: &str) -> bool {
        Learners::is_live(self, learner)
    }
}

/// A fixed set of live learners (tests).
impl LiveLearners for HashSet<String> {
    fn is_live(&self, learner: &str) -> bool {
        self.contains(learner)
    }
}

/// The checks a weights, model or progress message passes before a receiver acts on it.
pub struct WeightsGate {
    verify: Verify,
    learners: Box<dyn LiveLearners + Send>,
    /// The learner session and version last taken.
    current: Option<(String, u64)>,
}

/// How long a starting receiver waits to know the learner's session: it has had the config
/// from the learner by then, so the token is up and this covers only the liveliness round
/// trip; a learner that comes up later is believed from then on.
pub const LEARNER_WAIT: Duration = Duration::from_secs(5);

impl WeightsGate {
    /// The gate of a receiver on `session`: it watches the run's learners and waits (up to
    /// [`LEARNER_WAIT`]) to know one, so weights the late-joiner cache hands over as soon as
    /// the receiver subscribes are not refused as from an unknown session.
    pub fn watch(session: &zenoh::Session, keys: &Keys, verify: Verify) -> Result<Self> {
        let learners = Learners::watch(session, keys)?;
        learners.wait_for_one(LEARNER_WAIT);
        Ok(Self::new(verify, learners))
    }

    pub fn new(verify: Verify, learners: impl LiveLearners + Send + 'static) -> Self {
        Self {
            verify,
            learners: Box::new(learners),
            current: None,
        }
    }

    /// The message in a sealed weights payload, once its signature (where required), its
    /// session and its version pass. Nothing changes until [`Self::commit`].
    pub fn open<M: DeserializeOwned + Stamped>(&self, payload: &[u8]) -> Result<M, Reject> {
        let body = self.verify.open(payload)?;
        let message: M = wire::decode(&body)?;
        self.admit(&message.stamp())?;
        Ok(message)
    }

    fn admit(&self, stamp: &Stamp<'_>) -> Result<(), Reject> {
        if !self.learners.is_live(stamp.learner) {
            return Err(Reject::ForeignSession(stamp.learner.to_owned()));
        }
        match &self.current {
            // The same version again is taken: the learner sends its last weights once more
            // with `last` set.
            Some((learner, current)) if learner == stamp.learner && stamp.version < *current => {
                Err(Reject::Stale {
                    incoming: stamp.version,
                    current: *current,
                })
            }
            _ => Ok(()),
        }
    }

    /// Records that weights of `version` from session `learner` are now in use.
    pub fn commit(&mut self, learner: &str, version: u64) {
        self.current = Some((learner.to_owned(), version));
    }

    /// A progress message, believed (its `done` and acknowledgements) only from a live
    /// learner.
    pub fn progress(&self, payload: &[u8]) -> Result<Progress, Reject> {
        let progress: Progress = wire::decode(payload)?;
        if !self.learners.is_live(&progress.learner) {
            return Err(Reject::ForeignSession(progress.learner));
        }
        Ok(progress)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::ModelMessage;
    use crate::trust::{seal, Signer};
    use crate::wire::RejectCounts;

    fn model(learner: &str, version: u64, last: bool) -> Vec<u8> {
        wire::encode(&ModelMessage {
            learner: learner.into(),
            version,
            env_steps: 10 * version,
            last,
            tensors: Vec::new(),
        })
    }

    fn take(gate: &mut WeightsGate, payload: &[u8]) -> Result<u64, Reject> {
        let message: ModelMessage = gate.open(payload)?;
        gate.commit(&message.learner, message.version);
        Ok(message.version)
    }

    #[test]
    fn replayed_forged_and_foreign_weights_are_refused_and_a_new_session_starts_afresh() {
        let live: HashSet<String> = ["L1".to_owned(), "L2".to_owned()].into();
        let mut gate = WeightsGate::new(Verify::Nothing, live);
        assert_eq!(
            take(&mut gate, &seal(None, model("L1", 3900, false))),
            Ok(3900)
        );
        let mut counts = RejectCounts::default();
        // The replay of version 650 (the probe's attack) is stale.
        let replay = take(&mut gate, &seal(None, model("L1", 650, false))).unwrap_err();
        assert_eq!(
            replay,
            Reject::Stale {
                incoming: 650,
                current: 3900
            }
        );
        counts.count(&replay);
        // A forged `last` from a session that is not a live learner changes nothing.
        let forged = take(&mut gate, &seal(None, model("X", 777_777, true))).unwrap_err();
        assert!(matches!(forged, Reject::ForeignSession(ref s) if s == "X"));
        counts.count(&forged);
        assert_eq!((counts.stale, counts.foreign_session), (1, 1));
        // The same version again (the learner's last weights, resent) is taken.
        assert_eq!(
            take(&mut gate, &seal(None, model("L1", 3900, true))),
            Ok(3900)
        );
        // A learner restarted from an older checkpoint is a new session: followed.
        assert_eq!(
            take(&mut gate, &seal(None, model("L2", 3000, false))),
            Ok(3000)
        );
    }

    #[test]
    fn with_a_key_only_the_learners_signature_opens_the_gate() {
        let (learner, _) = Signer::generate().unwrap();
        let (forger, _) = Signer::generate().unwrap();
        let live: HashSet<String> = ["L1".to_owned()].into();
        let mut gate = WeightsGate::new(Verify::SignedBy(learner.public_key()), live);
        assert_eq!(
            take(&mut gate, &forger.seal(model("L1", 5, true))),
            Err(Reject::BadSignature)
        );
        assert_eq!(
            take(&mut gate, &seal(None, model("L1", 5, true))),
            Err(Reject::Unsigned)
        );
        assert_eq!(take(&mut gate, &learner.seal(model("L1", 5, false))), Ok(5));
    }

    #[test]
    fn learners_are_known_on_the_same_session_before_and_after_their_token() {
        let session = crate::BusOptions::default().open().unwrap();
        let keys = Keys::new("gate").unwrap();
        let early = Learners::watch(&session, &keys).unwrap();
        let token = crate::alive(&session, &keys, "learner", "L1").unwrap();
        let late = Learners::watch(&session, &keys).unwrap();
        for learners in [&early, &late] {
            assert!(learners.wait_for_one(Duration::from_secs(5)));
            assert!(learners.is_live("L1") && !learners.is_live("L2"));
        }
        // Gone, it is still the latest learner: its last message is read after it exits.
        drop(token);
        std::thread::sleep(Duration::from_millis(300));
        assert!(early.is_live("L1"));
        // Superseded by a newer learner, it is no longer believed.
        let _newer = crate::alive(&session, &keys, "learner", "L2").unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        while !early.is_live("L2") && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert!(early.is_live("L2") && !early.is_live("L1"));
        crate::close(&session);
    }

    #[test]
    fn progress_is_believed_only_from_a_live_learner() {
        let live: HashSet<String> = ["L1".to_owned()].into();
        let gate = WeightsGate::new(Verify::Nothing, live);
        let done = |learner: &str| {
            wire::encode(&Progress {
                learner: learner.into(),
                done: true,
                ..Progress::default()
            })
        };
        assert!(gate.progress(&done("L1")).unwrap().done);
        assert!(matches!(
            gate.progress(&done("forger")),
            Err(Reject::ForeignSession(_))
        ));
    }
}
