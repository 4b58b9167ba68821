//! The model trainer: PlaNet's loss over sequence chunks, Adam with global-norm clipping, the
//! export of the model as a bus message and its checkpoint.
//!
//! loss = E[ 0.5 |o - dec(h, z)|^2 ]                       (observation, summed over values)
//!      + E[ 0.5 (reward_scale r - dec_r(h, z))^2 ]        (reward)
//!      + kl_scale E[ max(KL(q(z | h, o) || p(z | h)), free_nats) ]
//! with each expectation over the chunk's real frames (padding masked out), z sampled from
//! the posterior, and the free-nats floor per frame as in PlaNet.

use std::collections::HashMap;
use std::path::Path;

use armprior_bus::{ModelMessage, NamedTensor};
use armprior_common::{PlanetConfig, ACTION_DIM, OBS_DIM};
use armprior_learner::adam::Adam;
use rand::Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::model::{Rssm, Sizes};
use crate::replay::{Chunks, SequenceReplay};
use crate::{Error, Result};

/// The losses of one training step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TrainStats {
    pub observation_loss: f64,
    pub reward_loss: f64,
    /// The KL term after the free-nats floor.
    pub kl_loss: f64,
    /// The mean KL before the floor.
    pub kl: f64,
    pub grad_norm: f64,
}

impl TrainStats {
    /// By name, for the learner's metrics and learning curve.
    pub fn named(&self) -> Vec<(&'static str, f64)> {
        vec![
            ("losses/observation", self.observation_loss),
            ("losses/reward", self.reward_loss),
            ("losses/kl", self.kl_loss),
            ("kl", self.kl),
            ("grad_norm", self.grad_norm),
        ]
    }
}

/// The world model with its optimiser.
pub struct ModelTrainer {
    cfg: PlanetConfig,
    device: Device,
    vs: nn::VarStore,
    model: Rssm,
    adam: Adam,
    steps: u64,
}

impl ModelTrainer {
    /// A fresh model on `device` initialised from `seed` (libtorch's global generator).
    pub fn new(cfg: &PlanetConfig, seed: u64, device: Device) -> Self {
        tch::manual_seed(seed as i64);
        let vs = nn::VarStore::new(device);
        let model = Rssm::new(&vs.root(), Sizes::new(cfg));
        let adam = Adam::new(&vs, cfg.lr).with_eps(cfg.adam_eps);
        Self {
            cfg: cfg.clone(),
            device,
            vs,
            model,
            adam,
            steps: 0,
        }
    }

