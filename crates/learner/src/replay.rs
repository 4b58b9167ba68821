//! A ring-buffer replay memory of transitions, stored column-wise as f32 so a minibatch is a
//! handful of contiguous copies.

use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::transition::Transition;
use rand::Rng;

/// A sampled minibatch, row-major: `obs` is `[batch][OBS_DIM]`, and so on.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub size: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1.0 where the episode terminated (success), else 0.0.
    pub terminated: Vec<f32>,
}

pub struct ReplayBuffer {
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
}

impl ReplayBuffer {
    /// A buffer for `capacity` transitions; its memory is allocated up front.
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * OBS_DIM],
            actions: vec![0.0; capacity * ACTION_DIM],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * OBS_DIM],
            terminated: vec![0.0; capacity],
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Store `t`, overwriting the oldest transition once full.
    pub fn push(&mut self, t: &Transition) {
        let i = self.next;
        self.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&t.obs);
        self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].copy_from_slice(&t.action);
        self.rewards[i] = t.reward;
        self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&t.next_obs);
        self.terminated[i] = if t.terminated { 1.0 } else { 0.0 };
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// `size` transitions drawn uniformly with replacement, into `out` (reused between calls).
    pub fn sample_into(&self, size: usize, rng: &mut impl Rng, out: &mut Batch) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        out.size = size;
        for v in [
            &mut out.obs,
            &mut out.actions,
            &mut out.rewards,
            &mut out.next_obs,
            &mut out.terminated,
        ] {
            v.clear();
        }
        for _ in 0..size {
            let i = rng.random_range(0..self.len);
            out.obs
                .extend_from_slice(&self.obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
            out.actions
                .extend_from_slice(&self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
            out.rewards.push(self.rewards[i]);
            out.next_obs
                .extend_from_slice(&self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
            out.terminated.push(self.terminated[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn transition(k: f32) -> Transition {
        Transition {
            obs: [k; OBS_DIM],
            action: [0.5; ACTION_DIM],
            reward: k,
            next_obs: [k + 1.0; OBS_DIM],
            terminated: k == 2.0,
        }
    }

    #[test]
    fn ring_buffer_overwrites_the_oldest_and_keeps_rows_together() {
        let mut buffer = ReplayBuffer::new(3);
        for k in 0..5 {
            buffer.push(&transition(k as f32));
        }
        // Capacity 3 after 5 pushes: transitions 2, 3 and 4 remain.
        assert_eq!(buffer.len(), 3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        buffer.sample_into(64, &mut rng, &mut batch);
        for b in 0..64 {
            let r = batch.rewards[b];
            assert!([2.0, 3.0, 4.0].contains(&r));
            assert_eq!(batch.obs[b * OBS_DIM], r);
            assert_eq!(batch.next_obs[b * OBS_DIM + OBS_DIM - 1], r + 1.0);
            assert_eq!(batch.terminated[b], if r == 2.0 { 1.0 } else { 0.0 });
        }
    }
}
