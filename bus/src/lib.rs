//! The bus every role talks over, defined once: the Zenoh key expressions ([`keys`]), the
//! versioned wire codec and what it refuses ([`wire`]), every message ([`messages`]), sessions
//! ([`session`]), bounded inboxes ([`inbox`]), typed publishers and liveliness ([`publish`]).
//! What actors and evaluators run on the weights that arrive is the `armprior-agent` crate.
//!
//! | key expression | payload | sender |
//! |---|---|---|
//! | `armprior/<run>/transitions/<actor>` | [`TransitionBatch`], postcard | each actor |
//! | `armprior/<run>/weights/sac` | [`WeightsMessage`], postcard, [sealed](trust::Sealed), cached for late joiners | SAC learner |
//! | `armprior/<run>/weights/planet` | [`ModelMessage`], postcard, [sealed](trust::Sealed), cached for late joiners | PlaNet model trainer |
//! | `armprior/<run>/planner/costs` | JSON `CostWeights` | an operator (anyone on a plain bus): the decision-time costs of planning actors and evaluators |
//! | `armprior/<run>/learner/progress` | [`Progress`], postcard | learner |
//! | `armprior/<run>/learner/published` | [`PublishedVersions`], postcard: the latest versions published, what scorecards are checked against | learner |
//! | `armprior/<run>/config` | [`ConfigMessage`] (the resolved config, TOML, with the run and the learner's session), postcard, [sealed](trust::Sealed) (a queryable) | learner |
//! | `armprior/<run>/metrics/<role>/<id>` | JSON [`LearnerMetrics`], [`ActorMetrics`], [`EvaluatorMetrics`] | every role |
//! | `armprior/<run>/scorecards/<policy_version>` | JSON [`ScorecardMessage`] | evaluators |
//! | `armprior/<run>/alive/<role>/<id>` | liveliness token (a learner's id is its session id) | every role |
//!
//! Trust: receivers believe learner messages only from a live learner session, in version
//! order, and signed where they hold the learner's key ([`gate`], [`trust`]);
//! `armprior secure init` ([`secure`]) makes the mTLS, password and access-control files
//! that let the router refuse a put from a role that has no business there.
//!
//! Flow control: transitions go out reliably with congestion control Block, and every actor
//! keeps at most `bus.max_in_flight` transitions that the learner has not acknowledged in its
//! [`Progress`] message, so the learner can hold its update-to-data ratio however many actors
//! feed it. Nothing blocks inside a Zenoh callback: receivers hand samples to a bounded
//! [`Inbox`] and count what did not fit.
//!
//! Every role calls Zenoh's synchronous API (`.wait()`) from plain threads: Zenoh panics when
//! driven from a current-thread tokio runtime.

pub mod error;
pub mod gate;
pub mod inbox;
pub mod keys;
pub mod log;
pub mod messages;
pub mod publish;
pub mod published;
pub mod secure;
pub mod session;
pub mod trust;
pub mod wire;

pub use error::{Error, Result};
pub use gate::{session_id, Learners, WeightsGate};
pub use inbox::{
    subscribe, subscribe_weights, watch_alive, watch_role, watch_role_with, Envelope, Inbox,
    InboxLimits, Roster, Subscription,
};
pub use keys::{chunk, name_hash, sweep_table, Keys, EVERY_RUNS_PUBLISHED, EVERY_RUNS_SCORECARDS};
pub use log::RefusalLog;
pub use messages::{
    ActorMetrics, ConfigMessage, EpisodeSummary, EvaluatorMetrics, LearnerMetrics, ModelMessage,
    NamedTensor, Progress, ScorecardMessage, Stamp, Stamped, SweepTable, SweepTrialStatus,
    TransitionBatch, WeightsMessage,
};
pub use publish::{alive, publisher, put_json, put_json_reliable, Publisher, WeightsPublisher};
pub use published::{Ledger, PublishedVersion, PublishedVersions, Verdict};
pub use session::{close, fetch_config, serve_config, BusOptions, FetchedConfig, Mode};
pub use trust::{PublicKey, Signer, Trust, Verify};
pub use wire::{
    decode, decode_cost_weights, encode, to_json, Reject, RejectCounts, JSON_SCHEMA, WIRE_VERSION,
};
/// The session every role is handed (Zenoh's), so roles need not name zenoh themselves.
pub use zenoh::Session;