    /// Training steps taken.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    pub fn model(&self) -> &Rssm {
        &self.model
    }

    /// The loss of a batch of chunks and its parts (with gradients attached to the loss).
    pub fn loss(&self, chunks: &Chunks) -> (Tensor, TrainStats) {
        let (t, b) = (chunks.frames as i64, chunks.batch as i64);
        let device = self.device;
        let put =
            |data: &[f32], shape: &[i64]| Tensor::from_slice(data).view(shape).to_device(device);
        let obs = put(&chunks.obs, &[t, b, OBS_DIM as i64]);
        let actions = put(&chunks.actions, &[t, b, ACTION_DIM as i64]);
        let rewards = put(&chunks.rewards, &[t, b]);
        let mask = put(&chunks.mask, &[t, b]);
        let reward_mask = put(&chunks.reward_mask, &[t, b]);
        let m = &self.model;
        let sizes = m.sizes;

        let embedded = m.encode(&obs);
        let mut h = Tensor::zeros([b, sizes.deterministic], (Kind::Float, device));
        let mut z = Tensor::zeros([b, sizes.stochastic], (Kind::Float, device));
        let mut features = Vec::with_capacity(t as usize);
        let mut kls = Vec::with_capacity(t as usize);
        for k in 0..t {
            h = m.deterministic(&h, &z, &actions.get(k));
            let prior = m.prior(&h);
            let posterior = m.posterior(&h, &embedded.get(k));
            z = posterior.sample();
            kls.push(posterior.kl(&prior));
            features.push(Tensor::cat(&[&h, &z], -1));
        }
        let features = Tensor::stack(&features, 0);
        let kl = Tensor::stack(&kls, 0);

        let frames = mask.sum(Kind::Float).clamp_min(1.0);
        let reward_frames = reward_mask.sum(Kind::Float).clamp_min(1.0);
        let observation =
            ((m.decode_obs(&features) - &obs)
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                * 0.5
                * &mask)
                .sum(Kind::Float)
                / &frames;
        let target = rewards * self.cfg.reward_scale;
        let reward = ((m.decode_reward(&features) - target).square() * 0.5 * &reward_mask)
            .sum(Kind::Float)
            / &reward_frames;
        let kl_floor = (kl.clamp_min(self.cfg.free_nats) * &mask).sum(Kind::Float) / &frames;
        let kl_mean = (kl.detach() * &mask).sum(Kind::Float) / &frames;
        let loss = &observation + &reward + &kl_floor * self.cfg.kl_scale;
        let stats = TrainStats {
            observation_loss: observation.double_value(&[]),
            reward_loss: reward.double_value(&[]),
            kl_loss: kl_floor.double_value(&[]),
            kl: kl_mean.double_value(&[]),
            grad_norm: 0.0,
        };
        (loss, stats)
    }

    /// One training step on a batch drawn from `replay`.
    pub fn train_step(&mut self, replay: &SequenceReplay, rng: &mut impl Rng) -> TrainStats {
        let chunks = replay.sample(self.cfg.batch_size, self.cfg.chunk_length, rng);
        self.train_on(&chunks)
    }

    /// One training step on `chunks`.
    pub fn train_on(&mut self, chunks: &Chunks) -> TrainStats {
        let (loss, mut stats) = self.loss(chunks);
        self.adam.zero_grad();
        loss.backward();
        stats.grad_norm = self.adam.clip_grad_norm(self.cfg.grad_clip);
        self.adam.step();
        self.steps += 1;
        stats
    }

    /// The model as a bus message.
    pub fn export(&self, learner: &str, env_steps: u64, last: bool) -> ModelMessage {
        ModelMessage {
            learner: learner.to_owned(),
            version: self.steps,
            env_steps,
            last,
            tensors: export_tensors(&self.vs),
        }
    }

    /// Writes the model's parameters alone to `path` (safetensors).
    pub fn save_model(&self, path: &Path) -> Result<()> {
        self.vs.save(path)?;
        Ok(())
    }

    /// Writes `model.safetensors` and `model.adam.safetensors` into `dir`.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.vs.save(dir.join("model.safetensors"))?;
        self.adam.save(&dir.join("model.adam.safetensors"))?;
        Ok(())
    }

    /// Restores what [`Self::save`] wrote, `steps` training steps in.
    pub fn load(&mut self, dir: &Path, steps: u64) -> Result<()> {
        let path = dir.join("model.safetensors");
        self.vs
            .load(&path)
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
        self.adam.load(&dir.join("model.adam.safetensors"))?;
        self.steps = steps;
        Ok(())
    }
}

/// Every variable of `vs` by name, sorted, as f32 rows.
pub fn export_tensors(vs: &nn::VarStore) -> Vec<NamedTensor> {
    let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars.into_iter()
        .map(|(name, t)| {
            let shape = t.size().iter().map(|&d| d as u32).collect();
            let flat = t
                .detach()
                .to_kind(Kind::Float)
                .flatten(0, -1)
                .to_device(Device::Cpu);
            let data = Vec::<f32>::try_from(&flat).expect("a float tensor converts");
            NamedTensor { name, shape, data }
        })
        .collect()
}

