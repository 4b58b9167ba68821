//! Soft Actor-Critic on libtorch, read top to bottom: the networks, then one flat update.
//!
//! Actor: obs -> 128 -> ReLU -> 128 -> ReLU -> (mean, log_std); a = tanh(u), u ~ N(mean, std).
//! Critics: two (obs, a) -> 128 -> ReLU -> 128 -> ReLU -> 1, computed as one batched network
//! (`[2, n, features]`, one `baddbmm` per layer for both).
//! Temperature: log(alpha) learned toward the target entropy (-|A| by default).
//!
//! Two variants ([`SacVariant`]):
//! - `sac`, the paper's: Polyak-averaged target critics give the Bellman target.
//! - `crossq` (Bhatt et al., ICLR 2024): no target critics; batch renormalisation before every
//!   critic layer, with current and next state-actions through the critic in one joint pass,
//!   so the normalisation sees both distributions; the actor and temperature update every
//!   `policy_delay` steps. The actor has no normalisation here (the CrossQ paper's has), so
//!   the exported policy stays the plain MLP actors run in pure Rust.
//!
//! Speed (docs/benchmarks.md, `bench/compare_sac_update.sh`): the parameters of each network
//! live in one flat buffer (`crate::flat`), gradients come from `autograd.grad` for exactly
//! the network being stepped, and Adam, Polyak averaging and the temperature cost a few ops.

use std::path::Path;

use armprior_common::config::{SacConfig, SacVariant};
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::{DenseLayer, PolicyWeights};
use tch::{Kind, Tensor};

use crate::flat::{read_named, AdamConfig, FlatAdam, FlatParams, Init, ParamSpec, ScalarAdam};
use crate::sac::replay::Batch;
use crate::{Error, Result};

const LOG_2PI: f64 = 1.837_877_066_409_345_5;
const A: i64 = ACTION_DIM as i64;
const CRITIC_IN: i64 = (OBS_DIM + ACTION_DIM) as i64;

/// The actor's parameters: weights stored `[inputs, outputs]`, the mean and log-std heads as
/// one layer of 2|A| outputs (mean first).
fn actor_specs(hidden: i64) -> Vec<ParamSpec> {
    let o = OBS_DIM as i64;
    vec![
        ParamSpec::new("fc1.w", &[o, hidden], Init::Uniform { fan_in: o }),
        ParamSpec::new("fc1.b", &[hidden], Init::Uniform { fan_in: o }),
        ParamSpec::new("fc2.w", &[hidden, hidden], Init::Uniform { fan_in: hidden }),
        ParamSpec::new("fc2.b", &[hidden], Init::Uniform { fan_in: hidden }),
        ParamSpec::new("head.w", &[hidden, 2 * A], Init::Uniform { fan_in: hidden }),
        ParamSpec::new("head.b", &[2 * A], Init::Uniform { fan_in: hidden }),
    ]
}

/// Both critics' parameters, stacked on a leading dimension of 2; with `renorm`, the scale
/// and shift of the batch renormalisation before each layer.
fn critic_specs(hidden: i64, renorm: bool) -> Vec<ParamSpec> {
    let mut specs = Vec::new();
    for (i, (name, inputs, outputs)) in [
        ("fc1", CRITIC_IN, hidden),
        ("fc2", hidden, hidden),
        ("out", hidden, 1),
    ]
    .into_iter()
    .enumerate()
    {
        if renorm {
            specs.push(ParamSpec::new(
                format!("bn{i}.scale"),
                &[2, 1, inputs],
                Init::Const(1.0),
            ));
            specs.push(ParamSpec::new(
                format!("bn{i}.shift"),
                &[2, 1, inputs],
                Init::Const(0.0),
            ));
        }
        let init = Init::Uniform { fan_in: inputs };
        specs.push(ParamSpec::new(
            format!("{name}.w"),
            &[2, inputs, outputs],
            init,
        ));
        specs.push(ParamSpec::new(format!("{name}.b"), &[2, 1, outputs], init));
    }
    specs
}

/// The actor's forward pass.
struct Actor {
    params: FlatParams,
    /// The Polyak average of `params` that is exported, when `sac.policy_average > 0`.
    average: Option<FlatParams>,
    bounds: [f64; 2],
}

impl Actor {
    /// The parameters actors and evaluators get: the average if there is one.
    fn exported(&self) -> &FlatParams {
        self.average.as_ref().unwrap_or(&self.params)
    }

