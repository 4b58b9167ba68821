//! The bus every role talks over, defined once: the Zenoh key expressions, the wire messages
//! and the session set-up.
//!
//! | key expression | payload | sender |
//! |---|---|---|
//! | `armprior/<run>/transitions/<actor>` | [`TransitionBatch`], postcard | each actor |
//! | `armprior/<run>/weights/sac` | [`WeightsMessage`], postcard, cached for late joiners | SAC learner |
//! | `armprior/<run>/weights/planet` | [`ModelMessage`], postcard, cached for late joiners | PlaNet model trainer |
//! | `armprior/<run>/planner/costs` | JSON [`crate::CostWeights`] | anyone: the decision-time costs of planning actors and evaluators |
//! | `armprior/<run>/learner/progress` | [`Progress`], postcard | learner |
//! | `armprior/<run>/metrics/<role>/<id>` | JSON (one of the `*Metrics` structs) | every role |
//! | `armprior/<run>/scorecards/<policy_version>` | JSON scorecard | evaluators |
//! | `armprior/<run>/alive/<role>/<id>` | liveliness token | every role |
//!
//! Binary messages start with the wire version ([`WIRE_VERSION`], a postcard varint) and
//! then the message itself in postcard. A receiver checks the version before it reads the
//! rest, so a message from another release is refused by name rather than misread. JSON
//! messages carry `"schema"` instead, so any Zenoh client (Python, `z_sub`) reads them without
//! armprior's types.
//!
//! Flow control: transitions go out reliably with congestion control Block, and every actor
//! keeps at most `bus.max_in_flight` transitions that the learner has not acknowledged in its
//! [`Progress`] message, so the learner can hold its update-to-data ratio however many actors
//! feed it. Nothing blocks inside a Zenoh callback: receivers hand samples to a bounded
//! [`Inbox`] and count what did not fit.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use serde::{de::DeserializeOwned, Deserialize, Serialize};
use zenoh::Wait as _;

use crate::config::Algo;
use crate::env::{ACTION_DIM, OBS_DIM};
use crate::policy_net::PolicyWeights;
use crate::transition::Transition;
use crate::{Error, Result};

/// Version of the binary messages; bump it whenever one of them changes shape.
pub const WIRE_VERSION: u16 = 1;
/// `"schema"` of the JSON messages (metrics and scorecards).
pub const JSON_SCHEMA: u32 = 1;

/// The key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    run: String,
}

impl Keys {
    /// Keys for run `run`: letters, digits, `-`, `_` and `.` only, so it is one key chunk.
    pub fn new(run: &str) -> Result<Self> {
        chunk("run name", run)?;
        Ok(Self {
            run: run.to_owned(),
        })
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// Everything of this run: `armprior/<run>/**`.
    pub fn all(&self) -> String {
        format!("armprior/{}/**", self.run)
    }

    pub fn transitions(&self, actor: &str) -> String {
        format!("armprior/{}/transitions/{actor}", self.run)
    }

    pub fn all_transitions(&self) -> String {
        format!("armprior/{}/transitions/*", self.run)
    }

    /// Where the learner of `algo` publishes: `weights/sac` (the policy) or `weights/planet`
    /// (the world model).
    pub fn weights(&self, algo: Algo) -> String {
        format!("armprior/{}/weights/{algo}", self.run)
    }

    /// Decision-time cost weights (JSON, a [`crate::CostWeights`]) for every planning actor
    /// and evaluator of the run.
    pub fn planner_costs(&self) -> String {
        format!("armprior/{}/planner/costs", self.run)
    }

    pub fn progress(&self) -> String {
        format!("armprior/{}/learner/progress", self.run)
    }

    pub fn metrics(&self, role: &str, id: &str) -> String {
        format!("armprior/{}/metrics/{role}/{id}", self.run)
    }

    pub fn all_metrics(&self) -> String {
        format!("armprior/{}/metrics/**", self.run)
    }

    pub fn scorecard(&self, policy_version: u64) -> String {
        format!("armprior/{}/scorecards/{policy_version}", self.run)
    }

    pub fn all_scorecards(&self) -> String {
        format!("armprior/{}/scorecards/*", self.run)
    }

    /// The learner's resolved config (TOML), answered by a queryable: actors and evaluators
    /// take it from there, so every role of a run uses the same numbers.
    pub fn config(&self) -> String {
        format!("armprior/{}/config", self.run)
    }

    pub fn alive(&self, role: &str, id: &str) -> String {
        format!("armprior/{}/alive/{role}/{id}", self.run)
    }

    pub fn all_alive(&self) -> String {
        format!("armprior/{}/alive/**", self.run)
    }
}

/// Checks that `s` can stand as one key chunk (run names, actor ids).
pub fn chunk(what: &str, s: &str) -> Result<()> {
    let ok = !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(Error::Bus(format!(
            "{what} {s:?}: use 1 to 64 letters, digits, '-', '_' or '.'"
        )))
    }
}

