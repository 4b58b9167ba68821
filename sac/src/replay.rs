//! SAC's ring-buffer replay memory of transitions, stored column-wise as f32 so a minibatch is
//! a handful of contiguous copies; batches from the bus go in column to column.
//!
//! For n-step targets (`sac.n_step`) each stored transition may know its successor: the
//! transition, stored later, whose observation is bit for bit this one's next observation.
//! Transitions of many actors and arms arrive interleaved, so the successor is found by that
//! observation, not by position; a lost message only shortens the returns across the gap.

use armprior_bus::TransitionBatch;
use armprior_common::config::EnvConfig;
use armprior_common::costs::CostWeights;
use armprior_common::env::{transition_cost, ACTION_DIM, OBS_DIM};
use armprior_common::transition::TransitionRef;
use std::collections::{HashMap, VecDeque};
use std::io::{BufReader, BufWriter, Read as _, Write as _};
use std::path::Path;

use rand::Rng;

/// A sampled minibatch, row-major: `obs` is `[batch][OBS_DIM]`, and so on.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub size: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    /// The discounted sum of the k rewards before the bootstrap (k = 1 for one-step targets).
    pub rewards: Vec<f32>,
    /// The observation k steps on, where the target bootstraps.
    pub next_obs: Vec<f32>,
    /// The bootstrap's factor gamma^k, or 0.0 where the episode ended within the k steps
    /// (success, or the time limit unless `sac.bootstrap_truncated`).
    pub discount: Vec<f32>,
}

/// How a sampled transition's target is built: `n` steps of reward (fewer where the episode
/// ends or no successor is stored), discounted by `gamma`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Returns {
    pub n: usize,
    pub gamma: f64,
}

/// The costs' share of every stored reward scaled by `scale` (`sac.cost_warmup`):
/// r = r_task - scale * penalty = r_stored + (1 - scale) * penalty, the penalty the
/// environment charged at the run's `weights`, read back from the transition
/// ([`transition_cost`]). Without one, the targets read the stored reward as it is.
#[derive(Debug, Clone, Copy)]
pub struct CostScale<'a> {
    pub env: &'a EnvConfig,
    pub weights: &'a CostWeights,
    pub scale: f64,
}

/// No successor stored.
const NONE: u32 = u32::MAX;

/// How many of the most recent transitions still wait for their successor. An actor's next
/// batch arrives after at most one batch from every other actor, so this covers hundreds of
/// actors of 32-transition batches; a transition whose successor comes later gets shorter
/// returns, never wrong ones.
const AWAITING: usize = 16_384;

/// A next observation's bits: the key its successor is found by.
type ObsKey = [u32; OBS_DIM];

fn key(obs: &[f32]) -> ObsKey {
    std::array::from_fn(|i| obs[i].to_bits())
}

pub struct ReplayBuffer {
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
    /// The slot of each transition's successor, or [`NONE`]. Not saved: [`Self::load`]
    /// rebuilds it from the columns, in the order they were written.
    successor: Vec<u32>,
    /// Slots of recent transitions still waiting for a successor, by their next observation,
    /// oldest first in `awaiting_order`.
    awaiting: HashMap<ObsKey, usize>,
    awaiting_order: VecDeque<(ObsKey, usize)>,
}

impl ReplayBuffer {
    /// A buffer for `capacity` transitions; its memory is allocated up front.
    pub fn new(capacity: usize) -> Self {
        assert!(
            capacity < NONE as usize,
            "the successor links index slots as u32"
        );
        Self {
            capacity,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * OBS_DIM],
            actions: vec![0.0; capacity * ACTION_DIM],
            rewards: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * OBS_DIM],
            done: vec![0.0; capacity],
            successor: vec![NONE; capacity],
            awaiting: HashMap::with_capacity(AWAITING.min(capacity) + 1),
            awaiting_order: VecDeque::with_capacity(AWAITING.min(capacity) + 1),
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stores the first `n` transitions of a (validated) batch. `bootstrap_truncated`: whether
    /// the target bootstraps past the time limit (`sac.bootstrap_truncated`); success never
    /// does.
    pub fn push_batch(&mut self, batch: &TransitionBatch, n: usize, bootstrap_truncated: bool) {
        for t in batch.rows(n) {
            let done = t.terminated || (t.truncated && !bootstrap_truncated);
            self.push(t, done);
        }
    }

