//! The model trainer: PlaNet's loss over sequence chunks, Adam with global-norm clipping, the
//! export of the model as a bus message and its checkpoint.
//!
//! loss = E[ 0.5 |o - dec(h, z)|^2 ]                       (observation, summed over values)
//!      + E[ 0.5 (reward_scale r - dec_r(h, z))^2 ]        (reward)
//!      + kl_scale E[ max(KL(q(z | h, o) || p(z | h)), free_nats) ]
//! with each expectation over the chunk's real frames (padding masked out), z sampled from
//! the posterior, and the free-nats floor per frame as in PlaNet.
//!
//! With `planet.model.terminal_value` the value head is fitted beside it on the same features,
//! detached (so the value shapes neither the model nor its features):
//!      + E[ 0.5 (V(h_k, z_k) - G_k)^2 ]                  (value)
//! G_k the lambda-return of [`lambda_returns`] on the chunk's scaled rewards.
//!
//! With `planet.train.threads` above 1 a step splits its batch's sequences into that many
//! shares, each on its own thread with its own copy of the model ([`Replica`]); every share
//! divides its sums by the whole batch's counts ([`Normalisers`]), so the shares' losses and
//! gradients add up to the batch's, and one Adam step follows their sum.

use std::collections::HashMap;
use std::path::Path;

use armprior_bus::{ModelMessage, NamedTensor};
use armprior_common::config::EnvConfig;
use armprior_common::env::layout;
use armprior_common::{PlanetConfig, ACTION_DIM, OBS_DIM};
use armprior_learner::adam::Adam;
use armprior_learner::schedule::linear_decay_factor;
use armprior_learner::Stat;
use rand::Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::agent::reached;
use crate::model::{Gaussian, Rssm, Sizes};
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
    /// The value head's loss, where the model has one.
    pub value_loss: Option<f64>,
}

impl TrainStats {
    /// By name, for the learner's metrics and learning curve: each the mean of the steps
    /// since the curve row before, but `grad_norm_max`, their largest gradient norm (one
    /// step's largest is its own).
    pub fn statistics(&self) -> Vec<(Stat, f64)> {
        let mut statistics = vec![
            (Stat::mean("losses/observation"), self.observation_loss),
            (Stat::mean("losses/reward"), self.reward_loss),
            (Stat::mean("losses/kl"), self.kl_loss),
            (Stat::mean("kl"), self.kl),
            (Stat::mean("grad_norm"), self.grad_norm),
            (Stat::max("grad_norm_max"), self.grad_norm),
        ];
        if let Some(value) = self.value_loss {
            statistics.push((Stat::mean("losses/value"), value));
        }
        statistics
    }

    /// The stats of two shares of one batch (each divided by the batch's counts): their sum.
    fn add(&mut self, share: &TrainStats) {
        self.observation_loss += share.observation_loss;
        self.reward_loss += share.reward_loss;
        self.kl_loss += share.kl_loss;
        self.kl += share.kl;
        self.value_loss = match (self.value_loss, share.value_loss) {
            (Some(a), Some(b)) => Some(a + b),
            (a, b) => a.or(b),
        };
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
    /// The training steps of the whole run, which `planet.train.lr_decay_fraction` decays the
    /// learning rate toward the end of (0: none known, the rate stays whole).
    budget: u64,
    /// `env.target_tolerance`: a frame whose hand is this near the target ended its episode
    /// (the value counts nothing after it).
    target_tolerance: f64,
    /// The model's parameters sorted by name, as the replicas' are.
    params: Vec<Tensor>,
    /// One copy of the model for each training thread past the first.
    replicas: Vec<Replica>,
}

/// A copy of the model for one more training thread (`planet.train.threads`). Before each
/// step its parameters are set to the model's; after it, its gradients are added to the
/// model's. It is never saved: the model is the trainer's.
struct Replica {
    /// Owns the copy's variables.
    _vs: nn::VarStore,
    model: Rssm,
    /// Its parameters sorted by name, in the order of [`ModelTrainer::params`].
    params: Vec<Tensor>,
}

/// The parameters of `vs` sorted by name.
fn sorted_parameters(vs: &nn::VarStore) -> Vec<Tensor> {
    let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars.into_iter().map(|(_, t)| t).collect()
}

/// What a batch's loss terms are divided by: its real frames, its frames with a reward, and
/// its frames the value head is fitted on (each at least 1). A share of a batch divides by
/// the whole batch's, so the shares' losses sum to the batch's.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Normalisers {
    frames: f64,
    reward_frames: f64,
    value_frames: f64,
}

