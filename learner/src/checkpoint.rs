//! Checkpoints: the learner's counters and its algorithm's state, written beside the old
//! checkpoint and swapped in by renames, so a kill at any moment leaves one whole checkpoint
//! (`checkpoint/`, or `checkpoint.old/` mid-swap, which a resume takes).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use armprior_bus::RejectCounts;
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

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
    /// Transitions stepped by actors that never arrived (absent before wire version 3).
    #[serde(default)]
    pub transitions_lost: u64,
}

/// The checkpoint folder of run folder `out`.
pub fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// Whether run folder `out` holds a checkpoint (whole, or mid-swap as `checkpoint.old`).
pub fn exists(out: &Path) -> bool {
    checkpoint_dir(out).is_dir() || out.join("checkpoint.old").is_dir()
}

/// A run folder killed mid-swap holds `checkpoint.old` and no `checkpoint`: the old one is
/// the whole one, so it is put back first.
pub fn recover(out: &Path) -> Result<()> {
    let dir = checkpoint_dir(out);
    let old = out.join("checkpoint.old");
    if !dir.is_dir() && old.is_dir() {
        std::fs::rename(&old, &dir).map_err(io(&old))?;
    }
    Ok(())
}

/// The counters of the checkpoint in run folder `out` (after [`recover`]), checked for what
/// counters can be: at most as many successes as episodes, finite seconds.
pub fn read_counters(out: &Path) -> Result<Counters> {
    recover(out)?;
    let path = checkpoint_dir(out).join("counters.json");
    let text = std::fs::read_to_string(&path).map_err(io(&path))?;
    let counters: Counters = serde_json::from_str(&text)
        .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
    if counters.successes > counters.episodes
        || !(counters.seconds.is_finite() && counters.seconds >= 0.0)
    {
        return Err(Error::Checkpoint(format!(
            "{}: {} successes in {} episodes after {} s cannot be",
            path.display(),
            counters.successes,
            counters.episodes,
            counters.seconds
        )));
    }
    Ok(counters)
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
    let counters = read_counters(out)?;
    let schedule = A::schedule(config);
    let counted = counters.env_steps.saturating_sub(schedule.learning_starts);
    if counters.updates as f64 > schedule.update_to_data_ratio * counted as f64 + 1.0 {
        return Err(Error::Checkpoint(format!(
            "{}: {} updates for {} steps is more than update_to_data_ratio {} allows",
            checkpoint_dir(out).join("counters.json").display(),
            counters.updates,
            counters.env_steps,
            schedule.update_to_data_ratio
        )));
    }
    let algorithm = A::load(config, &checkpoint_dir(out), &counters)?;
    Ok((algorithm, counters))
}

/// Attaches `path` to an I/O error.
pub fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::Checkpoint(format!("{}: {e}", path.display()))
}

/// Reads a safetensors file into a map by name.
pub fn read_named(path: &Path) -> Result<HashMap<String, Tensor>> {
    if !path.is_file() {
        return Err(Error::Checkpoint(format!("missing {}", path.display())));
    }
    Ok(Tensor::read_safetensors(path)?.into_iter().collect())
}

/// Copies each `saved` tensor into the like-named slot of `slots`, refusing a missing name or
/// a shape or kind that differs (before writing anything). SAC's flat networks and
/// their Adam restore with it, as PlaNet's `adam.rs` does.
pub fn copy_named(
    slots: Vec<(String, Tensor)>,
    saved: &HashMap<String, Tensor>,
    path: &Path,
) -> Result<()> {
    let bad = |why: String| Error::Checkpoint(format!("{}: {why}", path.display()));
    // Check everything before writing anything, so a bad file leaves the network whole.
    for (name, slot) in &slots {
        let t = saved.get(name).ok_or_else(|| bad(format!("no {name}")))?;
        if t.size() != slot.size() || t.kind() != Kind::Float {
            return Err(bad(format!(
                "{name} is {:?} {:?}, expected Float {:?}",
                t.kind(),
                t.size(),
                slot.size()
            )));
        }
    }
    tch::no_grad(|| {
        for (name, mut slot) in slots {
            slot.copy_(&saved[&name]);
        }
    });
    Ok(())
}
