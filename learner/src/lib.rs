//! The learner role: the generic role loop ([`role`]) with its intake, scheduling, learning
//! curve and checkpoints, the [`Algorithm`] trait it drives, its one [`Error`], and the
//! libtorch helpers the algorithms share ([`adam`] for PlaNet's `VarStore`, [`schedule`]'s
//! learning-rate decay, [`device`], the tensor files in [`checkpoint`]). The algorithms are
//! crates of their own that depend on this one and not on each other: Soft Actor-Critic
//! (`armprior-sac`) and PlaNet's model trainer (`armprior-planner`).

pub mod adam;
pub mod algorithm;
pub mod checkpoint;
pub mod curve;
pub mod device;
pub mod intake;
pub mod role;
pub mod schedule;
pub mod tensorboard;

pub use algorithm::{Algorithm, Schedule, Stat, Summary};
pub use checkpoint::{read_counters, Counters};
pub use role::LearnerOptions;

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
    /// A trained model's weights that do not fit the model (PlaNet's safetensors).
    #[error("model weights: {0}")]
    Weights(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;