/// Why a message from the bus was refused; the learner and actors count each kind.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Reject {
    #[error("not a postcard message of this shape: {0}")]
    Garbage(String),
    #[error("wire version {0}, this build reads version {WIRE_VERSION}")]
    UnknownVersion(u16),
    #[error("wrong dimensions: {0}")]
    WrongDimensions(String),
    #[error("non-finite or out-of-range value: {0}")]
    BadValue(String),
}

impl Reject {
    /// Name of the counter in the metrics.
    pub fn counter(&self) -> &'static str {
        match self {
            Self::Garbage(_) => "garbage",
            Self::UnknownVersion(_) => "unknown_version",
            Self::WrongDimensions(_) => "wrong_dimensions",
            Self::BadValue(_) => "bad_value",
        }
    }
}

/// Counts of refused messages by kind, as the metrics report them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RejectCounts {
    pub garbage: u64,
    pub unknown_version: u64,
    pub wrong_dimensions: u64,
    pub bad_value: u64,
}

impl RejectCounts {
    pub fn count(&mut self, reject: &Reject) {
        match reject {
            Reject::Garbage(_) => self.garbage += 1,
            Reject::UnknownVersion(_) => self.unknown_version += 1,
            Reject::WrongDimensions(_) => self.wrong_dimensions += 1,
            Reject::BadValue(_) => self.bad_value += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.garbage + self.unknown_version + self.wrong_dimensions + self.bad_value
    }
}

/// The wire version, then the message, in postcard.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    postcard::to_allocvec(&(WIRE_VERSION, message)).expect("postcard writes into a Vec")
}

/// The inverse of [`encode`]; refuses other versions and trailing bytes.
pub fn decode<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, Reject> {
    let (version, rest) =
        postcard::take_from_bytes::<u16>(bytes).map_err(|e| Reject::Garbage(e.to_string()))?;
    if version != WIRE_VERSION {
        return Err(Reject::UnknownVersion(version));
    }
    let (message, rest) =
        postcard::take_from_bytes::<T>(rest).map_err(|e| Reject::Garbage(e.to_string()))?;
    if !rest.is_empty() {
        return Err(Reject::Garbage(format!("{} trailing bytes", rest.len())));
    }
    Ok(message)
}

/// How an actor's episode went, sent with the batch its last transition is in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub seed: u64,
    pub steps: u32,
    pub episode_return: f64,
    pub success: bool,
}

/// Transitions from one actor, column-wise (`obs` is `[len][obs_dim]`, and so on), with the
/// actor's sequence number so the learner counts what was lost instead of guessing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransitionBatch {
    pub actor: String,
    /// 0, 1, 2, ... per actor process.
    pub seq: u64,
    /// Version of the policy that acted (0: random exploration before any weights).
    pub policy_version: u64,
    pub obs_dim: u32,
    pub action_dim: u32,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub terminated: Vec<bool>,
    pub episodes: Vec<EpisodeSummary>,
}

impl TransitionBatch {
    pub fn new(actor: &str, seq: u64) -> Self {
        Self {
            actor: actor.to_owned(),
            seq,
            obs_dim: OBS_DIM as u32,
            action_dim: ACTION_DIM as u32,
            ..Self::default()
        }
    }

    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub fn push(&mut self, t: &Transition) {
        self.obs.extend_from_slice(&t.obs);
        self.actions.extend_from_slice(&t.action);
        self.rewards.push(t.reward);
        self.next_obs.extend_from_slice(&t.next_obs);
        self.terminated.push(t.terminated);
    }