    /// Mean and log standard deviation of the pre-tanh Gaussian.
    fn distribution(&self, obs: &Tensor) -> (Tensor, Tensor) {
        self.distribution_of(&self.params, obs)
    }

    fn distribution_of(&self, p: &FlatParams, obs: &Tensor) -> (Tensor, Tensor) {
        let h = p.get("fc1.b").addmm(obs, p.get("fc1.w")).relu();
        let h = p.get("fc2.b").addmm(&h, p.get("fc2.w")).relu();
        let out = p.get("head.b").addmm(&h, p.get("head.w"));
        let [lo, hi] = self.bounds;
        // Squash log_std smoothly into [lo, hi] (as CleanRL does):
        // lo + (hi - lo)(tanh(raw) + 1)/2 = tanh(raw) k + (lo + k), k = (hi - lo)/2.
        let k = 0.5 * (hi - lo);
        let log_std = out.narrow(1, A, A).tanh() * k + (lo + k);
        (out.narrow(1, 0, A), log_std)
    }

    /// A reparameterised sample a = tanh(u) and its log-probability (summed over dims),
    /// including the tanh change of variables log(1 - tanh(u)^2).
    fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.distribution(obs);
        let eps = mean.randn_like();
        let action = mean.addcmul(&log_std.exp(), &eps).tanh();
        let squash = (-action.square() + (1.0 + 1e-6)).log();
        let log_prob = (eps.square() * -0.5 - log_std - squash).sum_dim_intlist(
            [1i64].as_slice(),
            true,
            Kind::Float,
        ) - (0.5 * LOG_2PI * A as f64);
        (action, log_prob)
    }
}

/// The running statistics of one layer's batch renormalisation (Ioffe, 2017), `[2, 1,
/// features]`: per critic, over the batch dimension.
struct Renorm {
    mean: Tensor,
    var: Tensor,
}

/// How the critics normalise: from the batch (training) or the running statistics.
#[derive(Clone, Copy, PartialEq)]
enum NormMode {
    Train,
    Eval,
}

/// The twin critics, batched, and what the variant adds: target copies (`sac`) or running
/// statistics (`crossq`).
struct Critics {
    params: FlatParams,
    target: Option<FlatParams>,
    renorm: Vec<Renorm>,
}

impl Critics {
    /// Q of both critics, `[2, n, 1]`, for inputs `x = [obs, action]` of `[n, OBS + A]`.
    fn forward(
        p: &FlatParams,
        x: &Tensor,
        mut norm: Option<(&mut [Renorm], NormMode, &Bn)>,
    ) -> Tensor {
        let n = x.size()[0];
        let mut h = x.unsqueeze(0).expand([2, n, CRITIC_IN], false);
        for (i, layer) in ["fc1", "fc2", "out"].into_iter().enumerate() {
            if let Some((stats, mode, bn)) = norm.as_mut() {
                let scale = p.get(&format!("bn{i}.scale"));
                let shift = p.get(&format!("bn{i}.shift"));
                h = bn.apply(&h, &mut stats[i], *mode, scale, shift);
            }
            h = p
                .get(&format!("{layer}.b"))
                .baddbmm(&h, p.get(&format!("{layer}.w")), 1.0, 1.0);
            if layer != "out" {
                h = h.relu();
            }
        }
        h
    }
}

/// The numbers of batch renormalisation and where training stands.
struct Bn {
    momentum: f64,
    eps: f64,
    /// Plain batch normalisation until this many critic updates, then renormalisation.
    warmup: u64,
    r_max: f64,
    d_max: f64,
    updates: u64,
}

