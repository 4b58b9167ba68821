//! The wire codec: binary messages are the wire version ([`WIRE_VERSION`], a postcard varint)
//! then the message in postcard; a receiver checks the version before it reads the rest, so a
//! message from another release is refused by name rather than misread. JSON messages carry
//! `"schema"` ([`JSON_SCHEMA`]) instead, so any Zenoh client reads them without armprior's
//! types. Everything refused is a [`Reject`], counted by kind in [`RejectCounts`].

use serde::{de::DeserializeOwned, Deserialize, Serialize};

/// Version of the binary messages; bump it whenever one of them changes shape.
///
/// 2: transitions carry `truncated` beside `terminated` (version 1 folded the time limit into
/// `terminated` on the actor, with a SAC setting).
/// 3: weights and models travel sealed (signed or not, [`crate::trust::Sealed`]); they and
/// the progress message name the learner's session; transitions carry the count sent.
/// 4: the config travels sealed in a [`crate::messages::ConfigMessage`] that names its run and
/// learner session (it was bare TOML), and the learner publishes the versions it published
/// ([`crate::published::PublishedVersions`]).
pub const WIRE_VERSION: u16 = 4;
/// `"schema"` of the JSON messages (metrics and scorecards).
pub const JSON_SCHEMA: u32 = 1;

/// Why a message from the bus was refused; every role counts each kind.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Reject {
    /// Not a message of the expected shape: bytes postcard cannot read, JSON with a syntax
    /// error, an unknown field or a wrong type. The text says which.
    #[error("malformed message: {0}")]
    Garbage(String),
    #[error("wire version {0}, this build reads version {WIRE_VERSION}")]
    UnknownVersion(u16),
    #[error("wrong dimensions: {0}")]
    WrongDimensions(String),
    /// A message of the right shape holding a value no real sender sends (NaN, out of
    /// range, another run's name).
    #[error("bad value: {0}")]
    BadValue(String),
    /// Weights older than those in use: a replayed message, never applied.
    #[error("weights version {incoming} is older than the version {current} in use")]
    Stale { incoming: u64, current: u64 },
    /// Weights without a signature where the role holds the learner's public key.
    #[error("unsigned (this role only takes weights and configs signed by the run's key)")]
    Unsigned,
    /// Weights signed, but not by the learner's key, or altered after signing.
    #[error("signed by another key than the run's, or altered after signing")]
    BadSignature,
    /// A learner message from a session that is not a live learner of the run (a forged
    /// sender, or a learner that has gone).
    #[error("from session {0:?}, which is not this run's current learner")]
    ForeignSession(String),
}

impl Reject {
    /// Name of the counter in the metrics.
    pub fn counter(&self) -> &'static str {
        match self {
            Self::Garbage(_) => "garbage",
            Self::UnknownVersion(_) => "unknown_version",
            Self::WrongDimensions(_) => "wrong_dimensions",
            Self::BadValue(_) => "bad_value",
            Self::Stale { .. } => "stale",
            Self::Unsigned => "unsigned",
            Self::BadSignature => "bad_signature",
            Self::ForeignSession(_) => "foreign_session",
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
    /// Weights older than those in use (absent from checkpoints of earlier builds).
    #[serde(default)]
    pub stale: u64,
    /// Unsigned weights where signed ones are required.
    #[serde(default)]
    pub unsigned: u64,
    /// Weights whose signature does not check out.
    #[serde(default)]
    pub bad_signature: u64,
    /// Learner messages (weights, progress) from a session that is not a live learner.
    #[serde(default)]
    pub foreign_session: u64,
}

impl RejectCounts {
    pub fn count(&mut self, reject: &Reject) {
        match reject {
            Reject::Garbage(_) => self.garbage += 1,
            Reject::UnknownVersion(_) => self.unknown_version += 1,
            Reject::WrongDimensions(_) => self.wrong_dimensions += 1,
            Reject::BadValue(_) => self.bad_value += 1,
            Reject::Stale { .. } => self.stale += 1,
            Reject::Unsigned => self.unsigned += 1,
            Reject::BadSignature => self.bad_signature += 1,
            Reject::ForeignSession(_) => self.foreign_session += 1,
        }
    }

