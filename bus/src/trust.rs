//! Signed weights. The learner signs every weights (and model) message with an Ed25519 key
//! that `armprior secure init` made; actors and evaluators holding the public key refuse
//! messages that are unsigned or signed by another key. The key material reaches a role in
//! its Zenoh config file (`--zenoh-config`), under `metadata.armprior`, a part Zenoh carries
//! without reading:
//!
//! ```json5
//! metadata: { armprior: { role: "actor", weights_public_key: "<64 hex digits>" } }
//! metadata: { armprior: { role: "learner", weights_signing_key: "/abs/path/weights.key" } }
//! ```
//!
//! On the wire a weights payload is a [`Sealed`] message: the encoded weights message and its
//! signature (empty when the learner has no key: a plain run).
//!
//! Ed25519 comes from ring, which Zenoh's TLS (rustls) already builds; a second signature
//! crate would only add build time.

use std::path::{Path, PathBuf};

use ring::signature::{Ed25519KeyPair, KeyPair as _, UnparsedPublicKey, ED25519};
use serde::{Deserialize, Serialize};

use crate::wire::{self, Reject};
use crate::{Error, Result};

/// A weights payload: `body` is a weights or model message as [`wire::encode`] wrote it,
/// `signature` the learner's Ed25519 signature of `body` (64 bytes), or empty if unsigned.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Sealed {
    pub body: Vec<u8>,
    pub signature: Vec<u8>,
}

/// The learner's signing key.
pub struct Signer {
    key: Ed25519KeyPair,
}

impl std::fmt::Debug for Signer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Signer")
            .field("public_key", &self.public_key().hex())
            .finish()
    }
}

impl Signer {
    /// A fresh key; returns it with its PKCS#8 document (what [`Signer::read`] reads back).
    pub fn generate() -> Result<(Self, Vec<u8>)> {
        let rng = ring::rand::SystemRandom::new();
        let pkcs8 = Ed25519KeyPair::generate_pkcs8(&rng)
            .map_err(|_| Error::Invalid("the system random source failed".into()))?;
        let signer = Self::from_pkcs8(pkcs8.as_ref())?;
        Ok((signer, pkcs8.as_ref().to_vec()))
    }

    fn from_pkcs8(pkcs8: &[u8]) -> Result<Self> {
        let key = Ed25519KeyPair::from_pkcs8(pkcs8)
            .map_err(|e| Error::Invalid(format!("not an Ed25519 PKCS#8 key: {e}")))?;
        Ok(Self { key })
    }

    /// Reads the key `armprior secure init` wrote (`weights.key`, PKCS#8 DER).
    pub fn read(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::File {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        Self::from_pkcs8(&bytes).map_err(|e| Error::File {
            path: path.to_owned(),
            message: e.to_string(),
        })
    }

    pub fn public_key(&self) -> PublicKey {
        let mut key = [0; 32];
        key.copy_from_slice(self.key.public_key().as_ref());
        PublicKey(key)
    }

    /// `body` (an encoded weights or model message) signed and sealed: what goes on the
    /// weights key.
    pub fn seal(&self, body: Vec<u8>) -> Vec<u8> {
        let signature = self.key.sign(&body).as_ref().to_vec();
        wire::encode(&Sealed { body, signature })
    }
}

/// `body` sealed by `signer`, or without a signature when there is none (a plain run).
pub fn seal(signer: Option<&Signer>, body: Vec<u8>) -> Vec<u8> {
    match signer {
        Some(signer) => signer.seal(body),
        None => wire::encode(&Sealed {
            body,
            signature: Vec::new(),
        }),
    }
}

/// The learner's public key, as actors and evaluators hold it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PublicKey(pub [u8; 32]);

impl PublicKey {
    /// The 64 hex digits the role configs carry.
    pub fn hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    pub fn from_hex(hex: &str) -> Result<Self> {
        let bad = || {
            Error::Invalid(format!(
                "weights_public_key {hex:?}: expected 64 hex digits (an Ed25519 public key, \
                 as `armprior secure init` writes it)"
            ))
        };
        if hex.len() != 64 || !hex.is_ascii() {
            return Err(bad());
        }
        let mut key = [0; 32];
        for (i, byte) in key.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
        }
        Ok(Self(key))
    }
}

/// What a receiver requires of a weights payload.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Verify {
    /// A plain run: signatures are not checked (none can be: there is no key).
    #[default]
    Nothing,
    /// Only payloads signed by this key are opened.
    SignedBy(PublicKey),
}

impl Verify {
    /// The body of a sealed payload, once its signature (if required) checks out.
    pub fn open(&self, payload: &[u8]) -> Result<Vec<u8>, Reject> {
        let sealed: Sealed = wire::decode(payload)?;
        match self {
            Self::Nothing => Ok(sealed.body),
            Self::SignedBy(_) if sealed.signature.is_empty() => Err(Reject::Unsigned),
            Self::SignedBy(key) => UnparsedPublicKey::new(&ED25519, &key.0)
                .verify(&sealed.body, &sealed.signature)
                .map(|()| sealed.body)
                .map_err(|_| Reject::BadSignature),
        }
    }
}

/// The layout of the credentials `armprior secure init` writes, in `metadata.armprior.
/// credentials` of every config it writes. 2: configs travel signed, credentials may be
/// scoped to runs, and the router's ACL names each run's keys. Files of an older layout
/// (no field) are refused with how to make new ones: their ACL lets a planner answer any
/// run's config and an evaluator score any run.
pub const CREDENTIALS_VERSION: u32 = 2;

