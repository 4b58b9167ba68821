//! One environment transition as actors send it and the replay buffer stores it.

use serde::{Deserialize, Serialize};

use crate::env::{ACTION_DIM, OBS_DIM};

/// (s, a, r, s', terminated). Only `terminated` (success) stops bootstrapping; a truncated
/// episode's last transition bootstraps from s' like any other.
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