impl Normalisers {
    /// The counts of `chunks`; the value's only where the model has a value head
    /// (`value_tolerance`, the target tolerance that ends an episode), 1 otherwise.
    fn of(chunks: &Chunks, value_tolerance: Option<f64>) -> Self {
        let count = |mask: &[f32]| mask.iter().map(|&m| f64::from(m)).sum::<f64>().max(1.0);
        let value_frames = value_tolerance.map_or(1.0, |tolerance| {
            // The value's weights depend only on the mask and the episode ends, not on the
            // values.
            let ended = episode_ends(chunks, tolerance);
            let zeros = vec![0.0; chunks.frames * chunks.batch];
            let (_, weights) =
                lambda_returns(&zeros, &zeros, &chunks.mask, &ended, chunks.batch, 1.0, 1.0);
            count(&weights)
        });
        Self {
            frames: count(&chunks.mask),
            reward_frames: count(&chunks.reward_mask),
            value_frames,
        }
    }
}

/// For each frame of `chunks` (frame-major), whether its episode ended there.
fn episode_ends(chunks: &Chunks, target_tolerance: f64) -> Vec<bool> {
    (0..chunks.frames * chunks.batch)
        .map(|at| {
            episode_ended(
                &chunks.obs[at * OBS_DIM..(at + 1) * OBS_DIM],
                target_tolerance,
            )
        })
        .collect()
}

/// The loss of a model (the trainer's, or a replica's on its own thread) and what it reads.
struct Objective<'a> {
    model: &'a Rssm,
    cfg: &'a PlanetConfig,
    device: Device,
    target_tolerance: f64,
}

impl ModelTrainer {
    /// A fresh model on `device` initialised from `seed` (libtorch's global generator), for
    /// the world `env`.
    pub fn new(cfg: &PlanetConfig, env: &EnvConfig, seed: u64, device: Device) -> Self {
        tch::manual_seed(seed as i64);
        let vs = nn::VarStore::new(device);
        let model = Rssm::new(&vs.root(), Sizes::new(cfg));
        let adam = Adam::new(&vs, cfg.train.lr).with_eps(cfg.train.adam_eps);
        let replicas = (1..cfg.train.threads)
            .map(|_| {
                let vs = nn::VarStore::new(device);
                let model = Rssm::new(&vs.root(), Sizes::new(cfg));
                let params = sorted_parameters(&vs);
                Replica {
                    _vs: vs,
                    model,
                    params,
                }
            })
            .collect();
        Self {
            cfg: cfg.clone(),
            device,
            params: sorted_parameters(&vs),
            vs,
            model,
            adam,
            steps: 0,
            budget: 0,
            target_tolerance: env.target_tolerance,
            replicas,
        }
    }

    /// The same, for a run of `budget` training steps in all (see [`Self::learning_rate`]).
    pub fn with_budget(mut self, budget: u64) -> Self {
        self.budget = budget;
        self
    }

    /// The learning rate of the next training step: `planet.train.lr`, decayed linearly toward zero
    /// over the last `planet.train.lr_decay_fraction` of the run's budget.
    pub fn learning_rate(&self) -> f64 {
        self.cfg.train.lr
            * linear_decay_factor(self.steps, self.budget, self.cfg.train.lr_decay_fraction)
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
        let norm = self.normalisers(chunks);
        self.objective()
            .loss(chunks, &self.posterior_noise(chunks), &norm)
    }

    /// Standard normal noise for the posterior's samples over `chunks`.
    fn posterior_noise(&self, chunks: &Chunks) -> Tensor {
        let shape = [
            chunks.frames as i64,
            chunks.batch as i64,
            self.model.sizes.stochastic,
        ];
        Tensor::randn(shape, (Kind::Float, self.device))
    }

    /// What a step on `chunks` divides its sums by (see [`Normalisers`]).
    fn normalisers(&self, chunks: &Chunks) -> Normalisers {
        let with_value = self.model.sizes.value;
        Normalisers::of(chunks, with_value.then_some(self.target_tolerance))
    }

