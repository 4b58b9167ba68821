//! The bus every role talks over, defined once: the Zenoh key expressions ([`keys`]), the
//! versioned wire codec and what it refuses ([`wire`]), every message ([`messages`]), sessions
//! ([`session`]), bounded inboxes ([`inbox`]), typed publishers and liveliness ([`publish`]),
//! and the agents actors and evaluators run on the weights that arrive ([`agent`]).
//!
//! | key expression | payload | sender |
//! |---|---|---|
//! | `armprior/<run>/transitions/<actor>` | [`TransitionBatch`], postcard | each actor |
//! | `armprior/<run>/weights/sac` | [`WeightsMessage`], postcard, cached for late joiners | SAC learner |
//! | `armprior/<run>/weights/planet` | [`ModelMessage`], postcard, cached for late joiners | PlaNet model trainer |
//! | `armprior/<run>/planner/costs` | JSON `CostWeights` | anyone: the decision-time costs of planning actors and evaluators |
//! | `armprior/<run>/learner/progress` | [`Progress`], postcard | learner |
//! | `armprior/<run>/config` | the resolved config, TOML (a queryable) | learner |
//! | `armprior/<run>/metrics/<role>/<id>` | JSON [`LearnerMetrics`], [`ActorMetrics`], [`EvaluatorMetrics`] | every role |
//! | `armprior/<run>/scorecards/<policy_version>` | JSON [`ScorecardMessage`] | evaluators |
//! | `armprior/<run>/alive/<role>/<id>` | liveliness token | every role |
//!
//! Flow control: transitions go out reliably with congestion control Block, and every actor
//! keeps at most `bus.max_in_flight` transitions that the learner has not acknowledged in its
//! [`Progress`] message, so the learner can hold its update-to-data ratio however many actors
//! feed it. Nothing blocks inside a Zenoh callback: receivers hand samples to a bounded
//! [`Inbox`] and count what did not fit.
//!
//! Every role calls Zenoh's synchronous API (`.wait()`) from plain threads: Zenoh panics when
//! driven from a current-thread tokio runtime.

pub mod agent;
pub mod error;
pub mod inbox;
pub mod keys;
pub mod log;
pub mod messages;
pub mod publish;
pub mod session;
pub mod wire;

pub use agent::{take_cost_weights, Agent, ArmPolicy, Refused, SacAgent, WeightsUpdate};
pub use error::{Error, Result};
pub use inbox::{
    subscribe, subscribe_weights, watch_alive, Envelope, Inbox, InboxLimits, Subscription,
};
pub use keys::{chunk, Keys};
pub use log::RefusalLog;
pub use messages::{
    ActorMetrics, EpisodeSummary, EvaluatorMetrics, LearnerMetrics, ModelMessage, NamedTensor,
    Progress, ScorecardMessage, TransitionBatch, WeightsMessage,
};
pub use publish::{alive, publisher, put_json, put_json_reliable, Publisher, WeightsPublisher};
pub use session::{close, fetch_config, serve_config, BusOptions, Mode};
pub use wire::{
    decode, decode_cost_weights, encode, to_json, Reject, RejectCounts, JSON_SCHEMA, WIRE_VERSION,
};
/// The session every role is handed (Zenoh's), so roles need not name zenoh themselves.
pub use zenoh::Session;
