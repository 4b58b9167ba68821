//! Checkpoints: the learner's counters and its algorithm's state, written beside the old
//! checkpoint and swapped in by renames, so a kill at any moment leaves one whole checkpoint
//! (`checkpoint/`, or `checkpoint.old/` mid-swap, which a resume takes).

use std::path::{Path, PathBuf};

use armprior_bus::RejectCounts;
use serde::{Deserialize, Serialize};

use crate::algorithm::Algorithm;
use crate::{Error, Result};

/// The learner's counters, saved with every checkpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub env_steps: u64,
    pub updates: u64,
    pub seconds: f64,
    pub episodes: u64,
    pub successes: u64,
    /// Transition messages refused, by kind (their total is `batches_rejected` in the
    /// metrics); kept with the checkpoint so a resumed run's counts continue.
    #[serde(default)]
    pub rejected: RejectCounts,
    pub batches_lost: u64,
}

/// The checkpoint folder of run folder `out`.
pub fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// The counters of the checkpoint in run folder `out`, if it has one.
pub fn read_counters(out: &Path) -> Result<Counters> {
    let path = checkpoint_dir(out).join("counters.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))
}

/// Writes `path` through a temporary file and a rename, so a reader never sees half of it.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// Saves `algorithm` and `counters` (whose `updates` and `seconds` are taken as given) as the
/// checkpoint of run folder `out`, and exports what `eval --policy` reads.
pub fn save<A: Algorithm>(algorithm: &A, counters: &Counters, out: &Path) -> Result<()> {
    let dir = checkpoint_dir(out);
    let tmp = out.join("checkpoint.tmp");
    let old = out.join("checkpoint.old");
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    algorithm.save(&tmp)?;
    let json = serde_json::to_string_pretty(counters).expect("counters serialise");
    std::fs::write(tmp.join("counters.json"), json + "\n").map_err(io(&tmp))?;
    algorithm.export(out)?;
    let _ = std::fs::remove_dir_all(&old);
    if dir.exists() {
        std::fs::rename(&dir, &old).map_err(io(&dir))?;
    }
    std::fs::rename(&tmp, &dir).map_err(io(&dir))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The algorithm and counters of run folder `out`'s checkpoint.
pub fn load<A: Algorithm>(config: &armprior_common::Config, out: &Path) -> Result<(A, Counters)> {
    let dir = checkpoint_dir(out);
    let old = out.join("checkpoint.old");
    if !dir.is_dir() && old.is_dir() {
        // Killed mid-swap: the old checkpoint is the whole one.
        std::fs::rename(&old, &dir).map_err(io(&old))?;
    }
    let counters = read_counters(out)?;
    let algorithm = A::load(config, &dir, &counters)?;
    Ok((algorithm, counters))
}

/// Attaches `path` to an I/O error.
pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::Checkpoint(format!("{}: {e}", path.display()))
}