    /// Stores `t`, overwriting the oldest transition once full; `done` masks its bootstrap.
    pub fn push(&mut self, t: TransitionRef<'_>, done: bool) {
        let i = self.next;
        self.obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(t.obs);
        self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM].copy_from_slice(t.action);
        self.rewards[i] = t.reward;
        self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(t.next_obs);
        self.done[i] = if done { 1.0 } else { 0.0 };
        self.link(i);
        self.next = (self.next + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// Slot `i` was just written: it is no one's successor yet and has none; it becomes the
    /// successor of the waiting transition whose next observation is its observation, and
    /// waits for its own unless it ended its episode.
    fn link(&mut self, i: usize) {
        self.successor[i] = NONE;
        if let Some(pred) = self
            .awaiting
            .remove(&key(&self.obs[i * OBS_DIM..(i + 1) * OBS_DIM]))
        {
            // A slot overwritten while it waited is not the transition that waited.
            if pred != i {
                self.successor[pred] = i as u32;
            }
        }
        if self.done[i] == 0.0 {
            let k = key(&self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
            self.awaiting.insert(k, i);
            self.awaiting_order.push_back((k, i));
        }
        // The window is the smaller of AWAITING and the ring: an older waiting slot may
        // already hold another transition.
        while self.awaiting_order.len() > AWAITING.min(self.capacity - 1) {
            let (k, slot) = self.awaiting_order.pop_front().expect("non-empty");
            if self.awaiting.get(&k) == Some(&slot) {
                self.awaiting.remove(&k);
            }
        }
    }

    /// `size` transitions drawn uniformly with replacement, into `out` (reused between calls),
    /// each with its `returns.n`-step target's reward sum (its costs scaled by `costs`, if
    /// given), bootstrap observation and factor.
    pub fn sample_into(
        &self,
        size: usize,
        returns: Returns,
        costs: Option<CostScale<'_>>,
        rng: &mut impl Rng,
        out: &mut Batch,
    ) {
        assert!(!self.is_empty(), "sampling an empty replay buffer");
        out.size = size;
        for v in [
            &mut out.obs,
            &mut out.actions,
            &mut out.rewards,
            &mut out.next_obs,
            &mut out.discount,
        ] {
            v.clear();
        }
        for _ in 0..size {
            let i = rng.random_range(0..self.len);
            out.obs
                .extend_from_slice(&self.obs[i * OBS_DIM..(i + 1) * OBS_DIM]);
            out.actions
                .extend_from_slice(&self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM]);
            let (reward, last, discount) = self.n_step(i, returns, costs);
            out.rewards.push(reward as f32);
            out.next_obs
                .extend_from_slice(&self.next_obs[last * OBS_DIM..(last + 1) * OBS_DIM]);
            out.discount.push(discount as f32);
        }
    }

    /// From slot `i`: the discounted reward sum over up to `returns.n` steps, the slot whose
    /// next observation the target bootstraps from, and the bootstrap's factor.
    fn n_step(
        &self,
        i: usize,
        returns: Returns,
        costs: Option<CostScale<'_>>,
    ) -> (f64, usize, f64) {
        let mut reward = 0.0;
        let mut factor = 1.0;
        let mut slot = i;
        for step in 0..returns.n {
            reward += factor * self.reward(slot, costs);
            factor *= returns.gamma;
            if self.done[slot] != 0.0 {
                return (reward, slot, 0.0);
            }
            let successor = self.successor[slot];
            if step + 1 == returns.n || successor == NONE {
                break;
            }
            slot = successor as usize;
        }
        (reward, slot, factor)
    }

    /// Slot `i`'s reward, its costs scaled by `costs` where given.
    fn reward(&self, i: usize, costs: Option<CostScale<'_>>) -> f64 {
        let stored = f64::from(self.rewards[i]);
        match costs {
            Some(c) => {
                let penalty = transition_cost(
                    c.env,
                    c.weights,
                    &self.obs[i * OBS_DIM..(i + 1) * OBS_DIM],
                    &self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM],
                    &self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM],
                );
                stored + (1.0 - c.scale) * penalty
            }
            None => stored,
        }
    }
}

const MAGIC: &[u8; 8] = b"APREPLAY";
const FORMAT: u32 = 1;

