//! The error type of the pure core: bad configuration, bad trajectory files, bad actions.

/// Everything the core can refuse, each with a message that says what to fix.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A configuration value is out of range or the TOML does not parse.
    #[error("invalid config: {0}")]
    Config(String),
    /// A CSV (a trajectory, a learning curve) is malformed; the message names the line or
    /// column.
    #[error("{0}")]
    Csv(String),
    /// A trajectory too short or degenerate for the metrics.
    #[error("trajectory: {0}")]
    Trajectory(String),
    /// An action with a non-finite component.
    #[error("action {0:?} has a non-finite component")]
    NonFiniteAction([f64; crate::N_JOINTS]),
    /// `step` called on an episode that already ended.
    #[error("step called after the episode ended; call reset first")]
    EpisodeOver,
    /// A cost specification such as `energy=0.1,smoothness=0.5` that does not parse.
    #[error("invalid --costs: {0}")]
    Costs(String),
    /// A `--grid` specification that does not parse.
    #[error("invalid --grid {spec:?}: {why}")]
    Grid { spec: String, why: String },
    /// An evaluation that could not run (no policy, a worker that panicked).
    #[error("evaluation: {0}")]
    Evaluation(String),
    /// A run folder whose files cannot be read (the message names the file and the cause).
    #[error("{0}")]
    Run(String),
    /// Policy weights with wrong shapes or non-finite values.
    #[error("invalid policy weights: {0}")]
    Weights(String),
    #[error("{path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
}

/// `Result` with the core's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