    fn objective(&self) -> Objective<'_> {
        Objective {
            model: &self.model,
            cfg: &self.cfg,
            device: self.device,
            target_tolerance: self.target_tolerance,
        }
    }

    /// One training step on a batch drawn from `replay`.
    pub fn train_step(&mut self, replay: &SequenceReplay, rng: &mut impl Rng) -> TrainStats {
        let chunks = replay.sample(self.cfg.train.batch_size, self.cfg.train.chunk_length, rng);
        self.train_on(&chunks)
    }

    /// One training step on `chunks`.
    pub fn train_on(&mut self, chunks: &Chunks) -> TrainStats {
        let noise = self.posterior_noise(chunks);
        self.train_with_noise(chunks, &noise)
    }

    /// [`Self::train_on`] with the posterior's noise given (see [`Objective::loss`]).
    fn train_with_noise(&mut self, chunks: &Chunks, noise: &Tensor) -> TrainStats {
        let norm = self.normalisers(chunks);
        self.adam.zero_grad();
        let mut stats = if self.replicas.is_empty() {
            let (loss, stats) = self.objective().loss(chunks, noise, &norm);
            loss.backward();
            stats
        } else {
            self.shared_gradient(chunks, noise, &norm)
        };
        stats.grad_norm = self.adam.clip_grad_norm(self.cfg.train.grad_clip);
        self.adam.set_lr(self.learning_rate());
        self.adam.step();
        self.steps += 1;
        stats
    }

    /// The gradient of `chunks` into the model's parameters, the batch's sequences split
    /// evenly over the model (on this thread) and each replica (on a thread of its own):
    /// each share's loss is divided by the whole batch's counts, so the summed gradients and
    /// stats are the batch's.
    fn shared_gradient(
        &mut self,
        chunks: &Chunks,
        noise: &Tensor,
        norm: &Normalisers,
    ) -> TrainStats {
        let threads = self.replicas.len() + 1;
        let b = chunks.batch;
        let mut shares = (0..threads).map(|i| {
            let (start, end) = (b * i / threads, b * (i + 1) / threads);
            let noise = noise.narrow(1, start as i64, (end - start) as i64);
            (chunks.sequences(start..end), noise)
        });
        let (own_chunks, own_noise) = shares.next().expect("at least one share");
        tch::no_grad(|| {
            for replica in &self.replicas {
                for (mine, theirs) in self.params.iter().zip(&replica.params) {
                    theirs.shallow_clone().copy_(mine);
                    let mut grad = theirs.grad();
                    if grad.defined() {
                        let _ = grad.detach_().zero_();
                    }
                }
            }
        });
        let (cfg, device, target_tolerance) = (&self.cfg, self.device, self.target_tolerance);
        let (model, replicas) = (&self.model, &mut self.replicas);
        let stats = std::thread::scope(|scope| {
            let others: Vec<_> = replicas
                .iter_mut()
                .zip(shares)
                .map(|(replica, (share, noise))| {
                    scope.spawn(move || {
                        let objective = Objective {
                            model: &replica.model,
                            cfg,
                            device,
                            target_tolerance,
                        };
                        let (loss, stats) = objective.loss(&share, &noise, norm);
                        loss.backward();
                        stats
                    })
                })
                .collect();
            let objective = Objective {
                model,
                cfg,
                device,
                target_tolerance,
            };
            let (loss, mut stats) = objective.loss(&own_chunks, &own_noise, norm);
            loss.backward();
            for other in others {
                let share = other
                    .join()
                    .unwrap_or_else(|e| std::panic::resume_unwind(e));
                stats.add(&share);
            }
            stats
        });
        // Every share runs the same graph, so a parameter has a gradient in all or in none.
        tch::no_grad(|| {
            for replica in &self.replicas {
                for (mine, theirs) in self.params.iter().zip(&replica.params) {
                    let (mut own, other) = (mine.grad(), theirs.grad());
                    if own.defined() && other.defined() {
                        let _ = own.g_add_(&other);
                    }
                }
            }
        });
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

impl Objective<'_> {
    /// The loss of `chunks` and its parts (with gradients attached to the loss), each sum
    /// divided by `norm` (the chunks' own counts, or their whole batch's for a share), with
    /// the posterior's sample at frame k drawn as mean + std * `noise[k]` (`noise`: `[frames,
    /// batch, stochastic]`, standard normal).
    fn loss(&self, chunks: &Chunks, noise: &Tensor, norm: &Normalisers) -> (Tensor, TrainStats) {
        let (t, b) = (chunks.frames as i64, chunks.batch as i64);
        let device = self.device;
        let put =
            |data: &[f32], shape: &[i64]| Tensor::from_slice(data).view(shape).to_device(device);
        let obs = put(&chunks.obs, &[t, b, OBS_DIM as i64]);
        let actions = put(&chunks.actions, &[t, b, ACTION_DIM as i64]);
        let rewards = put(&chunks.rewards, &[t, b]);
        let mask = put(&chunks.mask, &[t, b]);
        let reward_mask = put(&chunks.reward_mask, &[t, b]);
        let m = self.model;
        let (features, kl) = self.filter(&obs, &actions, noise);

        let observation =
            ((m.decode_obs(&features) - &obs)
                .square()
                .sum_dim_intlist(-1, false, Kind::Float)
                * 0.5
                * &mask)
                .sum(Kind::Float)
                / norm.frames;
        let target = rewards * self.cfg.model.reward_scale;
        let reward = ((m.decode_reward(&features) - target).square() * 0.5 * &reward_mask)
            .sum(Kind::Float)
            / norm.reward_frames;
        let kl_floor =
            (kl.clamp_min(self.cfg.model.free_nats) * &mask).sum(Kind::Float) / norm.frames;
        let kl_mean = (kl.detach() * &mask).sum(Kind::Float) / norm.frames;
        let mut loss = &observation + &reward + &kl_floor * self.cfg.model.kl_scale;
        let value_loss = m.value(&features.detach()).map(|value| {
            let value_loss = self.value_loss(chunks, &value, norm);
            loss = &loss + &value_loss;
            value_loss.double_value(&[])
        });
        let stats = TrainStats {
            observation_loss: observation.double_value(&[]),
            reward_loss: reward.double_value(&[]),
            kl_loss: kl_floor.double_value(&[]),
            kl: kl_mean.double_value(&[]),
            grad_norm: 0.0,
            value_loss,
        };
        (loss, stats)
    }

    /// The posterior's pass over a chunk batch (`obs` `[frames, batch, obs]`, `actions` the
    /// actions that led to them): the features [h_t, z_t] of every frame, z_t the sample
    /// mean + std * `noise[t]` of q(z_t | h_t, o_t), and KL(q || p(z_t | h_t)) `[frames,
    /// batch]`.
    ///
    /// Only the transition and the posterior go frame by frame, since z_t feeds h_{t+1}.
    /// Everything else is one batched pass over all frames: the encoder, the parts of the
    /// input and posterior layers that read the action and the embedding (`FrameInputs`),
    /// and, after the loop, the prior (it reads only h_t) and the KL. The frame-by-frame
    /// loop is where a training step's small batch-row matrix multiplies and most of its ops
    /// are (`armprior planbench --train-only` times a step; docs/benchmarks.md).
    fn filter(&self, obs: &Tensor, actions: &Tensor, noise: &Tensor) -> (Tensor, Tensor) {
        let m = self.model;
        let (t, b) = (obs.size()[0], obs.size()[1]);
        let inputs = m.frame_inputs(actions, &m.encode(obs));
        let options = (Kind::Float, self.device);
        let mut h = Tensor::zeros([b, m.sizes.deterministic], options);
        let mut z = Tensor::zeros([b, m.sizes.stochastic], options);
        let frames = t as usize;
        let (mut hs, mut zs) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
        let (mut means, mut stds) = (Vec::with_capacity(frames), Vec::with_capacity(frames));
        for k in 0..t {
            h = m.deterministic_at(&h, &z, &inputs, k);
            let posterior = m.posterior_at(&h, &inputs, k);
            z = &posterior.mean + &posterior.std * noise.get(k);
            hs.push(h.shallow_clone());
            zs.push(z.shallow_clone());
            means.push(posterior.mean);
            stds.push(posterior.std);
        }
        let h = Tensor::stack(&hs, 0);
        let posterior = Gaussian {
            mean: Tensor::stack(&means, 0),
            std: Tensor::stack(&stds, 0),
        };
        let kl = posterior.kl(&m.prior(&h));
        (Tensor::cat(&[h, Tensor::stack(&zs, 0)], -1), kl)
    }

    /// The value head's loss on a chunk batch, `value` its `[frames, batch]` output: half the
    /// squared distance to the lambda-returns worked out from its own detached values.
    fn value_loss(&self, chunks: &Chunks, value: &Tensor, norm: &Normalisers) -> Tensor {
        let estimates = Vec::<f32>::try_from(&value.detach().to_device(Device::Cpu).flatten(0, -1))
            .expect("float values");
        let ended = episode_ends(chunks, self.target_tolerance);
        let scaled: Vec<f32> = chunks
            .rewards
            .iter()
            .map(|&r| r * self.cfg.model.reward_scale as f32)
            .collect();
        let (targets, weights) = lambda_returns(
            &estimates,
            &scaled,
            &chunks.mask,
            &ended,
            chunks.batch,
            self.cfg.objective.discount as f32,
            self.cfg.model.value_lambda as f32,
        );
        let shape = [chunks.frames as i64, chunks.batch as i64];
        let put = |data: &[f32]| Tensor::from_slice(data).view(shape).to_device(self.device);
        let weights = put(&weights);
        ((value - put(&targets)).square() * 0.5 * &weights).sum(Kind::Float) / norm.value_frames
    }
}