    /// The `i`-th transition (after [`Self::validate`]).
    pub fn get(&self, i: usize) -> Transition {
        let mut t = Transition {
            obs: [0.0; OBS_DIM],
            action: [0.0; ACTION_DIM],
            reward: self.rewards[i],
            next_obs: [0.0; OBS_DIM],
            terminated: self.terminated[i],
        };
        t.obs
            .copy_from_slice(&self.obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
        t.action
            .copy_from_slice(&self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
        t.next_obs
            .copy_from_slice(&self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
        t
    }

    /// Dimensions, column lengths, finiteness and action range, all checked before a single
    /// transition reaches the replay buffer.
    pub fn validate(&self) -> Result<(), Reject> {
        if chunk("actor", &self.actor).is_err() {
            return Err(Reject::BadValue(format!("actor id {:?}", self.actor)));
        }
        if self.obs_dim as usize != OBS_DIM || self.action_dim as usize != ACTION_DIM {
            return Err(Reject::WrongDimensions(format!(
                "obs {} and action {}, expected {OBS_DIM} and {ACTION_DIM}",
                self.obs_dim, self.action_dim
            )));
        }
        let n = self.rewards.len();
        if self.obs.len() != n * OBS_DIM
            || self.next_obs.len() != n * OBS_DIM
            || self.actions.len() != n * ACTION_DIM
            || self.terminated.len() != n
        {
            return Err(Reject::WrongDimensions(format!(
                "columns of {}, {}, {}, {} values for {n} rewards",
                self.obs.len(),
                self.actions.len(),
                self.next_obs.len(),
                self.terminated.len()
            )));
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !(finite(&self.obs) && finite(&self.next_obs) && finite(&self.rewards)) {
            return Err(Reject::BadValue("NaN or infinity in a transition".into()));
        }
        if !self
            .actions
            .iter()
            .all(|a| a.is_finite() && (-1.0..=1.0).contains(a))
        {
            return Err(Reject::BadValue("action outside [-1, 1]".into()));
        }
        if !self.episodes.iter().all(|e| e.episode_return.is_finite()) {
            return Err(Reject::BadValue("non-finite episode return".into()));
        }
        Ok(())
    }
}

/// The learner's policy, published every `sac.weight_publish_period` updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightsMessage {
    /// Transitions the learner had taken in when it exported these weights.
    pub env_steps: u64,
    /// True for the run's last weights: actors stop, evaluators write the final scorecard.
    pub last: bool,
    pub policy: PolicyWeights,
}

/// One named tensor of a model, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<u32>,
    pub data: Vec<f32>,
}

/// The PlaNet world model, published every `planet.weight_publish_period` training steps. The
/// receiver checks every name and shape against its own model and every value for finiteness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMessage {
    /// Training steps taken when the model was exported: its version.
    pub version: u64,
    /// Transitions the trainer had taken in.
    pub env_steps: u64,
    /// True for the run's last model.
    pub last: bool,
    pub tensors: Vec<NamedTensor>,
}

/// The learner's acknowledgements, published every `bus.progress_period`: for each actor,
/// one past the last sequence number it took in. Actors wait when too far ahead (flow
/// control).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub env_steps: u64,
    pub updates: u64,
    /// (actor id, one past the last sequence number taken in from it).
    pub acked: Vec<(String, u64)>,
    /// The run reached its step budget.
    pub done: bool,
}

