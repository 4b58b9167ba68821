//! Zenoh sessions: the mode and endpoints of a role ([`BusOptions`]), and the run's config
//! served by the learner and fetched by every other role.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use armprior_common::{Config, Validated};
use zenoh::Wait as _;

use crate::error::zenoh_error;
use crate::gate::{session_id, Learners};
use crate::keys::Keys;
use crate::messages::ConfigMessage;
use crate::trust::{Signer, Verify};
use crate::wire::{Reject, RejectCounts};
use crate::{Error, Result};

/// The endpoints and mode of a Zenoh session.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BusOptions {
    pub mode: Mode,
    /// Where to accept connections, e.g. `tcp/127.0.0.1:7447`. None by default: listeners
    /// otherwise default to every interface.
    pub listen: Vec<String>,
    /// Where to connect, e.g. `tcp/10.0.0.5:7447` (a router or `zenohd`).
    pub connect: Vec<String>,
    /// A Zenoh config file (JSON5, as `zenohd -c` takes; `armprior secure init` writes one
    /// per role) that armprior's own settings (mode, endpoints, timestamping, multicast
    /// scouting off) are merged over.
    pub config_file: Option<PathBuf>,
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
            config_file: None,
        }
    }

    /// The same, with `config_file` as the base config.
    pub fn with_config_file(mut self, config_file: Option<PathBuf>) -> Self {
        self.config_file = config_file;
        self
    }

    fn base_config(&self) -> Result<zenoh::Config> {
        match &self.config_file {
            None => Ok(zenoh::Config::default()),
            Some(path) => zenoh::Config::from_file(path).map_err(|e| Error::File {
                path: path.clone(),
                message: format!("not a Zenoh config (JSON5, as zenohd -c takes): {e}"),
            }),
        }
    }

    /// armprior's part of the config file (`metadata.armprior`: the role the credentials
    /// are for, the weights keys); empty without a file.
    pub fn trust(&self) -> Result<crate::trust::Trust> {
        let Some(path) = &self.config_file else {
            return Ok(crate::trust::Trust::default());
        };
        let config = self.base_config()?;
        let metadata: serde_json::Value = config
            .get_json("metadata")
            .ok()
            .and_then(|json| serde_json::from_str(&json).ok())
            .unwrap_or_default();
        match metadata.get("armprior") {
            None | Some(serde_json::Value::Null) => Ok(crate::trust::Trust::default()),
            Some(value) => serde_json::from_value(value.clone()).map_err(|e| Error::File {
                path: path.clone(),
                message: format!("metadata.armprior: {e}"),
            }),
        }
    }

    /// The Zenoh config: the mode, explicit endpoints, multicast scouting off.
    pub fn zenoh_config(&self) -> Result<zenoh::Config> {
        for endpoint in self.listen.iter().chain(&self.connect) {
            if !endpoint.contains('/') {
                return Err(Error::Invalid(format!(
                    "endpoint {endpoint:?}: write it as tcp/HOST:PORT"
                )));
            }
        }
        let mut config = self.base_config()?;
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
                .map_err(|e| Error::Invalid(format!("zenoh config {key} = {value}: {e}")))?;
        }
        Ok(config)
    }

    /// Opens the session (blocking until Zenoh has its listeners up, or the connection for a
    /// client).
    pub fn open(&self) -> Result<zenoh::Session> {
        let config = self.zenoh_config()?;
        zenoh::open(config).wait().map_err(zenoh_error(format!(
            "opening a zenoh {:?} session (listen {:?}, connect {:?}{})",
            self.mode,
            self.listen,
            self.connect,
            self.config_file
                .as_ref()
                .map_or(String::new(), |p| format!(", config {}", p.display()))
        )))
    }
}

/// Answers queries on `keys.config()` with `config` in a [`ConfigMessage`] naming the run and
/// this session, sealed and signed by `signer` where there is one, while the returned
/// queryable lives.
pub fn serve_config(
    session: &zenoh::Session,
    keys: &Keys,
    config: &Config,
    signer: Option<&Signer>,
) -> Result<zenoh::query::Queryable<()>> {
    let message = ConfigMessage {
        run: keys.run().to_owned(),
        learner: session_id(session),
        toml: config.to_toml(),
    };
    let sealed = crate::trust::seal(signer, crate::wire::encode(&message));
    let key = keys.config();
    session
        .declare_queryable(&key)
        .callback(move |query| {
            if let Err(e) = query.reply(query.key_expr().clone(), sealed.clone()).wait() {
                tracing::warn!("answering a config query: {e}");
            }
        })
        .wait()
        .map_err(zenoh_error(format!(
            "declaring the config queryable on {key}"
        )))
}

/// The run's config as [`fetch_config`] took it.
#[derive(Debug)]
pub struct FetchedConfig {
    pub config: Validated<Config>,
    /// The learner session that served it.
    pub learner: String,
    /// Replies refused before it, by kind: unsigned or signed by another key, for another
    /// run, from a session that is no live learner of the run, or not a config at all.
    pub refused: RejectCounts,
}

/// How long a reply from a session not yet known as a learner waits for that session's
/// liveliness token before it is refused: the learner serves its config a moment before its
/// token is up.
const TOKEN_GRACE: Duration = Duration::from_secs(3);

