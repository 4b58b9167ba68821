//! The sequence replay: whole episodes, so training chunks never cross an episode boundary.
//!
//! Actors stream single transitions (s, a, r, s'), several arms and actors interleaved. The
//! replay rebuilds episodes from them: a transition continues the open episode whose last
//! observation equals its s bit for bit (an actor sends each step's s' again as the next
//! step's s), and one with t/T = 0 in s starts a new episode. A transition that continues
//! nothing and is not a start (the trainer joined mid-episode) begins a partial episode at s.
//!
//! Each episode is stored as frames: frame 0 holds o_0; frame k >= 1 holds o_k, the action
//! a_{k-1} that led to it and its reward r_{k-1}. A training chunk is `chunk_length + 1`
//! consecutive frames of one episode; episodes shorter than that are padded and masked.

use std::collections::VecDeque;
use std::path::Path;

use armprior_common::env::layout;
use armprior_common::transition::TransitionRef;
use armprior_common::{ACTION_DIM, OBS_DIM};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// One episode's frames.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// `frames * OBS_DIM` observations.
    pub obs: Vec<f32>,
    /// `(frames - 1) * ACTION_DIM` actions: frame k's action is at k - 1.
    pub actions: Vec<f32>,
    /// `frames - 1` rewards.
    pub rewards: Vec<f32>,
}

impl Episode {
    fn starting_at(obs: &[f32]) -> Self {
        Self {
            obs: obs.to_vec(),
            ..Self::default()
        }
    }

    pub fn frames(&self) -> usize {
        self.obs.len() / OBS_DIM
    }

    /// Transitions (frames after the first).
    pub fn steps(&self) -> usize {
        self.rewards.len()
    }

    fn last_obs(&self) -> &[f32] {
        &self.obs[self.obs.len() - OBS_DIM..]
    }

    fn push(&mut self, t: TransitionRef<'_>) {
        self.obs.extend_from_slice(t.next_obs);
        self.actions.extend_from_slice(t.action);
        self.rewards.push(t.reward);
    }
}

/// A batch of training chunks, time-major: `[frames][batch][..]` flattened.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Chunks {
    pub frames: usize,
    pub batch: usize,
    pub obs: Vec<f32>,
    /// The action into each frame (zero for a chunk's first frame).
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    /// 1 where the frame exists.
    pub mask: Vec<f32>,
    /// 1 where the frame exists and has a reward (not a chunk's first frame).
    pub reward_mask: Vec<f32>,
}

impl Chunks {
    /// The sequences `range` of the batch (its columns, every frame of each), as a batch of
    /// their own.
    pub fn sequences(&self, range: std::ops::Range<usize>) -> Chunks {
        let pick = |data: &[f32], width: usize| -> Vec<f32> {
            (0..self.frames)
                .flat_map(|k| {
                    let row = k * self.batch;
                    data[(row + range.start) * width..(row + range.end) * width]
                        .iter()
                        .copied()
                })
                .collect()
        };
        Chunks {
            frames: self.frames,
            batch: range.len(),
            obs: pick(&self.obs, OBS_DIM),
            actions: pick(&self.actions, ACTION_DIM),
            rewards: pick(&self.rewards, 1),
            mask: pick(&self.mask, 1),
            reward_mask: pick(&self.reward_mask, 1),
        }
    }
}

/// Whole episodes, oldest dropped first beyond `capacity` transitions.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SequenceReplay {
    capacity: usize,
    episodes: VecDeque<Episode>,
    /// Indices into `episodes` of the episodes still growing (at most a few per actor arm).
    #[serde(skip)]
    open: Vec<usize>,
    steps: usize,
    /// Episodes dropped from the front (keeps `open` indices meaningful).
    #[serde(skip)]
    dropped: usize,
}

/// How many open episodes are matched against; more arms than this lose continuity only in
/// that their episodes are split (never mixed).
const MAX_OPEN: usize = 256;

impl SequenceReplay {
    pub fn new(capacity: usize) -> Self {
        Self {
            capacity,
            ..Self::default()
        }
    }

    /// Stored transitions.
    pub fn len(&self) -> usize {
        self.steps
    }

    pub fn is_empty(&self) -> bool {
        self.steps == 0
    }

    pub fn episodes(&self) -> impl Iterator<Item = &Episode> {
        self.episodes.iter()
    }

