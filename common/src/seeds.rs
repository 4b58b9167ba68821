//! The streams of randomness a seed feeds, named in one place. An episode's seed drives its
//! environment (the target, the start pose's noise) as it is; everything else that draws
//! for the same episode, or from the run's seed, draws from that seed xor its stream's salt
//! here, so no stream repeats another. The values are fixed: changing one changes every
//! run's draws, and no result would reproduce.

/// The random policy's actions, per episode.
pub const RANDOM_POLICY: u64 = 0x5eed_0fa1_1ac7;
/// A stochastic SAC policy's sampling noise, per episode.
pub const POLICY_NOISE: u64 = 0x9017_c1e5;
/// The planner's exploration noise, per episode.
pub const PLANNER_NOISE: u64 = 0xce11_91a7;
/// The learner's own draws (replay sampling, the noise in its updates), from the run's seed;
/// a resumed run also mixes in its step count.
pub const LEARNER: u64 = 0x5ac;
