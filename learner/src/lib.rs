//! The learner role and what it trains: the generic role loop ([`role`]) with its intake,
//! scheduling, learning curve and checkpoints, the [`Algorithm`] trait it drives, the libtorch
//! helpers ([`adam`] for PlaNet's `VarStore`, [`flat`] for SAC's flat networks), and Soft
//! Actor-Critic ([`sac`]: the paper's and CrossQ). PlaNet's model trainer (the `planner`
//! crate) is the other algorithm; it uses the role and the helpers, not SAC.

pub mod adam;
pub mod algorithm;
pub mod checkpoint;
pub mod curve;
pub mod device;
pub mod flat;
pub mod intake;
pub mod role;
pub mod sac;
pub mod schedule;
pub mod tensorboard;

pub use algorithm::{Algorithm, Schedule};
pub use checkpoint::{read_counters, Counters};
pub use role::LearnerOptions;
pub use sac::{Batch, CostScale, ReplayBuffer, Returns, Sac, SacLearner, UpdateStats};

/// Keeps freed memory in the process rather than handing it back to the kernel, for a process
/// that trains on libtorch. glibc serves every block of 128 KiB or more with its own `mmap`
/// and unmaps it on free; a 256 x 128 f32 activation is exactly that size, so each SAC update
/// mapped and faulted in fresh pages for most of its tensors: 11% of the update went to page
/// faults in `perf`, and raising the thresholds took `sacbench` from 320 to 355 updates/s
/// (docs/benchmarks.md). The cost is that the heap keeps its high-water mark.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; any value is valid for these two.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_TRIM_THRESHOLD, 512 << 20);
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("checkpoint: {0}")]
    Checkpoint(String),
    /// The training statistics went non-finite: the networks are broken.
    #[error("training diverged: {0}")]
    Diverged(String),
    #[error(transparent)]
    Bus(#[from] armprior_bus::Error),
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
    /// An error of an algorithm outside this crate (PlaNet's), kept whole with its source.
    #[error(transparent)]
    Algorithm(Box<dyn std::error::Error + Send + Sync>),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// libtorch's random generator is global to the process and a crate's unit tests run on
/// parallel threads: a test that seeds it, or draws from it (a fresh network's
/// initialisation, SAC's action noise), holds this lock for its whole length, so a seeded
/// test gets its own draws and no other test's draws land between its seed and its use.
#[cfg(test)]
pub(crate) fn torch_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}