    pub fn total(&self) -> u64 {
        self.garbage
            + self.unknown_version
            + self.wrong_dimensions
            + self.bad_value
            + self.stale
            + self.unsigned
            + self.bad_signature
            + self.foreign_session
    }

    /// The non-zero counts, `kind n, kind n`, for a log line or an error.
    pub fn summary(&self) -> String {
        [
            ("garbage", self.garbage),
            ("unknown_version", self.unknown_version),
            ("wrong_dimensions", self.wrong_dimensions),
            ("bad_value", self.bad_value),
            ("stale", self.stale),
            ("unsigned", self.unsigned),
            ("bad_signature", self.bad_signature),
            ("foreign_session", self.foreign_session),
        ]
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|(kind, n)| format!("{kind} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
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

/// Serialises `value` as JSON for the metrics and scorecard keys.
pub fn to_json<T: Serialize>(value: &T) -> Vec<u8> {
    serde_json::to_vec(value).expect("metrics serialise")
}

/// Decision-time cost weights from the JSON on `armprior/<run>/planner/costs`, such as
/// `{"energy": 0.1, "smoothness": 0.5}` (unnamed costs are 0): refused unless every weight is
/// a known cost, finite and non-negative.
pub fn decode_cost_weights(bytes: &[u8]) -> Result<armprior_common::CostWeights, Reject> {
    use serde_json::error::Category;
    let weights: armprior_common::CostWeights = serde_json::from_slice(bytes).map_err(|e| {
        let what = match e.classify() {
            Category::Syntax | Category::Eof | Category::Io => "not JSON",
            // serde's text names the field: "unknown field `speed`, expected one of ...".
            Category::Data => "not a cost-weights object",
        };
        Reject::Garbage(format!("cost weights {what}: {e}"))
    })?;
    weights
        .validate()
        .map_err(|e| Reject::BadValue(e.to_string()))?;
    Ok(weights)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::TransitionBatch;

    #[test]
    fn decode_names_unknown_versions_and_garbage() {
        let batch = TransitionBatch::new("a0", 0);
        let mut bytes = encode(&batch);
        // The first byte is the wire version as a postcard varint: 4.
        assert_eq!(bytes[0], 4);
        bytes[0] = 1;
        assert_eq!(
            decode::<TransitionBatch>(&bytes),
            Err(Reject::UnknownVersion(1))
        );
        assert!(matches!(
            decode::<TransitionBatch>(&[4, 0xff, 0xff, 0xff]),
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
    fn cost_weights_refuse_unknown_names_and_negative_values() {
        let w = decode_cost_weights(br#"{"energy": 0.1}"#).unwrap();
        assert_eq!(
            w.label(),
            armprior_common::CostWeights::parse("energy=0.1")
                .unwrap()
                .label()
        );
        // Each refusal says what was wrong (the probe's log called all three "non-finite or
        // out-of-range").
        let unknown = decode_cost_weights(br#"{"speed": 0.1}"#).unwrap_err();
        assert!(matches!(unknown, Reject::Garbage(_)), "{unknown}");
        assert!(
            unknown.to_string().contains("unknown field `speed`"),
            "{unknown}"
        );
        let syntax = decode_cost_weights(br#"{"energy": 0.1"#).unwrap_err();
        assert!(syntax.to_string().contains("not JSON"), "{syntax}");
        let negative = decode_cost_weights(br#"{"energy": -1}"#).unwrap_err();
        assert!(matches!(negative, Reject::BadValue(_)), "{negative}");
        assert!(decode_cost_weights(b"not json").is_err());
    }
}
