//! The process's one stop flag: the first SIGINT or SIGTERM (Ctrl-C, `docker compose stop`,
//! `kill`) sets it, every role polls it, and the learner takes the updates it owes,
//! checkpoints and returns, so the run resumes with `--resume` from where it stopped. A second
//! signal exits at once with status 130.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use anyhow::Context as _;
use signal_hook::consts::{SIGINT, SIGTERM};

/// Installs the handlers and returns the flag they set.
pub fn on_signal() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [SIGINT, SIGTERM] {
        // Registered before the flag's own handler, so the first signal finds the flag unset
        // (and only sets it) and a second finds it set and exits.
        signal_hook::flag::register_conditional_shutdown(signal, 130, Arc::clone(&stop))
            .context("installing the second-signal exit")?;
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("installing the stop handler")?;
    }
    Ok(stop)
}