/// Whether an episode ended at this observation vector: the hand within `tolerance` of the
/// target (terminated), or the time limit reached (t/T = 1; the time is part of the state, so
/// nothing follows it either).
fn episode_ended(frame: &[f32], tolerance: f64) -> bool {
    let target = &frame[layout::TARGET];
    let target = [f64::from(target[0]), f64::from(target[1])];
    reached(frame, target, tolerance) || frame[layout::TIME_FRACTION] >= 1.0
}

/// The value head's targets and loss weights over a time-major `[frames][batch]` chunk batch:
/// `values` its own estimates V_k, `rewards` the reward into each frame, `mask` 1 on real
/// frames, `ended` where an episode ended (nothing follows). Backwards from each chunk's last
/// real frame, with gamma the discount:
///   G_k = r_{k+1} + gamma ((1 - lambda) V_{k+1} + lambda G_{k+1})   (frame k+1 not ended)
///   G_k = r_{k+1}                                                     (frame k+1 ended)
/// where G of the last real frame is its own V (the bootstrap) unless it ended (then 0).
/// Weights are 1 on every real frame that did not end, but the chunk's last: its target
/// would be itself. A frame that ended is not fitted: the planner never reads the value
/// there, and its features differ from the frame before it by little more than the time, so
/// fitting it to 0 beside a neighbour fitted to the last reward pulled both toward the
/// middle.
pub fn lambda_returns(
    values: &[f32],
    rewards: &[f32],
    mask: &[f32],
    ended: &[bool],
    batch: usize,
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let frames = values.len() / batch;
    let mut targets = vec![0.0; values.len()];
    let mut weights = vec![0.0; values.len()];
    for b in 0..batch {
        let at = |k: usize| k * batch + b;
        let Some(last) = (0..frames).rev().find(|&k| mask[at(k)] > 0.0) else {
            continue;
        };
        // G of the frame after the current one, and its estimate.
        let mut g_next = if ended[at(last)] {
            0.0
        } else {
            values[at(last)]
        };
        targets[at(last)] = g_next;
        for k in (0..last).rev() {
            let next = at(k + 1);
            let g = if ended[at(k)] {
                0.0
            } else if ended[next] {
                rewards[next]
            } else {
                rewards[next] + gamma * ((1.0 - lambda) * values[next] + lambda * g_next)
            };
            targets[at(k)] = g;
            weights[at(k)] = if ended[at(k)] { 0.0 } else { 1.0 };
            g_next = g;
        }
    }
    (targets, weights)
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
        let mut cfg = PlanetConfig::default();
        (
            cfg.model.deterministic,
            cfg.model.stochastic,
            cfg.model.hidden,
        ) = (32, 8, 32);
        (cfg.train.batch_size, cfg.train.chunk_length) = (8, 10);
        cfg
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
        let mut trainer = ModelTrainer::new(&small(), &EnvConfig::default(), 0, Device::Cpu);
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

    /// The posterior's pass as its recursion reads, every part at its own frame through the
    /// model's per-step methods (the ones the planner's belief filter runs): the reference
    /// for the batched [`ModelTrainer::filter`].
    fn filter_frame_by_frame(
        m: &Rssm,
        obs: &Tensor,
        actions: &Tensor,
        noise: &Tensor,
    ) -> (Tensor, Tensor) {
        let (t, b) = (obs.size()[0], obs.size()[1]);
        let mut h = Tensor::zeros([b, m.sizes.deterministic], (Kind::Float, Device::Cpu));
        let mut z = Tensor::zeros([b, m.sizes.stochastic], (Kind::Float, Device::Cpu));
        let (mut features, mut kls) = (Vec::new(), Vec::new());
        for k in 0..t {
            h = m.deterministic(&h, &z, &actions.get(k));
            let posterior = m.posterior(&h, &m.encode(&obs.get(k)));
            z = &posterior.mean + &posterior.std * noise.get(k);
            kls.push(posterior.kl(&m.prior(&h)));
            features.push(Tensor::cat(&[&h, &z], -1));
        }
        (Tensor::stack(&features, 0), Tensor::stack(&kls, 0))
    }

    #[test]
    fn the_batched_filter_equals_the_frame_by_frame_recursion_and_its_gradients() {
        let replay = toy_replay();
        let trainer = ModelTrainer::new(&small(), &EnvConfig::default(), 7, Device::Cpu);
        let chunks = replay.sample(6, 10, &mut ChaCha8Rng::seed_from_u64(7));
        let (t, b) = (chunks.frames as i64, chunks.batch as i64);
        let obs = Tensor::from_slice(&chunks.obs).view([t, b, OBS_DIM as i64]);
        let actions = Tensor::from_slice(&chunks.actions).view([t, b, ACTION_DIM as i64]);
        // Any fixed noise will do: both passes must turn it into the same samples.
        let noise = Tensor::from_slice(
            &(0..t * b * 8)
                .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
                .collect::<Vec<f32>>(),
        )
        .view([t, b, 8]);
        // The parameters the filter reads: all but the decoders'.
        let mut vars: Vec<(String, Tensor)> = trainer
            .vs
            .variables()
            .into_iter()
            .filter(|(name, _)| !name.contains("decoder"))
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        // encoder 2 + input 1 + prior 2 + posterior 2 layers, weight and bias each; GRU 4.
        assert_eq!(
            vars.len(),
            18,
            "{:?}",
            vars.iter().map(|v| &v.0).collect::<Vec<_>>()
        );
        let (names, vars): (Vec<String>, Vec<Tensor>) = vars.into_iter().unzip();
        let pass = |(features, kl): (Tensor, Tensor)| {
            // A scalar that reads every feature and every KL term, for the gradients.
            let scalar = features.square().sum(Kind::Float) + kl.sum(Kind::Float);
            let grads = Tensor::run_backward(&[&scalar], &vars, false, false);
            (features.detach(), kl.detach(), grads)
        };
        let (features, kl, grads) = pass(trainer.objective().filter(&obs, &actions, &noise));
        let (features_ref, kl_ref, grads_ref) = pass(filter_frame_by_frame(
            &trainer.model,
            &obs,
            &actions,
            &noise,
        ));
        assert_eq!(features.size(), [t, b, 40]);
        assert_eq!(kl.size(), [t, b]);
        let gap = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
        assert!(
            gap(&features, &features_ref) < 1e-5,
            "{}",
            gap(&features, &features_ref)
        );
        assert!(gap(&kl, &kl_ref) < 1e-4, "{}", gap(&kl, &kl_ref));
        // Every parameter gets the same gradient, the split input and posterior weights too.
        for ((name, g), g_ref) in names.iter().zip(&grads).zip(&grads_ref) {
            let scale = g_ref.abs().max().double_value(&[]);
            assert!(scale > 0.0, "{name} gets no gradient");
            assert!(
                gap(g, g_ref) < 1e-4 * scale,
                "{name}: {} of {scale}",
                gap(g, g_ref)
            );
        }
    }

    #[test]
    fn a_step_split_over_threads_gives_the_one_thread_gradient_and_losses() {
        let replay = toy_replay();
        // The value head too, so its share of the loss is split as well.
        let cfg = |threads| {
            let mut cfg = small();
            (cfg.train.threads, cfg.model.terminal_value) = (threads, true);
            cfg
        };
        let env = EnvConfig::default();
        let mut one = ModelTrainer::new(&cfg(1), &env, 5, Device::Cpu);
        // 8 sequences over 3 threads: shares of 2, 3 and 3.
        let mut three = ModelTrainer::new(&cfg(3), &env, 5, Device::Cpu);
        assert_eq!(three.replicas.len(), 2);
        // The same seed is not enough for the same start: libtorch's generator is global to
        // the process, and another test's draws on a parallel thread between the seed and
        // the initialisation gave `three` other parameters (CI failed so once). Copy them.
        import_tensors(&three.vs, &export_tensors(&one.vs)).unwrap();
        assert_eq!(parameters(&one), parameters(&three));
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let gap = |a: &Tensor, b: &Tensor| (a - b).abs().max().double_value(&[]);
        // Two steps: the second shows the replicas start from the stepped model.
        for step in 0..2 {
            let mut chunks = replay.sample(8, 10, &mut rng);
            // The toy's hand sits on its target, which would end every frame and leave the
            // value nothing to fit: put the target away from it.
            for frame in chunks.obs.chunks_mut(OBS_DIM) {
                frame[layout::TARGET.start] = 1.0;
            }
            let noise = one.posterior_noise(&chunks);
            let a = one.train_with_noise(&chunks, &noise);
            let b = three.train_with_noise(&chunks, &noise);
            assert!(a.value_loss.unwrap() > 0.0, "step {step}: {a:?}");
            for (x, y) in [
                (a.observation_loss, b.observation_loss),
                (a.reward_loss, b.reward_loss),
                (a.kl_loss, b.kl_loss),
                (a.kl, b.kl),
                (a.grad_norm, b.grad_norm),
                (a.value_loss.unwrap(), b.value_loss.unwrap()),
            ] {
                assert!(
                    (x - y).abs() <= 1e-5 * x.abs().max(1.0),
                    "step {step}: {a:?} {b:?}"
                );
            }
            for (p, q) in one.params.iter().zip(&three.params) {
                let (g, h) = (p.grad(), q.grad());
                let scale = g.abs().max().double_value(&[]);
                assert!(
                    gap(&g, &h) <= 1e-4 * scale.max(1e-6),
                    "step {step}: {}",
                    gap(&g, &h)
                );
            }
        }
    }

    #[test]
    fn lambda_returns_match_the_recursion_worked_by_hand() {
        // Two chunks of 4 frames, time-major (index k * 2 + b), gamma 0.5.
        // b = 0: 4 real frames, none ended, V = 1, 2, 3, 4, rewards into frames 1..3 all 1.
        // b = 1: 3 real frames, the third at the target, V = 10, 20, 30, rewards 2 and 4.
        let values = [1.0, 10.0, 2.0, 20.0, 3.0, 30.0, 4.0, 40.0];
        let rewards = [0.0, 0.0, 1.0, 2.0, 1.0, 4.0, 1.0, 0.0];
        let mask = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0];
        let ended = [false, false, false, false, false, true, false, false];
        // lambda 0.5, b = 0: G3 = V3 = 4 (bootstrap, weight 0);
        // G2 = 1 + 0.5 (0.5 * 4 + 0.5 * 4) = 3; G1 = 1 + 0.5 (0.5 * 3 + 0.5 * 3) = 2.5;
        // G0 = 1 + 0.5 (0.5 * 2 + 0.5 * 2.5) = 2.125.
        // b = 1: G2 = 0 (ended, weight 0); G1 = r2 = 4 (the next frame ended);
        // G0 = 2 + 0.5 (0.5 * 20 + 0.5 * 4) = 8; frame 3 is padding.
        let (targets, weights) = lambda_returns(&values, &rewards, &mask, &ended, 2, 0.5, 0.5);
        assert_eq!(targets, [2.125, 8.0, 2.5, 4.0, 3.0, 0.0, 4.0, 0.0]);
        assert_eq!(weights, [1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0]);
        // lambda 0 is one-step TD: G_k = r + 0.5 V_{k+1}: b = 0 gives 2, 2.5, 3.
        let (td, _) = lambda_returns(&values, &rewards, &mask, &ended, 2, 0.5, 0.0);
        assert_eq!([td[0], td[2], td[4]], [2.0, 2.5, 3.0]);
    }

    #[test]
    fn an_episode_ends_at_the_target_or_the_time_limit() {
        let tolerance = EnvConfig::default().target_tolerance;
        let mut frame = [0.0f32; OBS_DIM];
        frame[layout::TARGET.start] = 0.5;
        frame[layout::TIME_FRACTION] = 0.4;
        assert!(!episode_ended(&frame, tolerance));
        frame[layout::X.start] = 0.5 - 0.9 * tolerance as f32;
        assert!(episode_ended(&frame, tolerance));
        frame[layout::X.start] = 0.0;
        frame[layout::TIME_FRACTION] = 1.0;
        assert!(episode_ended(&frame, tolerance));
    }

    #[test]
    fn the_value_head_learns_the_discounted_return_of_a_constant_reward() {
        // 8-step episodes (t/T = k / 8, the last at the time limit), each inside one chunk of
        // 10, target 1 m from the hand, reward 0.1 a step, so 1 scaled by reward_scale 10.
        // The value of frame k is sum_{j < 8 - k} gamma^j = (1 - gamma^(8 - k)) / (1 - gamma):
        // with gamma 0.9, 5.70 at frame 0, 4.10 at frame 3 and 1 at frame 7.
        let mut cfg = small();
        cfg.model.terminal_value = true;
        cfg.objective.discount = 0.9;
        // Every episode fits in its chunk: lambda 1 fits each frame to its exact return
        // (the recursion itself is checked by hand above).
        cfg.model.value_lambda = 1.0;
        let mut replay = SequenceReplay::new(10_000);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..20 {
            let mut obs = [0.0f32; OBS_DIM];
            obs[layout::TARGET.start] = 1.0;
            for k in 0..8 {
                let action: [f32; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                let mut next = obs;
                next[layout::TIME_FRACTION] = (k + 1) as f32 / 8.0;
                let t = Transition {
                    obs,
                    action,
                    reward: 0.1,
                    next_obs: next,
                    terminated: false,
                    truncated: k == 7,
                };
                replay.push(t.as_ref());
                obs = next;
            }
        }
        let mut trainer = ModelTrainer::new(&cfg, &EnvConfig::default(), 6, Device::Cpu);
        for _ in 0..1000 {
            trainer.train_step(&replay, &mut rng);
        }
        let value_of = |k: usize| {
            let episode = replay.episodes().next().unwrap();
            let chunks = Chunks {
                frames: k + 1,
                batch: 1,
                obs: episode.obs[..(k + 1) * OBS_DIM].to_vec(),
                actions: [
                    vec![0.0; ACTION_DIM],
                    episode.actions[..k * ACTION_DIM].to_vec(),
                ]
                .concat(),
                rewards: vec![0.1; k + 1],
                mask: vec![1.0; k + 1],
                reward_mask: vec![1.0; k + 1],
            };
            let m = trainer.model();
            let (t, b) = (chunks.frames as i64, 1);
            let obs = Tensor::from_slice(&chunks.obs).view([t, b, OBS_DIM as i64]);
            let actions = Tensor::from_slice(&chunks.actions).view([t, b, ACTION_DIM as i64]);
            tch::no_grad(|| {
                let embedded = m.encode(&obs);
                let mut h = Tensor::zeros([b, m.sizes.deterministic], (Kind::Float, Device::Cpu));
                let mut z = Tensor::zeros([b, m.sizes.stochastic], (Kind::Float, Device::Cpu));
                for i in 0..t {
                    h = m.deterministic(&h, &z, &actions.get(i));
                    z = m.posterior(&h, &embedded.get(i)).mean;
                }
                m.value(&Tensor::cat(&[&h, &z], -1))
                    .unwrap()
                    .double_value(&[0])
            })
        };
        // The fit is close, not exact, in 1000 steps: the model's features learn beside it,
        // and the posterior's samples come from libtorch's global generator, which the tests
        // running beside this one draw from too, so the run is not repeatable. Over seven
        // runs every frame came within 0.65 of its return (mostly below it, the fit still
        // climbing), and the values fell frame by frame. A missing discount would put V(0) at
        // 8, a value not fitted at all near 0. That ended frames are left out of the fit is
        // checked in `lambda_returns_match_the_recursion_worked_by_hand`.
        let values: Vec<f64> = (0..8).map(value_of).collect();
        for (k, &value) in values.iter().enumerate() {
            let expected = (1.0 - 0.9f64.powi(8 - k as i32)) / 0.1;
            assert!(
                (value - expected).abs() < 1.0,
                "V(frame {k}) = {value}, expected {expected:.2}: {values:?}"
            );
        }
        assert!(
            values.windows(2).all(|w| w[1] < w[0]),
            "the value falls as the episode runs out: {values:?}"
        );
        // Its loss is reported beside the model's.
        let stats = trainer.train_step(&replay, &mut rng);
        assert_eq!(stats.statistics().last().unwrap().0.name, "losses/value");
    }

    /// The parameters as one vector, in the export's order.
    fn parameters(trainer: &ModelTrainer) -> Vec<f32> {
        export_tensors(&trainer.vs)
            .into_iter()
            .flat_map(|t| t.data)
            .collect()
    }

    #[test]
    fn the_learning_rate_decays_over_the_last_fraction_of_the_budget() {
        let replay = toy_replay();
        let mut cfg = small();
        cfg.train.lr_decay_fraction = 0.5;
        let env = EnvConfig::default();
        let mut decayed = ModelTrainer::new(&cfg, &env, 8, Device::Cpu).with_budget(10);
        let mut whole = ModelTrainer::new(&small(), &env, 9, Device::Cpu);
        import_tensors(&whole.vs, &export_tensors(&decayed.vs)).unwrap();
        // 10 steps, the last 5 decaying: whole through step 5 (5 of 5 left), then 4/5 to 1/5,
        // and 1/5 past the budget.
        let factors = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.8, 0.6, 0.4, 0.2, 0.2];
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for (step, factor) in factors.into_iter().enumerate() {
            let rate = decayed.learning_rate();
            assert!(
                (rate - cfg.train.lr * factor).abs() < 1e-12,
                "step {step}: {rate}"
            );
            let chunks = replay.sample(8, 10, &mut rng);
            let (t, b) = (chunks.frames, chunks.batch);
            let noise = Tensor::from_slice(
                &(0..t * b * 8)
                    .map(|i| ((i * 53 % 97) as f32 / 48.0) - 1.0)
                    .collect::<Vec<f32>>(),
            )
            .view([t as i64, b as i64, 8]);
            let start = parameters(&decayed);
            decayed.train_with_noise(&chunks, &noise);
            if step > 6 {
                continue;
            }
            whole.train_with_noise(&chunks, &noise);
            let (d, w) = (parameters(&decayed), parameters(&whole));
            if step < 6 {
                assert_eq!(d, w, "step {step}: the rate is whole, the steps the same");
                continue;
            }
            // Step 6 starts from the same parameters and Adam moments, so it is the whole
            // step times 0.8, parameter by parameter.
            let mut largest = 0f32;
            for ((s, d), w) in start.iter().zip(&d).zip(&w) {
                let expected = 0.8 * (w - s);
                largest = largest.max((d - s - expected).abs());
            }
            let scale = start
                .iter()
                .zip(&w)
                .fold(0f32, |m, (s, w)| m.max((w - s).abs()));
            assert!(
                largest < 1e-3 * scale,
                "off by {largest} on steps of {scale}"
            );
        }
        assert_eq!(decayed.steps(), 11);
    }

    #[test]
    fn export_import_round_trips_and_refuses_bad_tensors() {
        let trainer = ModelTrainer::new(&small(), &EnvConfig::default(), 1, Device::Cpu);
        let message = trainer.export("test", 10, false);
        let other = ModelTrainer::new(&small(), &EnvConfig::default(), 2, Device::Cpu);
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
        let fresh = ModelTrainer::new(&small(), &EnvConfig::default(), 3, Device::Cpu);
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
        let mut a = ModelTrainer::new(&small(), &EnvConfig::default(), 4, Device::Cpu);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        for _ in 0..5 {
            a.train_step(&replay, &mut rng);
        }
        let dir = tempfile::tempdir().unwrap();
        a.save(dir.path()).unwrap();
        let mut b = ModelTrainer::new(&small(), &EnvConfig::default(), 5, Device::Cpu);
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
