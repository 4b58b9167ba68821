//! SAC's ring-buffer replay memory of transitions, stored column-wise as f32 so a minibatch is
//! a handful of contiguous copies; batches from the bus go in column to column.

use armprior_bus::TransitionBatch;
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::transition::TransitionRef;
use std::io::{BufReader, BufWriter, Read as _, Write as _};
use std::path::Path;

use rand::Rng;

/// A sampled minibatch, row-major: `obs` is `[batch][OBS_DIM]`, and so on.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub size: usize,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// 1.0 where the target must not bootstrap from `next_obs`, else 0.0.
    pub done: Vec<f32>,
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
            done: vec![0.0; capacity],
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
            &mut out.done,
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
            out.done.push(self.done[i]);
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
        buffer.sample_into(64, &mut rng, &mut batch);
        for b in 0..64 {
            let r = batch.rewards[b];
            assert!([2.0, 3.0, 4.0].contains(&r));
            assert_eq!(batch.obs[b * OBS_DIM], r);
            assert_eq!(batch.next_obs[b * OBS_DIM + OBS_DIM - 1], r + 1.0);
            assert_eq!(batch.done[b], if r == 2.0 { 1.0 } else { 0.0 });
        }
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