    /// Adds one transition to the episode it continues (or a new one).
    pub fn push(&mut self, t: TransitionRef<'_>) {
        let starts = t.obs[layout::TIME_FRACTION] == 0.0;
        let continues = if starts {
            None
        } else {
            self.open.iter().position(|&i| {
                let episode = &self.episodes[i - self.dropped];
                episode.last_obs() == t.obs
            })
        };
        let slot = match continues {
            Some(slot) => slot,
            None => {
                self.episodes.push_back(Episode::starting_at(t.obs));
                if self.open.len() >= MAX_OPEN {
                    self.open.remove(0);
                }
                self.open.push(self.dropped + self.episodes.len() - 1);
                self.open.len() - 1
            }
        };
        let index = self.open[slot] - self.dropped;
        self.episodes[index].push(t);
        self.steps += 1;
        while self.steps > self.capacity && self.episodes.len() > 1 {
            let oldest = self.episodes.pop_front().expect("not empty");
            self.steps -= oldest.steps();
            self.open.retain(|&i| i != self.dropped);
            self.dropped += 1;
        }
    }

    /// `batch` chunks of `chunk_length` transitions (`chunk_length + 1` frames). Episodes are
    /// drawn with probability proportional to their transitions, the start uniformly among
    /// the windows that fit (or 0 for a short episode, then padded).
    pub fn sample(&self, batch: usize, chunk_length: usize, rng: &mut impl Rng) -> Chunks {
        assert!(self.steps > 0, "sampling an empty sequence replay");
        let frames = chunk_length + 1;
        let mut out = Chunks {
            frames,
            batch,
            obs: vec![0.0; frames * batch * OBS_DIM],
            actions: vec![0.0; frames * batch * ACTION_DIM],
            rewards: vec![0.0; frames * batch],
            mask: vec![0.0; frames * batch],
            reward_mask: vec![0.0; frames * batch],
        };
        // Cumulative transitions per episode for proportional draws.
        let mut cumulative = Vec::with_capacity(self.episodes.len());
        let mut total = 0usize;
        for e in &self.episodes {
            total += e.steps();
            cumulative.push(total);
        }
        for b in 0..batch {
            let pick = rng.random_range(0..total);
            let index = cumulative.partition_point(|&c| c <= pick);
            let episode = &self.episodes[index];
            let start = if episode.frames() > frames {
                rng.random_range(0..=episode.frames() - frames)
            } else {
                0
            };
            let length = frames.min(episode.frames() - start);
            for k in 0..length {
                let frame = start + k;
                let at = k * batch + b;
                out.obs[at * OBS_DIM..(at + 1) * OBS_DIM]
                    .copy_from_slice(&episode.obs[frame * OBS_DIM..(frame + 1) * OBS_DIM]);
                out.mask[at] = 1.0;
                if k > 0 {
                    out.actions[at * ACTION_DIM..(at + 1) * ACTION_DIM].copy_from_slice(
                        &episode.actions[(frame - 1) * ACTION_DIM..frame * ACTION_DIM],
                    );
                    out.rewards[at] = episode.rewards[frame - 1];
                    out.reward_mask[at] = 1.0;
                }
            }
        }
        out
    }