/// The run's config from its learner, asking until a reply passes or `wait` has passed.
/// A reply is taken only if `verify` opens it (signed by the run's key where the role holds
/// one), it names this run, and it comes from a live learner session of the run; any other
/// reply is counted, skipped and named in the error should no good one come.
pub fn fetch_config(
    session: &zenoh::Session,
    keys: &Keys,
    verify: Verify,
    wait: Duration,
) -> Result<FetchedConfig> {
    let learners = Learners::watch(session, keys)?;
    let deadline = Instant::now() + wait;
    let mut refused = RejectCounts::default();
    let mut last_refusal = None;
    loop {
        // Every queryable on the key answers and every reply is read: Zenoh's defaults ask
        // only the best-matching queryable and keep one reply per key, so a forger's reply
        // could be the only one heard.
        let replies = session
            .get(keys.config())
            .target(zenoh::query::QueryTarget::All)
            .consolidation(zenoh::query::ConsolidationMode::None)
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(zenoh_error(format!("querying {}", keys.config())))?;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else { continue };
            match open_config(&sample.payload().to_bytes(), keys, verify, &learners) {
                Ok(message) => {
                    let config = Config::from_toml(&message.toml)
                        .map_err(|e| Error::Invalid(format!("the learner's config: {e}")))?;
                    if refused.total() > 0 {
                        tracing::warn!(
                            refused = refused.total(),
                            "took the run's config from learner {} after refusing replies \
                             ({})",
                            message.learner,
                            refused.summary()
                        );
                    }
                    return Ok(FetchedConfig {
                        config,
                        learner: message.learner,
                        refused,
                    });
                }
                Err(reject) => {
                    tracing::warn!("refused a reply to the config query: {reject}");
                    refused.count(&reject);
                    last_refusal = Some(reject);
                }
            }
        }
        if Instant::now() >= deadline {
            let what = match &last_refusal {
                None => String::new(),
                Some(last) => format!(
                    "; refused {} repl{} ({}), the last: {last}",
                    refused.total(),
                    if refused.total() == 1 { "y" } else { "ies" },
                    refused.summary()
                ),
            };
            return Err(Error::Invalid(format!(
                "no learner answered on {} within {:.1} s{what}: start `armprior learner --run \
                 {}` (or `armprior train`) first, or check --connect and that this role's \
                 credentials were made for the run's",
                keys.config(),
                wait.as_secs_f64(),
                keys.run()
            )));
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The checks of [`fetch_config`] on one reply.
fn open_config(
    payload: &[u8],
    keys: &Keys,
    verify: Verify,
    learners: &Learners,
) -> std::result::Result<ConfigMessage, Reject> {
    let body = verify.open(payload)?;
    let message: ConfigMessage = crate::wire::decode(&body)?;
    if message.run != keys.run() {
        return Err(Reject::BadValue(format!(
            "a config for run {:?}, not {:?}",
            message.run,
            keys.run()
        )));
    }
    if !learners.wait_until_live(&message.learner, TOKEN_GRACE) {
        return Err(Reject::ForeignSession(message.learner));
    }
    Ok(message)
}

/// Closes `session`, flushing what it still has to send; a failure only logs (the role is
/// ending anyway).
pub fn close(session: &zenoh::Session) {
    if let Err(e) = session.close().wait() {
        tracing::debug!("closing the zenoh session: {e}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trust::seal;

    /// Serves `message` sealed by `signer` on `keys.config()` (what a forger with its own
    /// key, or another run's learner, would answer).
    fn serve_raw(
        session: &zenoh::Session,
        keys: &Keys,
        message: &ConfigMessage,
        signer: &Signer,
    ) -> zenoh::query::Queryable<()> {
        let sealed = seal(Some(signer), crate::wire::encode(message));
        session
            .declare_queryable(keys.config())
            .callback(move |q| {
                let _ = q.reply(q.key_expr().clone(), sealed.clone()).wait();
            })
            .wait()
            .unwrap()
    }

    #[test]
    fn forged_config_replies_are_skipped_and_counted_until_the_learners_own() {
        let session = BusOptions::default().open().unwrap();
        let keys = Keys::new("cfg").unwrap();
        let me = session_id(&session);
        // The forger shares the learner's live session id (anyone can read it): only the
        // signature and the run name tell its replies apart.
        let _token = crate::alive(&session, &keys, "learner", &me).unwrap();
        let (learner, _) = Signer::generate().unwrap();
        let (forger, _) = Signer::generate().unwrap();
        let mut forged = Config::default();
        forged.env.episode_steps = 20;
        let _forgery = serve_raw(
            &session,
            &keys,
            &ConfigMessage {
                run: "cfg".into(),
                learner: me.clone(),
                toml: forged.to_toml(),
            },
            &forger,
        );
        // Another run's real config, signed with the run's key, replayed here.
        let _replay = serve_raw(
            &session,
            &keys,
            &ConfigMessage {
                run: "other".into(),
                learner: me.clone(),
                toml: forged.to_toml(),
            },
            &learner,
        );
        let verify = Verify::SignedBy(learner.public_key());
        // With no real reply, the wait ends in an error that names what was refused.
        let err = fetch_config(&session, &keys, verify, Duration::from_millis(500))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("bad_signature") && err.contains("bad_value"),
            "{err}"
        );
        // The learner's own comes up later; it is taken, and the refusals are counted.
        let serve_later = {
            let session = session.clone();
            let keys = keys.clone();
            std::thread::spawn(move || {
                std::thread::sleep(Duration::from_millis(700));
                serve_config(&session, &keys, &Config::default(), Some(&learner)).unwrap()
            })
        };
        let fetched = fetch_config(&session, &keys, verify, Duration::from_secs(20)).unwrap();
        let _real = serve_later.join().unwrap();
        assert_eq!(
            fetched.config.env.episode_steps,
            Config::default().env.episode_steps
        );
        assert_eq!(fetched.learner, me);
        assert!(fetched.refused.bad_signature >= 1, "{:?}", fetched.refused);
        assert!(fetched.refused.bad_value >= 1, "{:?}", fetched.refused);
        crate::close(&session);
    }
}
