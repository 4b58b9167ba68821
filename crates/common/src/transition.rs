//! One environment transition as actors send it and the replay buffer stores it.

use serde::{Deserialize, Serialize};

use crate::env::{ACTION_DIM, OBS_DIM};

/// (s, a, r, s', terminated). `terminated` means "do not bootstrap from s'": set on success,
/// and at the time limit unless `sac.bootstrap_truncated` is on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub obs: [f32; OBS_DIM],
    pub action: [f32; ACTION_DIM],
    pub reward: f32,
    pub next_obs: [f32; OBS_DIM],
    pub terminated: bool,
}

impl Transition {
    /// Every number finite and every action component in [-1, 1].
    pub fn is_valid(&self) -> bool {
        self.obs.iter().chain(&self.next_obs).all(|v| v.is_finite())
            && self.reward.is_finite()
            && self
                .action
                .iter()
                .all(|a| a.is_finite() && (-1.0..=1.0).contains(a))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good() -> Transition {
        Transition {
            obs: [0.1; OBS_DIM],
            action: [1.0, -1.0, 0.0],
            reward: 0.02,
            next_obs: [0.2; OBS_DIM],
            terminated: false,
        }
    }

    #[test]
    fn validity_rejects_nan_and_out_of_range_actions() {
        assert!(good().is_valid());
        let mut nan = good();
        nan.next_obs[7] = f32::NAN;
        assert!(!nan.is_valid());
        let mut big = good();
        big.action[2] = 1.5;
        assert!(!big.is_valid());
        let mut inf = good();
        inf.reward = f32::INFINITY;
        assert!(!inf.is_valid());
    }
}