/// Copies `tensors` into `vs`, all or nothing: every variable must be there with its shape
/// and only finite values, and no unknown name may come along.
pub fn import_tensors(vs: &nn::VarStore, tensors: &[NamedTensor]) -> Result<()> {
    let vars: HashMap<String, Tensor> = vs.variables();
    if tensors.len() != vars.len() {
        return Err(Error::Weights(format!(
            "{} tensors, the model has {}",
            tensors.len(),
            vars.len()
        )));
    }
    let mut checked = Vec::with_capacity(tensors.len());
    for t in tensors {
        let var = vars
            .get(&t.name)
            .ok_or_else(|| Error::Weights(format!("unknown tensor {:?}", t.name)))?;
        let shape: Vec<i64> = t.shape.iter().map(|&d| i64::from(d)).collect();
        let count: i64 = shape.iter().product();
        if shape != var.size() || count as usize != t.data.len() {
            return Err(Error::Weights(format!(
                "{} is {:?} with {} values, the model's is {:?}",
                t.name,
                t.shape,
                t.data.len(),
                var.size()
            )));
        }
        if !t.data.iter().all(|v| v.is_finite()) {
            return Err(Error::Weights(format!(
                "{} holds non-finite values",
                t.name
            )));
        }
        let value = Tensor::from_slice(&t.data).view(shape.as_slice());
        checked.push((var, value.to_device(var.device())));
    }
    tch::no_grad(|| {
        for (var, value) in checked {
            var.shallow_clone().copy_(&value);
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::transition::Transition;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn small() -> PlanetConfig {
        PlanetConfig {
            deterministic: 32,
            stochastic: 8,
            hidden: 32,
            batch_size: 8,
            chunk_length: 10,
            ..PlanetConfig::default()
        }
    }

    /// Episodes of a toy system: the observation drifts by the action, the reward is the
    /// first action component.
    fn toy_replay() -> SequenceReplay {
        let mut replay = SequenceReplay::new(10_000);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20 {
            let mut obs = [0.0f32; OBS_DIM];
            for k in 0..15 {
                let action: [f32; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let mut next = obs;
                next[0] = (k + 1) as f32 / 15.0;
                for j in 0..3 {
                    next[1 + j] += 0.1 * action[j];
                }
                let t = Transition {
                    obs,
                    action,
                    reward: 0.05 * action[0],
                    next_obs: next,
                    terminated: false,
                    truncated: k == 14,
                };
                replay.push(t.as_ref());
                obs = next;
            }
        }
        replay
    }

    #[test]
    fn training_lowers_the_loss_on_a_toy_system() {
        let replay = toy_replay();
        let mut trainer = ModelTrainer::new(&small(), 0, Device::Cpu);
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let fixed = replay.sample(16, 10, &mut rng);
        let before = trainer.loss(&fixed).1;
        for _ in 0..150 {
            trainer.train_step(&replay, &mut rng);
        }
        let after = trainer.loss(&fixed).1;
        assert!(
            after.observation_loss < 0.2 * before.observation_loss,
            "{before:?} -> {after:?}"
        );
        assert!(
            after.reward_loss < before.reward_loss,
            "{before:?} -> {after:?}"
        );
        assert_eq!(trainer.steps(), 150);
    }

    #[test]
    fn export_import_round_trips_and_refuses_bad_tensors() {
        let trainer = ModelTrainer::new(&small(), 1, Device::Cpu);
        let message = trainer.export("test", 10, false);
        let other = ModelTrainer::new(&small(), 2, Device::Cpu);
        import_tensors(&other.vs, &message.tensors).unwrap();
        assert_eq!(export_tensors(&other.vs), message.tensors);

        let mut nan = message.tensors.clone();
        nan[0].data[0] = f32::NAN;
        let mut shape = message.tensors.clone();
        shape[1].shape[0] += 1;
        let mut missing = message.tensors.clone();
        missing.pop();
        let mut renamed = message.tensors.clone();
        renamed[2].name = "nope".into();
        let fresh = ModelTrainer::new(&small(), 3, Device::Cpu);
        let before = export_tensors(&fresh.vs);
        for bad in [nan, shape, missing, renamed] {
            assert!(import_tensors(&fresh.vs, &bad).is_err());
        }
        // All or nothing: the refused imports left the model as it was.
        assert_eq!(export_tensors(&fresh.vs), before);
    }

    #[test]
    fn checkpoint_restores_model_and_optimiser() {
        let replay = toy_replay();
        let mut a = ModelTrainer::new(&small(), 4, Device::Cpu);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..5 {
            a.train_step(&replay, &mut rng);
        }
        let dir = tempfile::tempdir().unwrap();
        a.save(dir.path()).unwrap();
        let mut b = ModelTrainer::new(&small(), 5, Device::Cpu);
        b.load(dir.path(), a.steps()).unwrap();
        assert_eq!(export_tensors(&a.vs), export_tensors(&b.vs));
        // Saved again, the restored trainer writes the same parameters and Adam moments.
        let again = tempfile::tempdir().unwrap();
        b.save(again.path()).unwrap();
        for file in ["model.safetensors", "model.adam.safetensors"] {
            let read = |dir: &Path| {
                let mut t = Tensor::read_safetensors(dir.join(file)).unwrap();
                t.sort_by(|x, y| x.0.cmp(&y.0));
                t
            };
            let (x, y) = (read(dir.path()), read(again.path()));
            assert_eq!(x.len(), y.len());
            for ((nx, tx), (ny, ty)) in x.iter().zip(&y) {
                assert_eq!(nx, ny);
                assert!(tx.equal(ty), "{file}: {nx} differs");
            }
        }
    }
}
