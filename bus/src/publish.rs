//! Sending: typed publishers for the binary messages, the weights publisher with its
//! late-joiner cache, best-effort JSON puts for metrics, and liveliness tokens.

use serde::Serialize;
use zenoh::qos::{CongestionControl, Reliability};
use zenoh::Wait as _;

use crate::error::zenoh_error;
use crate::keys::Keys;
use crate::wire::{encode, to_json};
use crate::Result;
use armprior_common::config::Algo;

/// A publisher of one key's binary messages.
pub struct Publisher {
    inner: zenoh::pubsub::Publisher<'static>,
    key: String,
}

impl Publisher {
    /// Encodes `message` behind the wire version and puts it.
    pub fn put<T: Serialize>(&self, message: &T) -> Result<()> {
        self.put_bytes(encode(message))
    }

    /// Puts bytes already encoded.
    pub fn put_bytes(&self, bytes: Vec<u8>) -> Result<()> {
        self.inner
            .put(bytes)
            .wait()
            .map_err(zenoh_error(format!("publishing on {}", self.key)))
    }
}

/// A publisher on `key`; `reliable` adds reliability and congestion control Block (what
/// transitions need: nothing is dropped, a full queue slows the sender down).
pub fn publisher(session: &zenoh::Session, key: &str, reliable: bool) -> Result<Publisher> {
    let builder = session.declare_publisher(key.to_owned());
    let builder = if reliable {
        builder
            .reliability(Reliability::Reliable)
            .congestion_control(CongestionControl::Block)
    } else {
        builder
    };
    let inner = builder
        .wait()
        .map_err(zenoh_error(format!("declaring a publisher on {key}")))?;
    Ok(Publisher {
        inner,
        key: key.to_owned(),
    })
}

/// The learner's weights publisher: reliable, congestion control Block, with a one-sample
/// cache and publisher detection for late joiners.
pub struct WeightsPublisher {
    inner: zenoh_ext::AdvancedPublisher<'static>,
}

impl WeightsPublisher {
    pub fn new(session: &zenoh::Session, keys: &Keys, algo: Algo) -> Result<Self> {
        use zenoh_ext::AdvancedPublisherBuilderExt as _;
        let inner = session
            .declare_publisher(keys.weights(algo))
            .congestion_control(CongestionControl::Block)
            .reliability(Reliability::Reliable)
            .cache(zenoh_ext::CacheConfig::default().max_samples(1))
            .publisher_detection()
            .wait()
            .map_err(zenoh_error("declaring the weights publisher"))?;
        Ok(Self { inner })
    }

    /// Puts one encoded weights (or model) message.
    pub fn put(&self, bytes: Vec<u8>) -> Result<()> {
        self.inner
            .put(bytes)
            .wait()
            .map_err(zenoh_error("publishing weights"))
    }
}

/// Puts `value` as JSON on `key`, best effort: live metrics are lost rather than holding a
/// role up, and the next put replaces them anyway.
pub fn put_json<T: Serialize>(session: &zenoh::Session, key: &str, value: &T) {
    if let Err(e) = session.put(key, to_json(value)).wait() {
        tracing::debug!(%key, "metrics put failed: {e}");
    }
}

/// Puts `value` as JSON on `key`, reporting failure (scorecards).
pub fn put_json_reliable<T: Serialize>(
    session: &zenoh::Session,
    key: &str,
    value: &T,
) -> Result<()> {
    session
        .put(key, to_json(value))
        .wait()
        .map_err(zenoh_error(format!("publishing on {key}")))
}

/// Declares role `role`'s liveliness token `armprior/<run>/alive/<role>/<id>`; the role is
/// listed as up while the token lives.
pub fn alive(
    session: &zenoh::Session,
    keys: &Keys,
    role: &str,
    id: &str,
) -> Result<zenoh::liveliness::LivelinessToken> {
    session
        .liveliness()
        .declare_token(keys.alive(role, id))
        .wait()
        .map_err(zenoh_error("declaring the liveliness token"))
}