/// Live metrics of the learner, JSON on `armprior/<run>/metrics/learner/<id>`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerMetrics {
    pub schema: u32,
    pub run: String,
    pub role: String,
    pub id: String,
    pub seconds: f64,
    pub env_steps: u64,
    pub updates: u64,
    pub updates_per_second: f64,
    /// Transitions taken in per second over the last curve row.
    pub transitions_per_second: f64,
    /// Transition messages refused, in all.
    pub batches_rejected: u64,
    /// The same, by kind.
    pub rejected: RejectCounts,
    /// Batches lost in transit, from gaps in the actors' sequence numbers.
    pub batches_lost: u64,
    /// Samples that found the inbox full.
    pub inbox_dropped: u64,
    pub buffer_size: u64,
    /// `sac` or `planet`.
    pub algo: String,
    /// The algorithm's training statistics over the last curve row, by name (SAC:
    /// `losses/critic`, `losses/actor`, `losses/alpha`, `alpha`, `entropy`; PlaNet:
    /// `losses/observation`, `losses/reward`, `losses/kl`, `kl`).
    pub losses: BTreeMap<String, f64>,
    pub episodes: u64,
    pub episode_return: f64,
    pub success_rate: f64,
    pub actors: u64,
}

/// Live metrics of one actor.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActorMetrics {
    pub schema: u32,
    pub run: String,
    pub role: String,
    pub id: String,
    pub seconds: f64,
    pub env_steps: u64,
    pub episodes: u64,
    pub success_rate: f64,
    pub policy_version: u64,
    pub weights_rejected: u64,
    pub rejected: RejectCounts,
    /// Seconds spent waiting for the learner (flow control).
    pub waiting_seconds: f64,
}

/// The endpoints and mode of a Zenoh session.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BusOptions {
    pub mode: Mode,
    /// Where to accept connections, e.g. `tcp/127.0.0.1:7447`. None by default: listeners
    /// otherwise default to every interface.
    pub listen: Vec<String>,
    /// Where to connect, e.g. `tcp/10.0.0.5:7447` (a router or `zenohd`).
    pub connect: Vec<String>,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Mode {
    /// One process talking to itself, or a peer others attach to with `--listen`.
    #[default]
    Peer,
    /// A role of a distributed run: talks through a router, so N actors do not gossip into a
    /// full mesh.
    Client,
    /// `armprior router`: the Zenoh library's own router.
    Router,
}

impl BusOptions {
    /// A client of the router (or `zenohd`) at `endpoint`.
    pub fn client(endpoint: &str) -> Self {
        Self {
            mode: Mode::Client,
            listen: Vec::new(),
            connect: vec![endpoint.to_owned()],
        }
    }

    /// The Zenoh config: the mode, explicit endpoints, multicast scouting off.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        let mut config = zenoh::Config::default();
        let mode = match self.mode {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        };
        let json = |v: &[String]| serde_json::to_string(v).expect("strings serialise");
        for (key, value) in [
            ("mode", format!("{mode:?}")),
            ("scouting/multicast/enabled", "false".to_owned()),
            // zenoh-ext's AdvancedPublisher (the weights' late-joiner cache) refuses to start
            // without timestamps, in every mode.
            ("timestamping/enabled", "true".to_owned()),
            ("listen/endpoints", json(&self.listen)),
            ("connect/endpoints", json(&self.connect)),
        ] {
            config
                .insert_json5(key, &value)
                .map_err(|e| Error::Bus(format!("zenoh config {key} = {value}: {e}")))?;
        }
        for endpoint in self.listen.iter().chain(&self.connect) {
            if !endpoint.contains('/') {
                return Err(Error::Bus(format!(
                    "endpoint {endpoint:?}: write it as tcp/HOST:PORT"
                )));
            }
        }
        Ok(config)
    }

    /// Opens the session (blocking until Zenoh has its listeners up, or the connection for a
    /// client).
    pub fn open(&self) -> Result<zenoh::Session> {
        let config = self.zenoh_config()?;
        zenoh::open(config).wait().map_err(|e| {
            Error::Bus(format!(
                "opening a zenoh {:?} session (listen {:?}, connect {:?}): {e}",
                self.mode, self.listen, self.connect
            ))
        })
    }
}

/// Samples a subscriber callback handed over: (key expression, payload).
pub type Envelope = (String, Vec<u8>);

/// The receiving end of a bounded hand-off from a Zenoh callback.
pub struct Inbox {
    rx: Receiver<Envelope>,
    dropped: Arc<AtomicU64>,
}