impl ReplayBuffer {
    /// Writes the buffer to `path`: magic, format, the dimensions, capacity, length, write
    /// position, then each column as little-endian f32. Written to `path.tmp` first and
    /// renamed, so a kill mid-write leaves the previous file whole.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let tmp = path.with_extension("tmp");
        {
            let mut w = BufWriter::new(std::fs::File::create(&tmp)?);
            w.write_all(MAGIC)?;
            w.write_all(&FORMAT.to_le_bytes())?;
            for n in [OBS_DIM, ACTION_DIM, self.capacity, self.len, self.next] {
                w.write_all(&(n as u64).to_le_bytes())?;
            }
            for column in self.columns() {
                for v in &column[..self.stored(column.len())] {
                    w.write_all(&v.to_le_bytes())?;
                }
            }
            w.flush()?;
        }
        std::fs::rename(tmp, path)
    }

    /// Reads what [`Self::save`] wrote, into a buffer of `capacity` (which must equal the
    /// saved one: the ring's order depends on it); every error names the file (a truncated
    /// one says so).
    pub fn load(path: &Path, capacity: usize) -> std::io::Result<Self> {
        Self::read(path, capacity).map_err(|e| {
            let why = match e.kind() {
                std::io::ErrorKind::UnexpectedEof => "the file ends early (truncated)".into(),
                _ => e.to_string(),
            };
            std::io::Error::new(e.kind(), format!("{}: {why}", path.display()))
        })
    }

    /// The position of the next write and the number stored: a checkpoint's counters must
    /// agree with them.
    pub fn ring(&self) -> (usize, usize) {
        (self.len, self.next)
    }

    fn read(path: &Path, capacity: usize) -> std::io::Result<Self> {
        let bad = |why: String| std::io::Error::new(std::io::ErrorKind::InvalidData, why);
        let mut r = BufReader::new(std::fs::File::open(path)?);
        let mut magic = [0u8; 8];
        r.read_exact(&mut magic)?;
        let mut word = [0u8; 4];
        r.read_exact(&mut word)?;
        if &magic != MAGIC || u32::from_le_bytes(word) != FORMAT {
            return Err(bad("not an armprior replay file of format 1".into()));
        }
        let mut header = [0usize; 5];
        for h in &mut header {
            let mut b = [0u8; 8];
            r.read_exact(&mut b)?;
            *h = u64::from_le_bytes(b) as usize;
        }
        let [obs_dim, action_dim, saved_capacity, len, next] = header;
        if obs_dim != OBS_DIM || action_dim != ACTION_DIM {
            return Err(bad(format!(
                "transitions of {obs_dim}/{action_dim} values, expected {OBS_DIM}/{ACTION_DIM}"
            )));
        }
        if saved_capacity != capacity || len > capacity || next >= capacity.max(1) {
            return Err(bad(format!(
                "capacity {saved_capacity} (len {len}), the config says sac.replay_capacity = {capacity}"
            )));
        }
        let mut buffer = Self::new(capacity);
        buffer.len = len;
        buffer.next = next;
        let mut b = [0u8; 4];
        for column in buffer.columns_mut() {
            let n = column.len() / capacity * len;
            for v in &mut column[..n] {
                r.read_exact(&mut b)?;
                *v = f32::from_le_bytes(b);
            }
        }
        // The successor links, as pushing the stored transitions oldest first made them.
        let oldest = if len == capacity { next } else { 0 };
        for k in 0..len {
            buffer.link((oldest + k) % capacity);
        }
        Ok(buffer)
    }

    /// The filled prefix of a column of `column_len` values: the ring fills from slot 0.
    fn stored(&self, column_len: usize) -> usize {
        column_len / self.capacity * self.len
    }

    fn columns(&self) -> [&Vec<f32>; 5] {
        [
            &self.obs,
            &self.actions,
            &self.rewards,
            &self.next_obs,
            &self.done,
        ]
    }

    fn columns_mut(&mut self) -> [&mut Vec<f32>; 5] {
        [
            &mut self.obs,
            &mut self.actions,
            &mut self.rewards,
            &mut self.next_obs,
            &mut self.done,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    use armprior_common::transition::Transition;

    fn transition(k: f32) -> Transition {
        Transition {
            obs: [k; OBS_DIM],
            action: [0.5; ACTION_DIM],
            reward: k,
            next_obs: [k + 1.0; OBS_DIM],
            terminated: k == 2.0,
            truncated: k == 3.0,
        }
    }

    #[test]
    fn only_success_masks_the_bootstrap_unless_truncation_is_asked_to() {
        let mut batch = TransitionBatch::new("a0", 0);
        for k in 0..4 {
            batch.push(&transition(k as f32));
        }
        // Row 2 terminated, row 3 truncated; only the first 3 rows are taken.
        let mut bootstrapping = ReplayBuffer::new(4);
        bootstrapping.push_batch(&batch, 4, true);
        assert_eq!(bootstrapping.done, vec![0.0, 0.0, 1.0, 0.0]);
        let mut masking = ReplayBuffer::new(4);
        masking.push_batch(&batch, 4, false);
        assert_eq!(masking.done, vec![0.0, 0.0, 1.0, 1.0]);
        let mut cut = ReplayBuffer::new(4);
        cut.push_batch(&batch, 3, false);
        assert_eq!(cut.len(), 3);
    }

    #[test]
    fn ring_buffer_overwrites_the_oldest_and_keeps_rows_together() {
        let mut buffer = ReplayBuffer::new(3);
        for k in 0..5 {
            let t = transition(k as f32);
            buffer.push(t.as_ref(), t.terminated);
        }
        // Capacity 3 after 5 pushes: transitions 2, 3 and 4 remain.
        assert_eq!(buffer.len(), 3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
        let mut batch = Batch::default();
        let one_step = Returns { n: 1, gamma: 0.5 };
        buffer.sample_into(64, one_step, None, &mut rng, &mut batch);
        for b in 0..64 {
            let r = batch.rewards[b];
            assert!([2.0, 3.0, 4.0].contains(&r));
            assert_eq!(batch.obs[b * OBS_DIM], r);
            assert_eq!(batch.next_obs[b * OBS_DIM + OBS_DIM - 1], r + 1.0);
            // gamma (1 - done): transition 2 ended its episode.
            assert_eq!(batch.discount[b], if r == 2.0 { 0.0 } else { 0.5 });
        }
    }

    /// Step `k` of a stream whose observations are `base + k`: reward `k + 1`, done at `end`.
    fn stream_step(base: f32, k: u32, end: Option<u32>) -> Transition {
        Transition {
            obs: [base + k as f32; OBS_DIM],
            action: [0.0; ACTION_DIM],
            reward: k as f32 + 1.0,
            next_obs: [base + k as f32 + 1.0; OBS_DIM],
            terminated: end == Some(k),
            truncated: false,
        }
    }

    /// A buffer of `capacity` holding `steps`, pushed in order.
    fn pushed(capacity: usize, steps: impl IntoIterator<Item = Transition>) -> ReplayBuffer {
        let mut buffer = ReplayBuffer::new(capacity);
        for t in steps {
            buffer.push(t.as_ref(), t.terminated);
        }
        buffer
    }

    /// Every slot's n-step target, in slot order, as (reward sum, bootstrap obs, factor).
    fn targets(buffer: &ReplayBuffer, returns: Returns) -> Vec<(f64, f32, f64)> {
        (0..buffer.len())
            .map(|i| {
                let (r, last, f) = buffer.n_step(i, returns, None);
                (r, buffer.next_obs[last * OBS_DIM], f)
            })
            .collect()
    }

    #[test]
    fn n_step_targets_follow_each_stream_through_interleaved_batches() {
        // Two actors' streams (observations 0.. and 100..) arrive in alternating pairs, as
        // batches of two actors would; stream A ends in success at its step 2.
        let a = |k| stream_step(0.0, k, Some(2));
        let b = |k| stream_step(100.0, k, None);
        let buffer = pushed(16, [a(0), a(1), b(0), b(1), a(2), b(2), b(3)]);
        let got = targets(&buffer, Returns { n: 3, gamma: 0.5 });
        // Slot 0, A's step 0: 1 + 0.5 * 2 + 0.25 * 3 = 2.75, and A ended at step 2: factor 0.
        assert_eq!(got[0], (2.75, 3.0, 0.0));
        // Slot 1, A's step 1: 2 + 0.5 * 3 = 3.5, ended.
        assert_eq!(got[1], (3.5, 3.0, 0.0));
        // Slot 2, B's step 0: 1 + 0.5 * 2 + 0.25 * 3 = 2.75, bootstrapping from B's
        // observation 103 with 0.5^3.
        assert_eq!(got[2], (2.75, 103.0, 0.125));
        // Slot 3, B's step 1: 2 + 0.5 * 3 + 0.25 * 4 = 4.5 from 104.
        assert_eq!(got[3], (4.5, 104.0, 0.125));
        // Slot 6, B's newest step: no successor yet, a one-step target.
        assert_eq!(got[6], (4.0, 104.0, 0.5));
        // n = 1 is the one-step target everywhere.
        let one = targets(&buffer, Returns { n: 1, gamma: 0.5 });
        assert_eq!(one[2], (1.0, 101.0, 0.5));
        assert_eq!(one[4], (3.0, 3.0, 0.0));
    }

    /// `sac.cost_warmup` scales the costs inside the targets: at scale s a sampled
    /// reward must be the environment's task reward less s times the penalty it charged, from
    /// the stored transition alone (s = 1: the stored reward itself).
    #[test]
    fn a_cost_scale_reprices_stored_rewards_as_task_less_the_scaled_penalty() {
        use armprior_common::env::ReachEnv;
        let env_cfg = EnvConfig::default();
        let weights = CostWeights::parse("directness=0.5,energy=0.2,duration=0.3").unwrap();
        let mut env = ReachEnv::new(env_cfg.clone(), weights);
        let (mut obs, _) = env.reset(3);
        let mut buffer = ReplayBuffer::new(64);
        let mut infos = Vec::new();
        for t in 0..12 {
            let action = [0.9, -0.6 + 0.1 * f64::from(t), 0.4];
            let step = env.step(&action).unwrap();
            let t = Transition::of_step(&obs, &action, &step);
            buffer.push(t.as_ref(), t.terminated);
            infos.push(step.info);
            obs = step.obs;
        }
        let one = Returns { n: 1, gamma: 0.9 };
        for scale in [0.0, 0.25, 1.0] {
            let costs = CostScale {
                env: &env_cfg,
                weights: &weights,
                scale,
            };
            for (i, info) in infos.iter().enumerate() {
                let (r, _, _) = buffer.n_step(i, one, Some(costs));
                let want = info.task_reward - scale * info.cost_penalty;
                assert!(
                    (r - want).abs() < 1e-5,
                    "scale {scale}, slot {i}: {r} vs {want}"
                );
            }
        }
        assert!(
            infos.iter().any(|i| i.cost_penalty > 0.01),
            "the costs charged nothing, so the test shows nothing"
        );
    }

    #[test]
    fn a_lost_transition_shortens_the_return_across_the_gap() {
        // Step 1 of the stream never arrives: step 0 has no successor, step 2 goes on.
        let buffer = pushed(8, [0, 2, 3].map(|k| stream_step(0.0, k, None)));
        let got = targets(&buffer, Returns { n: 3, gamma: 0.5 });
        assert_eq!(got[0], (1.0, 1.0, 0.5));
        // 3 + 0.5 * 4 = 5, from observation 4 with 0.25.
        assert_eq!(got[1], (5.0, 4.0, 0.25));
    }

    #[test]
    fn an_overwritten_slot_keeps_no_stale_successor() {
        // Capacity 3: after steps 0..4 the ring holds 2, 3, 4 (slots 2, 0, 1); step 4 wrote
        // slot 1, whose old transition (step 1) had step 2 as successor.
        let buffer = pushed(3, (0..5).map(|k| stream_step(0.0, k, None)));
        let got = targets(&buffer, Returns { n: 4, gamma: 0.5 });
        // Slot 2 (step 2): 3 + 0.5 * 4 + 0.25 * 5 = 6.25 from observation 5.
        assert_eq!(got[2], (6.25, 5.0, 0.125));
        // Slot 1 (step 4), the newest: no successor.
        assert_eq!(got[1], (5.0, 5.0, 0.5));
    }

    #[test]
    fn a_loaded_replay_rebuilds_the_successor_links() {
        let buffer = pushed(5, (0..7).map(|k| stream_step(0.0, k, Some(3))));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.bin");
        buffer.save(&path).unwrap();
        let back = ReplayBuffer::load(&path, 5).unwrap();
        assert_eq!(back.successor, buffer.successor);
        let returns = Returns { n: 3, gamma: 0.9 };
        assert_eq!(targets(&back, returns), targets(&buffer, returns));
    }

    #[test]
    fn replay_file_round_trips_a_wrapped_ring() {
        let mut buffer = ReplayBuffer::new(3);
        for k in 0..4 {
            let t = transition(k as f32);
            buffer.push(t.as_ref(), t.terminated);
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("replay.bin");
        buffer.save(&path).unwrap();
        let back = ReplayBuffer::load(&path, 3).unwrap();
        assert_eq!((back.len, back.next), (3, 1));
        assert_eq!(back.rewards, vec![3.0, 1.0, 2.0]);
        assert_eq!(back.obs, buffer.obs);
        assert_eq!(back.done, buffer.done);
        let err = ReplayBuffer::load(&path, 4).err().unwrap();
        assert!(err.to_string().contains("replay_capacity = 4"), "{err}");
        // Cut short: the error names the file and says it is truncated.
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        let err = ReplayBuffer::load(&path, 3).err().unwrap().to_string();
        assert!(
            err.contains("replay.bin") && err.contains("truncated"),
            "{err}"
        );
    }
}