/// armprior's part of a role's Zenoh config file (`metadata.armprior`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trust {
    /// The role these credentials are for (a check against running them as another role).
    #[serde(default)]
    pub role: Option<String>,
    /// The layout version of the credentials ([`CREDENTIALS_VERSION`]).
    #[serde(default)]
    pub credentials: Option<u32>,
    /// The run these credentials are scoped to (`secure init --run`); none: every run.
    #[serde(default)]
    pub run: Option<String>,
    /// The learner's Ed25519 public key, hex: actors and evaluators then refuse weights not
    /// signed by it.
    #[serde(default)]
    pub weights_public_key: Option<String>,
    /// The learner's (or model trainer's) signing key file.
    #[serde(default)]
    pub weights_signing_key: Option<PathBuf>,
}

impl Trust {
    /// What receivers of weights check, from `weights_public_key`.
    pub fn verify(&self) -> Result<Verify> {
        match &self.weights_public_key {
            Some(hex) => Ok(Verify::SignedBy(PublicKey::from_hex(hex)?)),
            None => Ok(Verify::Nothing),
        }
    }

    /// The learner's signer, from `weights_signing_key`.
    pub fn signer(&self) -> Result<Option<Signer>> {
        self.weights_signing_key
            .as_deref()
            .map(Signer::read)
            .transpose()
    }

    /// Refuses credentials from an older `secure init`, and credentials scoped to another run
    /// than `run` (none: the router, which serves every run); a config with no `role` (not
    /// made by `secure init`) passes.
    pub fn check_scope(&self, run: Option<&str>) -> Result<()> {
        if self.role.is_none() {
            return Ok(());
        }
        if self.credentials != Some(CREDENTIALS_VERSION) {
            return Err(Error::Invalid(format!(
                "these credentials were made by an older `armprior secure init` (layout {}, \
                 this build reads {CREDENTIALS_VERSION}: configs are now signed and \
                 credentials scoped to runs): make new ones with `armprior secure init DIR \
                 --force --run RUN` and give every role its new files",
                self.credentials.map_or("1".into(), |v| v.to_string())
            )));
        }
        match (&self.run, run) {
            (Some(theirs), Some(run)) if theirs != run => Err(Error::Invalid(format!(
                "these credentials are scoped to run {theirs:?}, not {run:?}: pass --run \
                 {theirs}, or use the files `armprior secure init --run {run}` wrote for it"
            ))),
            _ => Ok(()),
        }
    }

    /// Refuses credentials made for a role other than `roles` (say, an actor's config given
    /// to the learner: the router would refuse every put it makes, one at a time).
    pub fn check_role(&self, roles: &[&str]) -> Result<()> {
        match &self.role {
            Some(theirs) if !roles.contains(&theirs.as_str()) => Err(Error::Invalid(format!(
                "this Zenoh config holds the credentials of the {theirs} role, not {}: pass \
                 the {}.json5 that `armprior secure init` wrote",
                roles.join(" or "),
                roles[0]
            ))),
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_signed_by_another_key_or_unsigned_are_refused() {
        let (learner, _) = Signer::generate().unwrap();
        let (forger, _) = Signer::generate().unwrap();
        let verify = Verify::SignedBy(learner.public_key());
        let body = wire::encode(&(7u64, "weights".to_owned()));
        assert_eq!(verify.open(&learner.seal(body.clone())).unwrap(), body);
        assert_eq!(
            verify.open(&forger.seal(body.clone())),
            Err(Reject::BadSignature)
        );
        assert_eq!(
            verify.open(&seal(None, body.clone())),
            Err(Reject::Unsigned)
        );
        // One flipped bit of the body breaks the signature.
        let mut sealed: Sealed = wire::decode(&learner.seal(body.clone())).unwrap();
        sealed.body[3] ^= 1;
        assert_eq!(
            verify.open(&wire::encode(&sealed)),
            Err(Reject::BadSignature)
        );
        // A plain run opens both.
        assert_eq!(
            Verify::Nothing.open(&seal(None, body.clone())).unwrap(),
            body
        );
        assert_eq!(
            Verify::Nothing.open(&forger.seal(body.clone())).unwrap(),
            body
        );
    }

    #[test]
    fn public_keys_round_trip_through_hex_and_bad_hex_is_named() {
        let (signer, pkcs8) = Signer::generate().unwrap();
        let key = signer.public_key();
        assert_eq!(key.hex().len(), 64);
        assert_eq!(PublicKey::from_hex(&key.hex()).unwrap(), key);
        assert!(PublicKey::from_hex("abc").is_err());
        assert!(PublicKey::from_hex(&"zz".repeat(32)).is_err());
        // The PKCS#8 document reads back to the same key.
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("weights.key");
        std::fs::write(&path, pkcs8).unwrap();
        assert_eq!(Signer::read(&path).unwrap().public_key(), key);
        std::fs::write(&path, b"not a key").unwrap();
        let err = Signer::read(&path).unwrap_err().to_string();
        assert!(err.contains("weights.key"), "{err}");
    }

    #[test]
    fn credentials_of_another_role_are_refused_by_name() {
        let trust = Trust {
            role: Some("actor".into()),
            ..Trust::default()
        };
        assert!(trust.check_role(&["actor"]).is_ok());
        let err = trust.check_role(&["learner"]).unwrap_err().to_string();
        assert!(
            err.contains("actor role") && err.contains("learner.json5"),
            "{err}"
        );
    }
}
