//! One environment transition, as an actor records it ([`Transition`]) and as a learner reads
//! it out of a batch's columns without copying ([`TransitionRef`]).

use serde::{Deserialize, Serialize};

use crate::env::{Observation, Step, ACTION_DIM, OBS_DIM};
use crate::kinematics::Joints;

/// (s, a, r, s', terminated, truncated), with the Gymnasium meaning of the two ends:
/// `terminated` is success (the task ended: never bootstrap from s'), `truncated` is the time
/// limit (s' is a state like any other). What to bootstrap is the learning algorithm's choice
/// (`sac.bootstrap_truncated`), made in the learner, not here.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Transition {
    pub obs: [f32; OBS_DIM],
    pub action: [f32; ACTION_DIM],
    pub reward: f32,
    pub next_obs: [f32; OBS_DIM],
    pub terminated: bool,
    pub truncated: bool,
}

impl Transition {
    /// The transition `step` made from `obs` under `action`, with the reward the environment
    /// gave (task less costs), as an actor records it.
    pub fn of_step(obs: &Observation, action: &Joints, step: &Step) -> Self {
        Self {
            obs: obs.to_array(),
            action: action.map(|a| a as f32),
            reward: step.reward as f32,
            next_obs: step.obs.to_array(),
            terminated: step.terminated,
            truncated: step.truncated,
        }
    }

    pub fn as_ref(&self) -> TransitionRef<'_> {
        TransitionRef {
            obs: &self.obs,
            action: &self.action,
            reward: self.reward,
            next_obs: &self.next_obs,
            terminated: self.terminated,
            truncated: self.truncated,
        }
    }
}

/// A transition borrowed from columns: `obs` and `next_obs` are `OBS_DIM` values, `action`
/// `ACTION_DIM`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionRef<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub truncated: bool,
}