impl Inbox {
    /// A sender for a subscriber callback (it never blocks; a full inbox counts a drop) and
    /// its inbox.
    pub fn bounded(capacity: usize) -> (impl Fn(zenoh::sample::Sample) + Send + Sync, Self) {
        let (tx, rx): (SyncSender<Envelope>, _) = std::sync::mpsc::sync_channel(capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        let counter = dropped.clone();
        let callback = move |sample: zenoh::sample::Sample| {
            let envelope = (
                sample.key_expr().as_str().to_owned(),
                sample.payload().to_bytes().into_owned(),
            );
            if let Err(TrySendError::Full(_)) = tx.try_send(envelope) {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        };
        (callback, Self { rx, dropped })
    }

    pub fn try_recv(&self) -> Option<Envelope> {
        self.rx.try_recv().ok()
    }

    /// The next sample, waiting at most `timeout`; `None` on timeout or when the
    /// subscriber is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Envelope> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// Samples that found the inbox full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// Answers queries on `keys.config()` with `config` as TOML, while the returned queryable
/// lives.
pub fn serve_config(
    session: &zenoh::Session,
    keys: &Keys,
    config: &crate::Config,
) -> Result<zenoh::query::Queryable<()>> {
    let toml = config.to_toml();
    let key = keys.config();
    session
        .declare_queryable(&key)
        .callback(move |query| {
            if let Err(e) = query.reply(query.key_expr().clone(), toml.clone()).wait() {
                tracing::warn!("answering a config query: {e}");
            }
        })
        .wait()
        .map_err(|e| Error::Bus(format!("declaring the config queryable on {key}: {e}")))
}

/// The run's config from its learner, asking until one answers or `wait` has passed.
pub fn fetch_config(
    session: &zenoh::Session,
    keys: &Keys,
    wait: Duration,
) -> Result<crate::Config> {
    let deadline = std::time::Instant::now() + wait;
    loop {
        let replies = session
            .get(keys.config())
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(|e| Error::Bus(format!("querying {}: {e}", keys.config())))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
                return crate::Config::from_toml(&text)
                    .map_err(|e| Error::Bus(format!("the learner's config: {e}")));
            }
        }
        if std::time::Instant::now() >= deadline {
            return Err(Error::Bus(format!(
                "no learner answered on {} within {:.0} s: start `armprior learner --run {}` \
                 (or `armprior train`) first, or check --connect",
                keys.config(),
                wait.as_secs_f64(),
                keys.run()
            )));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// Subscribes to `key` (any key expression); samples land in a bounded [`Inbox`]. Dropping
/// the returned subscriber unsubscribes.
pub fn subscribe(
    session: &zenoh::Session,
    key: &str,
    capacity: usize,
) -> Result<(zenoh::pubsub::Subscriber<()>, Inbox)> {
    let (callback, inbox) = Inbox::bounded(capacity);
    let subscriber = session
        .declare_subscriber(key.to_owned())
        .callback(callback)
        .wait()
        .map_err(|e| Error::Bus(format!("subscribing to {key}: {e}")))?;
    Ok((subscriber, inbox))
}

/// Subscribes to the run's weights with history: a subscriber that joins late gets the
/// learner's cached last weights at once.
pub fn subscribe_weights(
    session: &zenoh::Session,
    keys: &Keys,
    algo: Algo,
    capacity: usize,
) -> Result<(zenoh_ext::AdvancedSubscriber<()>, Inbox)> {
    use zenoh_ext::AdvancedSubscriberBuilderExt as _;
    let (callback, inbox) = Inbox::bounded(capacity);
    let subscriber = session
        .declare_subscriber(keys.weights(algo))
        .history(
            zenoh_ext::HistoryConfig::default()
                .detect_late_publishers()
                .max_samples(1),
        )
        .callback(callback)
        .wait()
        .map_err(|e| Error::Bus(format!("subscribing to {}: {e}", keys.weights(algo))))?;
    Ok((subscriber, inbox))
}

/// The learner's weights publisher: reliable, congestion control Block, with a one-sample
/// cache and publisher detection for late joiners.
pub fn weights_publisher(
    session: &zenoh::Session,
    keys: &Keys,
    algo: Algo,
) -> Result<zenoh_ext::AdvancedPublisher<'static>> {
    use zenoh_ext::AdvancedPublisherBuilderExt as _;
    session
        .declare_publisher(keys.weights(algo))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .reliability(zenoh::qos::Reliability::Reliable)
        .cache(zenoh_ext::CacheConfig::default().max_samples(1))
        .publisher_detection()
        .wait()
        .map_err(|e| Error::Bus(format!("declaring the weights publisher: {e}")))
}

/// Decision-time cost weights from the JSON on `armprior/<run>/planner/costs`, such as
/// `{"energy": 0.1, "smoothness": 0.5}` (unnamed costs are 0): refused unless every weight is
/// a known cost, finite and non-negative.
pub fn decode_cost_weights(bytes: &[u8]) -> Result<crate::CostWeights, Reject> {
    let weights: crate::CostWeights = serde_json::from_slice(bytes)
        .map_err(|e| Reject::BadValue(format!("cost weights JSON: {e}")))?;
    weights
        .validate()
        .map_err(|e| Reject::BadValue(e.to_string()))?;
    Ok(weights)
}

/// Serialises `value` as JSON for the metrics and scorecard keys.
pub fn to_json<T: Serialize>(value: &T) -> Vec<u8> {
    serde_json::to_vec(value).expect("metrics serialise")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn transition(x: f32) -> Transition {
        Transition {
            obs: [x; OBS_DIM],
            action: [0.5, -0.5, 0.0],
            reward: 0.01,
            next_obs: [x + 1.0; OBS_DIM],
            terminated: true,
        }
    }

    #[test]
    fn batch_round_trips_through_the_wire_format() {
        let mut batch = TransitionBatch::new("a0", 7);
        batch.push(&transition(0.5));
        batch.push(&transition(1.5));
        batch.episodes.push(EpisodeSummary {
            seed: 3,
            steps: 2,
            episode_return: 0.4,
            success: true,
        });
        let bytes = encode(&batch);
        // The first byte is the wire version as a postcard varint: 1.
        assert_eq!(bytes[0], 1);
        let back: TransitionBatch = decode(&bytes).unwrap();
        assert_eq!(back, batch);
        back.validate().unwrap();
        assert_eq!(back.get(1), transition(1.5));
    }

    #[test]
    fn decode_names_unknown_versions_and_garbage() {
        let batch = TransitionBatch::new("a0", 0);
        let mut bytes = encode(&batch);
        bytes[0] = 9;
        assert_eq!(
            decode::<TransitionBatch>(&bytes),
            Err(Reject::UnknownVersion(9))
        );
        assert!(matches!(
            decode::<TransitionBatch>(&[1, 0xff, 0xff, 0xff]),
            Err(Reject::Garbage(_))
        ));
        let mut long = encode(&batch);
        long.push(0);
        assert!(matches!(
            decode::<TransitionBatch>(&long),
            Err(Reject::Garbage(m)) if m.contains("1 trailing")
        ));
    }

    #[test]
    fn validate_refuses_wrong_dimensions_and_nan() {
        let mut batch = TransitionBatch::new("a0", 0);
        batch.push(&transition(0.5));
        let mut short = batch.clone();
        short.obs.pop();
        assert!(matches!(short.validate(), Err(Reject::WrongDimensions(_))));
        let mut dims = batch.clone();
        dims.obs_dim = 20;
        assert!(matches!(dims.validate(), Err(Reject::WrongDimensions(_))));
        let mut nan = batch.clone();
        nan.rewards[0] = f32::NAN;
        assert!(matches!(nan.validate(), Err(Reject::BadValue(_))));
        let mut wide = batch;
        wide.actions[0] = 2.0;
        assert!(matches!(wide.validate(), Err(Reject::BadValue(_))));
    }

    #[test]
    fn keys_refuse_names_that_are_not_one_chunk() {
        assert!(Keys::new("exp-1.a_b").is_ok());
        for bad in ["", "a/b", "a*", "x y", &"r".repeat(65)] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
        let keys = Keys::new("r1").unwrap();
        assert_eq!(keys.transitions("a3"), "armprior/r1/transitions/a3");
        assert_eq!(keys.scorecard(250), "armprior/r1/scorecards/250");
    }
}
