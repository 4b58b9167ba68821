//! The bus crate's error type: Zenoh failures named by what was being done, bad names and
//! endpoints, and the core's errors (a config that does not parse) passed through whole.

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A Zenoh call failed; `what` says which (declaring a publisher, opening a session...).
    #[error("bus: {what}: {message}")]
    Zenoh { what: String, message: String },
    /// A key chunk, endpoint or message that cannot be used, with what to fix.
    #[error("bus: {0}")]
    Invalid(String),
    /// A file that cannot be read or written, named.
    #[error("{}: {message}", path.display())]
    File {
        path: std::path::PathBuf,
        message: String,
    },
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
}

/// `Result` with the bus's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Maps a Zenoh error to [`Error::Zenoh`], saying what was being done.
pub fn zenoh_error(what: impl Into<String>) -> impl FnOnce(zenoh::Error) -> Error {
    let what = what.into();
    move |e| Error::Zenoh {
        what,
        message: e.to_string(),
    }
}