    /// Saves the episodes (postcard) for a checkpoint.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let bytes = postcard::to_allocvec(self).map_err(std::io::Error::other)?;
        std::fs::write(path, bytes)
    }

    /// Loads what [`Self::save`] wrote; episodes resume as closed.
    pub fn load(path: &Path, capacity: usize) -> std::io::Result<Self> {
        let bytes = std::fs::read(path)?;
        let mut replay: Self = postcard::from_bytes(&bytes)
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{e}")))?;
        let consistent = replay.episodes.iter().all(|e| {
            e.obs.len() == e.frames() * OBS_DIM
                && e.frames() == e.steps() + 1
                && e.actions.len() == e.steps() * ACTION_DIM
        }) && replay.episodes.iter().map(Episode::steps).sum::<usize>()
            == replay.steps;
        if !consistent {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                "sequence replay: episode lengths do not add up",
            ));
        }
        replay.capacity = capacity;
        Ok(replay)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::transition::Transition;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// Transition k of an episode tagged `tag`: t/T = k / 10, obs[1] = tag, reward = k.
    fn step(tag: f32, k: usize) -> Transition {
        let mut obs = [0.0; OBS_DIM];
        obs[0] = k as f32 / 10.0;
        obs[1] = tag;
        let mut next_obs = obs;
        next_obs[0] = (k + 1) as f32 / 10.0;
        Transition {
            obs,
            action: [tag / 10.0, 0.0, 0.0],
            reward: k as f32,
            next_obs,
            terminated: false,
            truncated: false,
        }
    }

    #[test]
    fn interleaved_arms_are_rebuilt_into_their_own_episodes() {
        let mut replay = SequenceReplay::new(1000);
        // Two arms, steps interleaved: A0 B0 A1 B1 A2 B2, then A starts a new episode.
        for k in 0..3 {
            replay.push(step(1.0, k).as_ref());
            replay.push(step(2.0, k).as_ref());
        }
        replay.push(step(1.0, 0).as_ref());
        let episodes: Vec<&Episode> = replay.episodes().collect();
        assert_eq!(episodes.len(), 3);
        assert_eq!(
            episodes.iter().map(|e| e.steps()).collect::<Vec<_>>(),
            [3, 3, 1]
        );
        // Every frame of the first episode carries arm A's tag, in time order.
        for f in 0..episodes[0].frames() {
            assert_eq!(episodes[0].obs[f * OBS_DIM + 1], 1.0);
            assert_eq!(episodes[0].obs[f * OBS_DIM], f as f32 / 10.0);
        }
        assert_eq!(episodes[1].rewards, [0.0, 1.0, 2.0]);
        assert_eq!(replay.len(), 7);
    }

    #[test]
    fn chunks_stay_inside_one_episode_and_pad_short_ones() {
        let mut replay = SequenceReplay::new(1000);
        for k in 0..3 {
            replay.push(step(1.0, k).as_ref());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        // 5 transitions asked of a 3-step episode: 4 frames real, 2 padded.
        let chunks = replay.sample(2, 5, &mut rng);
        assert_eq!(chunks.frames, 6);
        for b in 0..2 {
            let mask: Vec<f32> = (0..6).map(|k| chunks.mask[k * 2 + b]).collect();
            assert_eq!(mask, [1.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
            let rmask: Vec<f32> = (0..6).map(|k| chunks.reward_mask[k * 2 + b]).collect();
            assert_eq!(rmask, [0.0, 1.0, 1.0, 1.0, 0.0, 0.0]);
            // Frame k's reward is the reward of the step into it: r_{k-1} = k - 1.
            let rewards: Vec<f32> = (1..4).map(|k| chunks.rewards[k * 2 + b]).collect();
            assert_eq!(rewards, [0.0, 1.0, 2.0]);
            // The first frame's action is zero, the others are the episode's.
            assert_eq!(chunks.actions[b * ACTION_DIM], 0.0);
            assert_eq!(chunks.actions[(2 + b) * ACTION_DIM], 0.1);
        }
    }

    #[test]
    fn long_episodes_give_windows_that_start_anywhere_and_fit() {
        let mut replay = SequenceReplay::new(1000);
        for k in 0..20 {
            replay.push(step(1.0, k).as_ref());
        }
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let chunks = replay.sample(64, 4, &mut rng);
        let mut starts = std::collections::BTreeSet::new();
        for b in 0..64 {
            assert!((0..5).all(|k| chunks.mask[k * 64 + b] == 1.0));
            let t0 = chunks.obs[b * OBS_DIM];
            starts.insert((t0 * 10.0).round() as i32);
            // Consecutive frames are consecutive in time.
            for k in 1..5 {
                let t = chunks.obs[(k * 64 + b) * OBS_DIM];
                assert!((t - t0 - k as f32 / 10.0).abs() < 1e-6);
            }
        }
        // 21 frames, windows of 5: starts 0..=16, and 64 draws see most of them.
        assert!(starts.iter().all(|&s| (0..=16).contains(&s)));
        assert!(starts.len() > 10, "{starts:?}");
    }

    #[test]
    fn capacity_drops_whole_oldest_episodes_and_round_trips_on_disk() {
        let mut replay = SequenceReplay::new(5);
        for k in 0..3 {
            replay.push(step(1.0, k).as_ref());
        }
        for k in 0..3 {
            replay.push(step(2.0, k).as_ref());
        }
        // 6 > 5: episode A (3 steps) went, B stays whole.
        assert_eq!(replay.len(), 3);
        assert_eq!(replay.episodes().next().unwrap().obs[1], 2.0);
        // B still grows after the drop.
        replay.push(step(2.0, 3).as_ref());
        assert_eq!(replay.episodes().next().unwrap().steps(), 4);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sequences.bin");
        replay.save(&path).unwrap();
        let back = SequenceReplay::load(&path, 5).unwrap();
        assert_eq!(
            back.episodes().collect::<Vec<_>>(),
            replay.episodes().collect::<Vec<_>>()
        );
        std::fs::write(&path, b"garbage").unwrap();
        assert!(SequenceReplay::load(&path, 5).is_err());
    }
}