impl Bn {
    /// `scale * normalise(x) + shift`, normalised over the batch dimension of `[2, n, f]`.
    /// Written as `(x - mean) k + c` with the small `[2, 1, f]` factors folded first, so the
    /// big tensor sees two passes; mean and variance are plain reductions (libtorch's
    /// Welford `var_mean` along a strided dimension took a fifth of the update).
    fn apply(
        &self,
        x: &Tensor,
        stats: &mut Renorm,
        mode: NormMode,
        scale: &Tensor,
        shift: &Tensor,
    ) -> Tensor {
        if mode == NormMode::Eval {
            let k = scale * (&stats.var + self.eps).rsqrt();
            return (shift - &stats.mean * &k).addcmul(x, &k);
        }
        let mean = x.mean_dim([1i64].as_slice(), true, Kind::Float);
        let centred = x - &mean;
        let var = centred
            .square()
            .mean_dim([1i64].as_slice(), true, Kind::Float);
        let inv_std = (&var + self.eps).rsqrt();
        let (k, c) = if self.updates >= self.warmup {
            // Renormalise toward the running statistics; r and d carry no gradient.
            let (r, d) = tch::no_grad(|| {
                let running_std = (&stats.var + self.eps).sqrt();
                let std = inv_std.detach().reciprocal();
                let r = (std / &running_std).clamp(1.0 / self.r_max, self.r_max);
                let d =
                    ((mean.detach() - &stats.mean) / running_std).clamp(-self.d_max, self.d_max);
                (r, d)
            });
            (inv_std * r * scale, d * scale + shift)
        } else {
            (inv_std * scale, shift.shallow_clone())
        };
        // Running statistics with the unbiased variance, as torch's batch norm keeps them.
        tch::no_grad(|| {
            let n = x.size()[1] as f64;
            let _ = stats.mean.lerp_(&mean.detach(), self.momentum);
            let unbiased = var.detach() * (n / (n - 1.0).max(1.0));
            let _ = stats.var.lerp_(&unbiased, self.momentum);
        });
        c.addcmul(&centred, &k)
    }
}

/// Losses and temperature of one update, for the live metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    /// The latest actor loss (CrossQ updates the actor every `policy_delay` steps).
    pub actor_loss: f64,
    pub alpha_loss: f64,
    pub alpha: f64,
    /// Mean of -log pi(a|s) over the batch, from the latest actor update.
    pub entropy: f64,
}

/// The learner's networks, optimisers and temperature.
pub struct Sac {
    cfg: SacConfig,
    target_entropy: f64,
    actor: Actor,
    critics: Critics,
    bn: Option<Bn>,
    log_alpha: f64,
    actor_opt: FlatAdam,
    critic_opt: FlatAdam,
    alpha_opt: ScalarAdam,
    policy_delay: u64,
    last: UpdateStats,
    updates: u64,
    device: tch::Device,
}

impl Sac {
    /// Fresh networks on `device` initialised from `seed` (libtorch's global generator).
    pub fn new(cfg: &SacConfig, seed: u64, device: tch::Device) -> Result<Self> {
        tch::manual_seed(seed as i64);
        let hidden = cfg.hidden as i64;
        let crossq = cfg.variant == SacVariant::Crossq;
        let params = FlatParams::new(actor_specs(hidden), device);
        let average = (cfg.policy_average > 0.0).then(|| {
            let mut average = FlatParams::new(actor_specs(hidden), device);
            average.copy_from(&params);
            average
        });
        let actor = Actor {
            params,
            average,
            bounds: cfg.log_std_bounds,
        };
        let params = FlatParams::new(critic_specs(hidden, crossq), device);
        let (target, renorm, bn, betas, policy_delay) = if crossq {
            let q = &cfg.crossq;
            let renorm = [CRITIC_IN, hidden, hidden]
                .into_iter()
                .map(|f| Renorm {
                    mean: Tensor::zeros([2, 1, f], (Kind::Float, device)),
                    var: Tensor::ones([2, 1, f], (Kind::Float, device)),
                })
                .collect();
            let bn = Bn {
                momentum: q.momentum,
                eps: q.eps,
                warmup: q.warmup_updates,
                r_max: q.r_max,
                d_max: q.d_max,
                updates: 0,
            };
            (None, renorm, Some(bn), q.adam_betas, q.policy_delay)
        } else {
            let mut target = FlatParams::new(critic_specs(hidden, false), device);
            target.copy_from(&params);
            (Some(target), Vec::new(), None, cfg.adam_betas, 1)
        };
        let adam = |lr: f64| AdamConfig {
            lr,
            beta1: betas[0],
            beta2: betas[1],
            eps: 1e-8,
        };
        Ok(Self {
            device,
            target_entropy: cfg.target_entropy.unwrap_or(-(ACTION_DIM as f64)),
            cfg: cfg.clone(),
            actor_opt: FlatAdam::new(&actor.params, adam(cfg.actor_lr)),
            critic_opt: FlatAdam::new(&params, adam(cfg.critic_lr)),
            alpha_opt: ScalarAdam::new(adam(cfg.alpha_lr)),
            actor,
            critics: Critics {
                params,
                target,
                renorm,
            },
            bn,
            log_alpha: cfg.initial_alpha.ln(),
            policy_delay,
            last: UpdateStats::default(),
            updates: 0,
        })
    }

