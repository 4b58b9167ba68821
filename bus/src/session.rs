//! Zenoh sessions: the mode and endpoints of a role ([`BusOptions`]), and the run's config
//! served by the learner and fetched by every other role.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use armprior_common::{Config, Validated};
use zenoh::Wait as _;

use crate::error::zenoh_error;
use crate::keys::Keys;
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

/// Answers queries on `keys.config()` with `config` as TOML, while the returned queryable
/// lives.
pub fn serve_config(
    session: &zenoh::Session,
    keys: &Keys,
    config: &Config,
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
        .map_err(zenoh_error(format!(
            "declaring the config queryable on {key}"
        )))
}

/// The run's config from its learner, asking until one answers or `wait` has passed.
pub fn fetch_config(
    session: &zenoh::Session,
    keys: &Keys,
    wait: Duration,
) -> Result<Validated<Config>> {
    let deadline = Instant::now() + wait;
    loop {
        let replies = session
            .get(keys.config())
            .timeout(Duration::from_secs(2))
            .wait()
            .map_err(zenoh_error(format!("querying {}", keys.config())))?;
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result() {
                let text = String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned();
                return Config::from_toml(&text)
                    .map_err(|e| Error::Invalid(format!("the learner's config: {e}")));
            }
        }
        if Instant::now() >= deadline {
            return Err(Error::Invalid(format!(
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

/// Closes `session`, flushing what it still has to send; a failure only logs (the role is
/// ending anyway).
pub fn close(session: &zenoh::Session) {
    if let Err(e) = session.close().wait() {
        tracing::debug!("closing the zenoh session: {e}");
    }
}
