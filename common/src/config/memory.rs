//! What a config asks of the machine's memory, estimated from its sizes before anything is
//! allocated, so `replay_capacity = 1e11` or `sac.hidden = 1e9` is a clear error instead of
//! an allocation failure (SIGABRT) or a libtorch panic. The estimates count the large buffers
//! only and round up; they are bounds to refuse the impossible, not a profile.

use super::{Algo, Config};
use crate::env::{ACTION_DIM, OBS_DIM};

/// Bytes per f32.
const F32: u128 = 4;
/// A parameter costs its value, its gradient and Adam's two moments.
const PER_PARAMETER: u128 = 4 * F32;
/// Values per recorded trajectory sample (t, x, y, vx, vy, three joint velocities, three
/// actions), f64 each.
const TRAJECTORY_SAMPLE: u128 = 11 * 8;

/// The estimate, in bytes, by where it goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MemoryEstimate {
    /// The active algorithm's replay (SAC's transitions, or PlaNet's episode frames).
    pub replay: u128,
    /// The learner's transitions inbox, full.
    pub inbox: u128,
    /// The active algorithm's networks with gradients and Adam moments, and one update's
    /// activations.
    pub networks: u128,
    /// One evaluation's recorded trajectories: the grid, each at most `episode_steps`
    /// samples, for the trained and the random row.
    pub evaluation: u128,
}

impl MemoryEstimate {
    pub fn total(&self) -> u128 {
        self.replay + self.inbox + self.networks + self.evaluation
    }
}

impl Config {
    /// The memory this config asks for; every product is taken in u128, so no size
    /// overflows on the way.
    pub fn memory_estimate(&self) -> MemoryEstimate {
        let n = |x: usize| x as u128;
        let (obs, act) = (n(OBS_DIM), n(ACTION_DIM));
        let transition = (2 * obs + act + 2) * F32;
        let replay = match self.train.algo {
            // Each transition, and the u32 slot of its successor for n-step targets.
            Algo::Sac => n(self.sac.replay_capacity) * (transition + 4),
            // One frame per step: observation, action, reward (and the episode's first frame).
            Algo::Planet => n(self.planet.train.replay_capacity) * (obs + act + 1) * F32 * 2,
        };
        // The channel allocates a slot (48 bytes) per message up front; the payloads it
        // holds are bounded by bus.inbox_bytes as well as by their count.
        let message = n(self.bus.batch_transitions) * transition + 256;
        let payloads = (n(self.bus.inbox_capacity) * message).min(n(self.bus.inbox_bytes));
        let inbox = n(self.bus.inbox_capacity) * 48 + payloads;
        let networks = match self.train.algo {
            Algo::Sac => {
                let (h, b) = (n(self.sac.hidden), n(self.sac.batch_size));
                // Actor and two critics, the critics twice (targets): about 5 h^2 + 200 h.
                let parameters = 5 * h * h + 200 * h;
                parameters * PER_PARAMETER + 12 * b * h * F32
            }
            Algo::Planet => {
                let p = &self.planet;
                let (d, s, h) = (
                    n(p.model.deterministic),
                    n(p.model.stochastic),
                    n(p.model.hidden),
                );
                let state = d + s;
                // GRU (3 gates over [z, a] and h), prior and posterior, encoder, decoders.
                let parameters = 3 * d * (d + s + act + d) + 6 * h * (state + h) + h * obs * 4;
                let training =
                    n(p.train.batch_size) * n(p.train.chunk_length + 1) * (state + h) * 8 * F32;
                let planning =
                    n(p.search.candidates) * n(p.search.horizon) * (state + h + obs) * 2 * F32;
                parameters * PER_PARAMETER + training + planning
            }
        };
        let targets = if self.eval.targets.is_empty() {
            u128::from(self.eval.rings) * u128::from(self.eval.sectors)
        } else {
            n(self.eval.targets.len())
        };
        let evaluation = 2 * targets * (u128::from(self.env.episode_steps) + 1) * TRAJECTORY_SAMPLE;
        MemoryEstimate {
            replay,
            inbox,
            networks,
            evaluation,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_need_tens_of_megabytes() {
        let e = Config::default().memory_estimate();
        // SAC's replay: 300000 transitions x ((2 x 21 + 3 + 2) f32 + a u32 successor)
        // = 57.6 MB.
        assert_eq!(e.replay, 300_000 * (47 * 4 + 4));
        // The inbox: 4096 slots of 48 B, and 4096 messages of 32 transitions (188 B each)
        // plus 256 B, under the 64 MiB byte bound.
        assert_eq!(e.inbox, 4096 * 48 + 4096 * (32 * 188 + 256));
        assert!(e.total() < 1 << 30, "{e:?}");
    }

    #[test]
    fn sizes_that_crashed_are_estimated_far_over_any_limit() {
        let mut c = Config::default();
        c.sac.hidden = 1_000_000_000;
        // 5 x 1e18 parameters x 16 B: far beyond 16 GiB, and no overflow on the way.
        assert!(c.memory_estimate().networks > 1 << 60);
        let mut c = Config::default();
        c.eval.rings = 100_000;
        c.eval.sectors = 100_000;
        // 1e10 targets x 2 rows x 76 samples x 88 B.
        assert_eq!(c.memory_estimate().evaluation, 2 * 10_000_000_000 * 76 * 88);
    }
}