    /// Gradient updates taken so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp()
    }

    /// One update on `batch`.
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        let n = batch.size as i64;
        let device = self.device;
        let put =
            |data: &[f32], width: i64| Tensor::from_slice(data).view([n, width]).to_device(device);
        let obs = put(&batch.obs, OBS_DIM as i64);
        let actions = put(&batch.actions, A);
        let rewards = put(&batch.rewards, 1) * self.cfg.reward_scale;
        let next_obs = put(&batch.next_obs, OBS_DIM as i64);
        // gamma^k, or 0 where the episode ended within the k steps of the target (success, and
        // the time limit unless sac.bootstrap_truncated): the replay works it out.
        let discount = put(&batch.discount, 1);
        let alpha = self.alpha();

        let (next_action, next_log_prob) = tch::no_grad(|| self.actor.sample(&next_obs));
        let input = Tensor::cat(&[&obs, &actions], 1);
        let (q, target) = match &self.critics.target {
            // The paper's SAC: the soft Bellman target from the target critics.
            Some(target_params) => {
                let next_q = tch::no_grad(|| {
                    let next_input = Tensor::cat(&[&next_obs, &next_action], 1);
                    Critics::forward(target_params, &next_input, None).amin(0, false)
                });
                let q = Critics::forward(&self.critics.params, &input, None);
                (q, next_q)
            }
            // CrossQ: current and next state-actions in one pass through the online critics,
            // the next half detached.
            None => {
                let next_input = Tensor::cat(&[&next_obs, &next_action], 1);
                let joint = Tensor::cat(&[&input, &next_input], 0);
                let bn = self.bn.as_ref().expect("crossq has its normalisation");
                let both = Critics::forward(
                    &self.critics.params,
                    &joint,
                    Some((&mut self.critics.renorm, NormMode::Train, bn)),
                );
                let next_q = both.narrow(1, n, n).detach().amin(0, false);
                (both.narrow(1, 0, n), next_q)
            }
        };
        let target = rewards + discount * (target - next_log_prob * alpha);
        // mean over both critics = half the sum of each critic's mean.
        let critic_loss = (q - target.unsqueeze(0)).square().mean(Kind::Float) * 2.0;
        let grad = self.critics.params.grad_of(&critic_loss);
        self.critic_opt.step(&mut self.critics.params, &grad);
        if let Some(bn) = self.bn.as_mut() {
            bn.updates += 1;
        }
        self.last.critic_loss = critic_loss.double_value(&[]);

        if self.updates.is_multiple_of(self.policy_delay) {
            self.update_actor(&obs, alpha);
        }
        if let Some(target) = self.critics.target.as_mut() {
            // Polyak averaging, t <- t + tau (s - t), in place over the whole network.
            target.lerp_from(&self.critics.params, self.cfg.tau);
        }
        self.updates += 1;
        self.last.alpha = self.alpha();
        self.last
    }

    /// The actor (maximise min Q - alpha log pi on fresh reparameterised actions) and the
    /// temperature (move the policy's entropy toward the target).
    fn update_actor(&mut self, obs: &Tensor, alpha: f64) {
        let (pi_action, log_prob) = self.actor.sample(obs);
        let pi_input = Tensor::cat(&[obs, &pi_action], 1);
        let norm = self
            .bn
            .as_ref()
            .map(|bn| (&mut self.critics.renorm[..], NormMode::Eval, bn));
        let q_pi = Critics::forward(&self.critics.params, &pi_input, norm).amin(0, false);
        let actor_loss = (&log_prob * alpha - q_pi).mean(Kind::Float);
        let grad = self.actor.params.grad_of(&actor_loss);
        self.actor_opt.step(&mut self.actor.params, &grad);
        if let Some(average) = self.actor.average.as_mut() {
            average.lerp_from(&self.actor.params, self.cfg.policy_average);
        }

        // alpha_loss = -mean(exp(log_alpha) (log pi + target)); its gradient in log_alpha is
        // the same expression, so plain f64 does it.
        let mean_log_prob = log_prob.detach().mean(Kind::Float).double_value(&[]);
        let alpha_loss = -alpha * (mean_log_prob + self.target_entropy);
        self.log_alpha = self.alpha_opt.step(self.log_alpha, alpha_loss);
        self.last.actor_loss = actor_loss.double_value(&[]);
        self.last.alpha_loss = alpha_loss;
        self.last.entropy = -mean_log_prob;
    }

    /// The actor's parameters for the pure-Rust forward pass.
    pub fn policy_weights(&self) -> Result<PolicyWeights> {
        let p = self.actor.exported();
        // Stored [inputs, outputs]; DenseLayer is row-major [outputs][inputs], as PyTorch.
        let layer = |w: Tensor, b: Tensor| -> Result<DenseLayer> {
            let size = w.size();
            Ok(DenseLayer {
                inputs: size[0] as usize,
                outputs: size[1] as usize,
                weight: Vec::<f32>::try_from(w.tr().contiguous().reshape([-1]))?,
                bias: Vec::<f32>::try_from(b.contiguous())?,
            })
        };
        let head = |from: i64| {
            layer(
                p.get("head.w").narrow(1, from, A),
                p.get("head.b").narrow(0, from, A),
            )
        };
        let [lo, hi] = self.cfg.log_std_bounds;
        tch::no_grad(|| {
            Ok(PolicyWeights {
                version: self.updates,
                fc1: layer(p.get("fc1.w").detach(), p.get("fc1.b").detach())?,
                fc2: layer(p.get("fc2.w").detach(), p.get("fc2.b").detach())?,
                mean: head(0)?,
                log_std: head(A)?,
                log_std_bounds: [lo as f32, hi as f32],
            })
        })
    }

    /// Mean and log-std of the actor for a batch of observations `[n][OBS_DIM]`, through
    /// libtorch (to check the pure-Rust forward pass against).
    pub fn actor_distribution(&self, obs: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n = (obs.len() / OBS_DIM) as i64;
        let x = Tensor::from_slice(obs)
            .view([n, OBS_DIM as i64])
            .to_device(self.device);
        let (mean, log_std) =
            tch::no_grad(|| self.actor.distribution_of(self.actor.exported(), &x));
        (
            Vec::<f32>::try_from(mean.contiguous().reshape([-1])).expect("float tensor"),
            Vec::<f32>::try_from(log_std.reshape([-1])).expect("float tensor"),
        )
    }

    /// Saves every network, the temperature and the optimisers' moments as safetensors files
    /// in `dir` (readable from Python with `safetensors.torch.load_file`): `actor`, `critic`
    /// (with CrossQ's running statistics), `critic_target` (SAC only), `actor_average` (with
    /// `sac.policy_average`), `log_alpha`, and `NAME.adam` for each.
    pub fn save(&self, dir: &Path) -> Result<()> {
        self.actor
            .params
            .save(&dir.join("actor.safetensors"), &[])?;
        self.actor_opt
            .save(&self.actor.params, &dir.join("actor.adam.safetensors"))?;
        self.critics
            .params
            .save(&dir.join("critic.safetensors"), &self.renorm_named())?;
        self.critic_opt
            .save(&self.critics.params, &dir.join("critic.adam.safetensors"))?;
        if let Some(target) = &self.critics.target {
            target.save(&dir.join("critic_target.safetensors"), &[])?;
        }
        if let Some(average) = &self.actor.average {
            average.save(&dir.join("actor_average.safetensors"), &[])?;
        }
        // f64, so a resumed temperature is bit for bit the one saved.
        let scalar = |x: f64| Tensor::from_slice(&[x]);
        let a = &self.alpha_opt;
        Tensor::write_safetensors(
            &[("log_alpha", scalar(self.log_alpha))],
            dir.join("log_alpha.safetensors"),
        )?;
        Tensor::write_safetensors(
            &[
                ("steps", Tensor::from_slice(&[a.steps])),
                ("log_alpha.m", scalar(a.m)),
                ("log_alpha.v", scalar(a.v)),
            ],
            dir.join("log_alpha.adam.safetensors"),
        )?;
        Ok(())
    }

    fn renorm_named(&self) -> Vec<(String, Tensor)> {
        let mut named = Vec::new();
        for (i, r) in self.critics.renorm.iter().enumerate() {
            named.push((format!("bn{i}.running_mean"), r.mean.shallow_clone()));
            named.push((format!("bn{i}.running_var"), r.var.shallow_clone()));
        }
        if let Some(bn) = &self.bn {
            named.push((
                "bn.updates".into(),
                Tensor::from_slice(&[bn.updates as i64]),
            ));
        }
        named
    }

    /// Load what [`Self::save`] wrote, for a learner that has taken `updates` updates.
    pub fn load(&mut self, dir: &Path, updates: u64) -> Result<()> {
        let actor_path = dir.join("actor.safetensors");
        let actor = read_named(&actor_path)?;
        if actor.contains_key("fc1.weight") {
            return Err(Error::Checkpoint(format!(
                "{}: written by armprior before the batched critics (separate layers named \
                 fc1.weight ...); resume it with that version, or start the run afresh",
                dir.display()
            )));
        }
        let critic_path = dir.join("critic.safetensors");
        let critic = read_named(&critic_path)?;
        let target = match &self.critics.target {
            Some(_) => {
                let path = dir.join("critic_target.safetensors");
                Some((read_named(&path)?, path))
            }
            None => None,
        };
        let get = |map: &std::collections::HashMap<String, Tensor>, path: &Path, name: &str| {
            map.get(name).map(|t| t.shallow_clone()).ok_or_else(|| {
                Error::Checkpoint(format!(
                    "{}: no {name} (a checkpoint of another sac.variant?)",
                    path.display()
                ))
            })
        };
        let alpha_path = dir.join("log_alpha.safetensors");
        let alpha = read_named(&alpha_path)?;
        let log_alpha = get(&alpha, &alpha_path, "log_alpha")?.double_value(&[0]);
        let adam_path = dir.join("log_alpha.adam.safetensors");
        let adam = read_named(&adam_path)?;
        let alpha_state = (
            get(&adam, &adam_path, "steps")?.int64_value(&[0]),
            get(&adam, &adam_path, "log_alpha.m")?.double_value(&[0]),
            get(&adam, &adam_path, "log_alpha.v")?.double_value(&[0]),
        );
        let mut renorm = Vec::new();
        for (i, r) in self.critics.renorm.iter().enumerate() {
            let mean = get(&critic, &critic_path, &format!("bn{i}.running_mean"))?;
            let var = get(&critic, &critic_path, &format!("bn{i}.running_var"))?;
            if mean.size() != r.mean.size() || var.size() != r.var.size() {
                return Err(Error::Checkpoint(format!(
                    "{}: bn{i} statistics are {:?}, expected {:?}",
                    critic_path.display(),
                    mean.size(),
                    r.mean.size()
                )));
            }
            renorm.push(Renorm {
                mean: mean.to_device(self.device).copy(),
                var: var.to_device(self.device).copy(),
            });
        }
        let bn_updates = match self.bn {
            Some(_) => Some(get(&critic, &critic_path, "bn.updates")?.int64_value(&[0]) as u64),
            None => None,
        };

        let average = match &self.actor.average {
            Some(_) => {
                let path = dir.join("actor_average.safetensors");
                Some((read_named(&path)?, path))
            }
            None => None,
        };
        self.actor.params.load(&actor, &actor_path)?;
        if let (Some(params), Some((saved, path))) = (self.actor.average.as_mut(), average) {
            params.load(&saved, &path)?;
        }
        self.critics.params.load(&critic, &critic_path)?;
        if let (Some(params), Some((saved, path))) = (self.critics.target.as_mut(), target) {
            params.load(&saved, &path)?;
        }
        self.actor_opt
            .load(&self.actor.params, &dir.join("actor.adam.safetensors"))?;
        self.critic_opt
            .load(&self.critics.params, &dir.join("critic.adam.safetensors"))?;
        self.critics.renorm = renorm;
        if let (Some(bn), Some(u)) = (self.bn.as_mut(), bn_updates) {
            bn.updates = u;
        }
        self.log_alpha = log_alpha;
        (self.alpha_opt.steps, self.alpha_opt.m, self.alpha_opt.v) = alpha_state;
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::sync::Mutex;

    /// libtorch's random generator is global to the process and tests run on parallel
    /// threads; each test here holds this lock, so a seeded test gets its own draws.
    static TORCH_RNG: Mutex<()> = Mutex::new(());

    fn lock() -> std::sync::MutexGuard<'static, ()> {
        TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A batch of `n` random transitions, every one terminal when `terminal`.
    fn batch(n: usize, terminal: bool, seed: u64) -> Batch {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut uniform =
            |len: usize| -> Vec<f32> { (0..len).map(|_| rng.random_range(-1.0..1.0)).collect() };
        Batch {
            size: n,
            obs: uniform(n * OBS_DIM),
            actions: uniform(n * ACTION_DIM),
            rewards: uniform(n).iter().map(|r| r * 0.05).collect(),
            next_obs: uniform(n * OBS_DIM),
            discount: vec![if terminal { 0.0 } else { 0.98 }; n],
        }
    }

    fn values(t: &Tensor) -> Vec<f64> {
        Vec::<f32>::try_from(t.detach().contiguous().reshape([-1]))
            .unwrap()
            .into_iter()
            .map(f64::from)
            .collect()
    }

    /// Critic `c` of the batched network on one input row, in plain f64: the reference the
    /// batched `baddbmm` pass is checked against.
    fn q_by_hand(p: &FlatParams, c: usize, x: &[f64], hidden: usize) -> f64 {
        let layer = |name: &str, x: &[f64], outputs: usize, relu: bool| -> Vec<f64> {
            let w = values(&p.get(&format!("{name}.w")).get(c as i64));
            let b = values(&p.get(&format!("{name}.b")).get(c as i64));
            (0..outputs)
                .map(|o| {
                    let y = b[o]
                        + x.iter()
                            .enumerate()
                            .map(|(i, v)| v * w[i * outputs + o])
                            .sum::<f64>();
                    if relu {
                        y.max(0.0)
                    } else {
                        y
                    }
                })
                .collect()
        };
        let h = layer("fc1", x, hidden, true);
        let h = layer("fc2", &h, hidden, true);
        layer("out", &h, 1, false)[0]
    }

    #[test]
    fn batched_critics_give_the_loss_of_two_separate_critics() {
        let _rng = lock();
        // On a terminal batch the target is the reward, so the first update's critic loss is
        // sum over critics of mean (Q_c(s, a) - r)^2 with the initial parameters.
        let cfg = SacConfig {
            variant: SacVariant::Sac,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(&cfg, 4, tch::Device::Cpu).unwrap();
        let b = batch(16, true, 1);
        let mut want = 0.0;
        for c in 0..2 {
            for k in 0..b.size {
                let x: Vec<f64> = b.obs[k * OBS_DIM..(k + 1) * OBS_DIM]
                    .iter()
                    .chain(&b.actions[k * ACTION_DIM..(k + 1) * ACTION_DIM])
                    .map(|&v| f64::from(v))
                    .collect();
                let q = q_by_hand(&sac.critics.params, c, &x, cfg.hidden);
                want += (q - f64::from(b.rewards[k])).powi(2) / b.size as f64;
            }
        }
        let got = sac.update(&b).critic_loss;
        assert!(
            (got - want).abs() < 1e-5 * want.max(1e-3),
            "{got} against {want}"
        );
    }

    #[test]
    fn targets_follow_the_critics_by_polyak_averaging() {
        let _rng = lock();
        let cfg = SacConfig {
            variant: SacVariant::Sac,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(&cfg, 5, tch::Device::Cpu).unwrap();
        let before = values(sac.critics.target.as_ref().unwrap().flat());
        assert_eq!(before, values(sac.critics.params.flat()));
        sac.update(&batch(32, false, 2));
        let critic = values(sac.critics.params.flat());
        let target = values(sac.critics.target.as_ref().unwrap().flat());
        for i in (0..critic.len()).step_by(97) {
            let want = before[i] + cfg.tau * (critic[i] - before[i]);
            assert!((target[i] - want).abs() < 1e-6, "element {i}");
        }
    }

    #[test]
    fn the_exported_policy_is_the_polyak_average_of_the_actor() {
        let _rng = lock();
        let cfg = SacConfig {
            policy_average: 0.1,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(&cfg, 11, tch::Device::Cpu).unwrap();
        let before = sac.policy_weights().unwrap();
        sac.update(&batch(32, false, 6));
        let after = sac.policy_weights().unwrap();
        // fc1.w is stored [inputs, outputs] and exported [outputs][inputs].
        let actor = values(&sac.actor.params.get("fc1.w").tr().contiguous());
        for i in (0..actor.len()).step_by(37) {
            let want = f64::from(before.fc1.weight[i])
                + 0.1 * (actor[i] - f64::from(before.fc1.weight[i]));
            assert!(
                (f64::from(after.fc1.weight[i]) - want).abs() < 1e-6,
                "element {i}"
            );
        }
    }

    #[test]
    fn crossq_updates_the_actor_every_policy_delay_steps_and_has_no_targets() {
        let _rng = lock();
        let mut cfg = SacConfig {
            variant: SacVariant::Crossq,
            ..SacConfig::default()
        };
        cfg.crossq.policy_delay = 3;
        let mut sac = Sac::new(&cfg, 6, tch::Device::Cpu).unwrap();
        assert!(sac.critics.target.is_none());
        let b = batch(32, false, 3);
        let mut changed = Vec::new();
        for _ in 0..7 {
            let before = values(sac.actor.params.flat());
            sac.update(&b);
            changed.push(before != values(sac.actor.params.flat()));
        }
        // Updates 0, 3 and 6 step the actor.
        assert_eq!(changed, [true, false, false, true, false, false, true]);
    }

    #[test]
    fn crossq_running_means_follow_the_joint_batch() {
        let _rng = lock();
        // The first normalisation sees [obs, a] of the batch and [next_obs, a'] stacked, so its
        // running mean of an observation feature after k updates from 0 at momentum m is
        // (1 - (1 - m)^k) times that feature's mean over obs and next_obs together.
        let cfg = SacConfig {
            variant: SacVariant::Crossq,
            ..SacConfig::default()
        };
        let mut sac = Sac::new(&cfg, 7, tch::Device::Cpu).unwrap();
        let b = batch(64, false, 4);
        let k = 5;
        for _ in 0..k {
            sac.update(&b);
        }
        let running = values(&sac.critics.renorm[0].mean);
        let inputs = OBS_DIM + ACTION_DIM;
        let factor = 1.0 - (1.0 - cfg.crossq.momentum).powi(k);
        for f in [0, 7, OBS_DIM - 1] {
            let mean = (0..b.size)
                .map(|r| f64::from(b.obs[r * OBS_DIM + f] + b.next_obs[r * OBS_DIM + f]))
                .sum::<f64>()
                / (2 * b.size) as f64;
            for c in 0..2 {
                let got = running[c * inputs + f];
                assert!(
                    (got - factor * mean).abs() < 1e-5,
                    "feature {f}: {got} against {}",
                    factor * mean
                );
            }
        }
    }

    #[test]
    fn a_checkpoint_from_before_the_flat_networks_is_refused_saying_so() {
        let _rng = lock();
        let dir = tempfile::tempdir().unwrap();
        // The VarStore layout an earlier armprior wrote: `fc1.weight` as [out, in].
        let w = Tensor::zeros([128, OBS_DIM as i64], (Kind::Float, tch::Device::Cpu));
        Tensor::write_safetensors(&[("fc1.weight", &w)], dir.path().join("actor.safetensors"))
            .unwrap();
        let mut sac = Sac::new(&SacConfig::default(), 12, tch::Device::Cpu).unwrap();
        let before = values(sac.actor.params.flat());
        let err = sac.load(dir.path(), 10).unwrap_err().to_string();
        assert!(err.contains("before the batched critics"), "{err}");
        assert_eq!(
            values(sac.actor.params.flat()),
            before,
            "nothing was loaded"
        );
        assert_eq!(sac.updates(), 0);
    }

    #[test]
    fn a_checkpoint_of_each_variant_restores_it_whole() {
        let _rng = lock();
        for variant in [SacVariant::Sac, SacVariant::Crossq] {
            let cfg = SacConfig {
                variant,
                ..SacConfig::default()
            };
            let mut sac = Sac::new(&cfg, 8, tch::Device::Cpu).unwrap();
            let b = batch(32, false, 5);
            for _ in 0..4 {
                sac.update(&b);
            }
            let dir = tempfile::tempdir().unwrap();
            sac.save(dir.path()).unwrap();
            let mut restored = Sac::new(&cfg, 9, tch::Device::Cpu).unwrap();
            restored.load(dir.path(), sac.updates()).unwrap();
            // The same next update from the same random draws.
            tch::manual_seed(10);
            let a = sac.update(&b);
            tch::manual_seed(10);
            let r = restored.update(&b);
            // (The actor's statistics are those of the latest actor update, which the restored
            // learner has not taken yet under crossq's policy delay.)
            assert_eq!(
                (a.critic_loss, a.alpha),
                (r.critic_loss, r.alpha),
                "{variant}"
            );
            assert_eq!(
                values(sac.critics.params.flat()),
                values(restored.critics.params.flat())
            );
            assert_eq!(
                values(sac.actor.params.flat()),
                values(restored.actor.params.flat())
            );
        }
    }
}
