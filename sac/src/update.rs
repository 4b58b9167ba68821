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
//! live in one flat buffer (`crate::flat`); the forward passes keep what their backward needs
//! and the gradients are written by hand, straight into a flat gradient buffer
//! (`Critics::backward`, `Actor::backward`, `Normalised::backward`), with no autograd graph;
//! Adam, Polyak averaging and the temperature cost a few ops. Why by hand: at these sizes
//! building and walking libtorch's graph cost as much as a third of the critic's pass
//! (docs/design.md, "The SAC update's speed"). A unit test holds every parameter's gradient
//! to autograd's on the same forward pass, for both variants.

use std::path::Path;

use armprior_common::config::{SacConfig, SacVariant};
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::{DenseLayer, PolicyWeights};
use tch::{Kind, Tensor};

use armprior_learner::checkpoint::read_named;

use crate::flat::{AdamConfig, FlatAdam, FlatGrad, FlatParams, Init, ParamSpec, ScalarAdam};
use crate::replay::Batch;
use crate::{Error, Result};

const LOG_2PI: f64 = 1.837_877_066_409_345_5;
/// Keeps log(1 - tanh(u)^2) finite where the tanh saturates.
const SQUASH_EPS: f64 = 1e-6;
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

/// A reparameterised sample of the actor and what its backward needs.
struct ActorSample {
    h1: Tensor,
    h2: Tensor,
    /// tanh of the head's raw log-std outputs.
    t: Tensor,
    std: Tensor,
    eps: Tensor,
    /// a = tanh(mean + std eps), `[n, A]`.
    action: Tensor,
    /// log pi(a|s), summed over the action's dimensions, `[n, 1]`.
    log_prob: Tensor,
}

impl Actor {
    /// The parameters actors and evaluators get: the average if there is one.
    fn exported(&self) -> &FlatParams {
        self.average.as_ref().unwrap_or(&self.params)
    }

    /// The two hidden layers of `p` on `obs` and the head's outputs (mean, then raw log-std).
    fn layers(p: &FlatParams, obs: &Tensor) -> (Tensor, Tensor, Tensor) {
        let h1 = p.get("fc1.b").addmm(obs, p.get("fc1.w")).relu();
        let h2 = p.get("fc2.b").addmm(&h1, p.get("fc2.w")).relu();
        let out = p.get("head.b").addmm(&h2, p.get("head.w"));
        (h1, h2, out)
    }

    /// (k, c) of log_std = tanh(raw) k + c, which squashes log_std smoothly into [lo, hi] (as
    /// CleanRL does): lo + (hi - lo)(tanh(raw) + 1)/2, so k = (hi - lo)/2 and c = lo + k.
    fn log_std_squash(&self) -> (f64, f64) {
        let [lo, hi] = self.bounds;
        let k = 0.5 * (hi - lo);
        (k, lo + k)
    }

    /// Mean and log standard deviation of the pre-tanh Gaussian of the parameters `p`.
    fn distribution_of(&self, p: &FlatParams, obs: &Tensor) -> (Tensor, Tensor) {
        let (_, _, out) = Self::layers(p, obs);
        let (k, c) = self.log_std_squash();
        (out.narrow(1, 0, A), out.narrow(1, A, A).tanh() * k + c)
    }

    /// A reparameterised sample a = tanh(u), u = mean + std eps, and its log-probability
    /// (summed over dims), including the tanh change of variables log(1 - tanh(u)^2).
    fn sample(&self, obs: &Tensor) -> ActorSample {
        let (h1, h2, out) = Self::layers(&self.params, obs);
        let (k, c) = self.log_std_squash();
        let mean = out.narrow(1, 0, A);
        let t = out.narrow(1, A, A).tanh();
        let log_std = &t * k + c;
        let std = log_std.exp();
        let eps = mean.randn_like();
        let action = mean.addcmul(&std, &eps).tanh();
        let squash = (-action.square() + (1.0 + SQUASH_EPS)).log();
        let log_prob = (eps.square() * -0.5 - log_std - squash).sum_dim_intlist(
            [1i64].as_slice(),
            true,
            Kind::Float,
        ) - (0.5 * LOG_2PI * A as f64);
        ActorSample {
            h1,
            h2,
            t,
            std,
            eps,
            action,
            log_prob,
        }
    }

    /// Writes into `grad` the gradient of the actor's loss, mean(alpha log pi - min Q) over
    /// the n rows of `obs`, given the sample it was computed from and `g_action`, the loss's
    /// gradient in the action through the critics (`[n, A]`). With w = alpha / n:
    ///
    /// - dL/da = g_action + w 2a / (1 - a^2 + 1e-6)     (log pi's -log(1 - a^2 + 1e-6))
    /// - dL/du = dL/da (1 - a^2), and dL/dmean = dL/du  (a = tanh(u), u = mean + std eps)
    /// - dL/dlog_std = dL/du std eps - w                (and log pi's -log_std)
    /// - dL/draw = dL/dlog_std k (1 - tanh(raw)^2)      (log_std = tanh(raw) k + c)
    ///
    /// then back through the head and the two ReLU layers.
    fn backward(
        &self,
        obs: &Tensor,
        s: &ActorSample,
        g_action: &Tensor,
        alpha: f64,
        grad: &FlatGrad,
    ) {
        let p = &self.params;
        let w = alpha / obs.size()[0] as f64;
        let (k, _) = self.log_std_squash();
        let a = &s.action;
        let one_minus_a2 = -a.square() + 1.0;
        let g_a = g_action + a * (2.0 * w) / (&one_minus_a2 + SQUASH_EPS);
        let g_u = g_a * one_minus_a2;
        let g_log_std = &g_u * &s.std * &s.eps - w;
        let g_raw = g_log_std * (-s.t.square() + 1.0) * k;
        let g_out = Tensor::cat(&[&g_u, &g_raw], 1);
        let rows = [0i64];
        let _ = s.h2.tr().mm_out(grad.get("head.w"), &g_out);
        let _ = g_out.sum_intlist_out(grad.get("head.b"), rows.as_slice(), false, Kind::Float);
        let g2 =
            s.h2.threshold_backward(&g_out.mm(&p.get("head.w").tr()), 0.0);
        let _ = s.h1.tr().mm_out(grad.get("fc2.w"), &g2);
        let _ = g2.sum_intlist_out(grad.get("fc2.b"), rows.as_slice(), false, Kind::Float);
        let g1 = s.h1.threshold_backward(&g2.mm(&p.get("fc2.w").tr()), 0.0);
        let _ = obs.tr().mm_out(grad.get("fc1.w"), &g1);
        let _ = g1.sum_intlist_out(grad.get("fc1.b"), rows.as_slice(), false, Kind::Float);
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

/// The critics' layers, in order; each but the last is followed by a ReLU.
const CRITIC_LAYERS: [&str; 3] = ["fc1", "fc2", "out"];

/// How a critic layer's input was normalised, as its backward needs it.
enum Normalised {
    /// Not at all (the paper's SAC).
    None,
    /// By the running statistics (CrossQ's actor update): h = x k + c.
    Affine { k: Tensor },
    /// By the batch's statistics (CrossQ's critic update): h = (x - mean) k + c with
    /// k = inv_std r scale and c = d scale + shift, where r and d are renormalisation's
    /// constants (absent, i.e. 1 and 0, before `crossq.warmup_updates`).
    Batch {
        centred: Tensor,
        inv_std: Tensor,
        k: Tensor,
        r: Option<Tensor>,
        d: Option<Tensor>,
    },
}

impl Normalised {
    /// From `g_h`, the gradient in the normalised input, the gradient in the raw input when
    /// `want_input`; with `params` (gradient buffer, layer index), a batch normalisation also
    /// writes its scale's and shift's gradients.
    fn backward(
        &self,
        g_h: Tensor,
        params: Option<(&FlatGrad, usize)>,
        want_input: bool,
    ) -> Option<Tensor> {
        match self {
            Normalised::None => want_input.then_some(g_h),
            Normalised::Affine { k } => want_input.then(|| g_h * k),
            Normalised::Batch {
                centred,
                inv_std,
                k,
                r,
                d,
            } => {
                let rows = |t: &Tensor| t.sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
                let g_sum = rows(&g_h);
                let g_centred = rows(&(&g_h * centred));
                if let Some((grad, i)) = params {
                    // h = (x - mean) inv_std r scale + d scale + shift.
                    let g_scale = &g_centred * inv_std;
                    let g_scale = match r {
                        Some(r) => g_scale * r,
                        None => g_scale,
                    };
                    let g_scale = match d {
                        Some(d) => g_scale + &g_sum * d,
                        None => g_scale,
                    };
                    // (copy_ takes &mut; a shallow clone is the same view.)
                    grad.get(&format!("bn{i}.scale"))
                        .shallow_clone()
                        .copy_(&g_scale);
                    grad.get(&format!("bn{i}.shift"))
                        .shallow_clone()
                        .copy_(&g_sum);
                }
                if !want_input {
                    return None;
                }
                // Batch normalisation's backward over the batch's N rows (their mean and
                // biased variance): dx = k (g - mean(g) - xhat mean(g xhat)), with
                // xhat = (x - mean) inv_std, written as g k + a + (x - mean) b for the
                // small [2, 1, f] factors a and b, so the big tensor sees two passes.
                let n = centred.size()[1] as f64;
                let a = k * &g_sum * (-1.0 / n);
                let b = k * inv_std.square() * &g_centred * (-1.0 / n);
                Some(a.addcmul(&g_h, k).addcmul_(centred, &b))
            }
        }
    }
}

/// One critic layer's input, as a pass saw it.
struct LayerInput {
    /// What came in: the previous layer's ReLU output, or the expanded [obs, a].
    raw: Tensor,
    /// What the layer's matmul read: `raw` normalised, or `raw` itself.
    h: Tensor,
    norm: Normalised,
}

/// A pass of both critics: Q `[2, N, 1]` and what its backward needs.
struct CriticPass {
    layers: Vec<LayerInput>,
    q: Tensor,
}

/// The twin critics, batched, and what the variant adds: target copies (`sac`) or running
/// statistics (`crossq`).
struct Critics {
    params: FlatParams,
    target: Option<FlatParams>,
    renorm: Vec<Renorm>,
}

impl Critics {
    /// Both critics on inputs `x = [obs, action]` of `[N, OBS + A]`.
    fn forward(
        p: &FlatParams,
        x: &Tensor,
        mut norm: Option<(&mut [Renorm], NormMode, &Bn)>,
    ) -> CriticPass {
        let n = x.size()[0];
        let mut raw = x.unsqueeze(0).expand([2, n, CRITIC_IN], false);
        let mut layers = Vec::with_capacity(CRITIC_LAYERS.len());
        for (i, layer) in CRITIC_LAYERS.into_iter().enumerate() {
            let (h, normalised) = match norm.as_mut() {
                Some((stats, mode, bn)) => {
                    let scale = p.get(&format!("bn{i}.scale"));
                    let shift = p.get(&format!("bn{i}.shift"));
                    bn.apply(&raw, &mut stats[i], *mode, scale, shift)
                }
                None => (raw.shallow_clone(), Normalised::None),
            };
            let out =
                p.get(&format!("{layer}.b"))
                    .baddbmm(&h, p.get(&format!("{layer}.w")), 1.0, 1.0);
            layers.push(LayerInput {
                raw,
                h,
                norm: normalised,
            });
            raw = if layer == "out" { out } else { out.relu() };
        }
        CriticPass { layers, q: raw }
    }

    /// The backward of `pass`, given `dq`, the loss's gradient in `pass.q`: every parameter's
    /// gradient into `grad` when given (a pass that normalised by the batch or not at all),
    /// and with `input` the gradient in x, summed over both critics (`[N, OBS + A]`).
    fn backward(
        p: &FlatParams,
        pass: &CriticPass,
        dq: Tensor,
        grad: Option<&FlatGrad>,
        input: bool,
    ) -> Option<Tensor> {
        let rows = [1i64];
        let mut g = dq;
        for (i, layer) in CRITIC_LAYERS.into_iter().enumerate().rev() {
            let li = &pass.layers[i];
            debug_assert!(
                grad.is_none() || !matches!(li.norm, Normalised::Affine { .. }),
                "the running statistics' pass is not the critics' to train on"
            );
            if let Some(grad) = grad {
                let _ =
                    li.h.transpose(1, 2)
                        .bmm_out(grad.get(&format!("{layer}.w")), &g);
                let _ = g.sum_intlist_out(
                    grad.get(&format!("{layer}.b")),
                    rows.as_slice(),
                    true,
                    Kind::Float,
                );
            }
            let want_input = i > 0 || input;
            let norm_params = grad
                .filter(|_| matches!(li.norm, Normalised::Batch { .. }))
                .map(|grad| (grad, i));
            if !want_input && norm_params.is_none() {
                return None;
            }
            let g_h = g.bmm(&p.get(&format!("{layer}.w")).transpose(1, 2));
            let g_raw = li.norm.backward(g_h, norm_params, want_input)?;
            if i == 0 {
                return Some(g_raw.sum_dim_intlist([0i64].as_slice(), false, Kind::Float));
            }
            g = li.raw.threshold_backward(&g_raw, 0.0);
        }
        None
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
    /// `scale * normalise(x) + shift`, normalised over the batch dimension of `[2, n, f]`,
    /// and what its backward needs. Written as `(x - mean) k + c` with the small `[2, 1, f]`
    /// factors folded first, so the big tensor sees two passes; mean and variance are plain
    /// reductions (libtorch's Welford `var_mean` along a strided dimension took a fifth of
    /// the update).
    fn apply(
        &self,
        x: &Tensor,
        stats: &mut Renorm,
        mode: NormMode,
        scale: &Tensor,
        shift: &Tensor,
    ) -> (Tensor, Normalised) {
        if mode == NormMode::Eval {
            let k = scale * (&stats.var + self.eps).rsqrt();
            let h = (shift - &stats.mean * &k).addcmul(x, &k);
            return (h, Normalised::Affine { k });
        }
        let mean = x.mean_dim([1i64].as_slice(), true, Kind::Float);
        let centred = x - &mean;
        let var = centred
            .square()
            .mean_dim([1i64].as_slice(), true, Kind::Float);
        let inv_std = (&var + self.eps).rsqrt();
        let (k, c, r, d) = if self.updates >= self.warmup {
            // Renormalise toward the running statistics; r and d carry no gradient.
            let (r, d) = tch::no_grad(|| {
                let running_std = (&stats.var + self.eps).sqrt();
                let std = inv_std.detach().reciprocal();
                let r = (std / &running_std).clamp(1.0 / self.r_max, self.r_max);
                let d =
                    ((mean.detach() - &stats.mean) / running_std).clamp(-self.d_max, self.d_max);
                (r, d)
            });
            (&inv_std * &r * scale, &d * scale + shift, Some(r), Some(d))
        } else {
            (&inv_std * scale, shift.shallow_clone(), None, None)
        };
        // Running statistics with the unbiased variance, as torch's batch norm keeps them.
        tch::no_grad(|| {
            let n = x.size()[1] as f64;
            let _ = stats.mean.lerp_(&mean.detach(), self.momentum);
            let unbiased = var.detach() * (n / (n - 1.0).max(1.0));
            let _ = stats.var.lerp_(&unbiased, self.momentum);
        });
        let h = c.addcmul(&centred, &k);
        let normalised = Normalised::Batch {
            centred,
            inv_std,
            k,
            r,
            d,
        };
        (h, normalised)
    }
}

/// A batch on the learner's device.
struct BatchTensors {
    obs: Tensor,
    actions: Tensor,
    rewards: Tensor,
    next_obs: Tensor,
    discount: Tensor,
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
    /// Where the hand-written backward passes write each network's gradient.
    actor_grad: FlatGrad,
    critic_grad: FlatGrad,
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
            actor_grad: actor.params.grad_buffer(),
            critic_grad: params.grad_buffer(),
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

    /// One update on `batch`. Every gradient is written by hand (`Critics::backward`,
    /// `Actor::backward`; a unit test holds each to autograd's): at these sizes libtorch's
    /// autograd graph cost as much as a third of the update (docs/design.md).
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        tch::no_grad(|| {
            let t = self.tensors(batch);
            let alpha = self.alpha();
            let (critic_loss, pass, dq) = self.critic_loss(&t, alpha);
            Critics::backward(
                &self.critics.params,
                &pass,
                dq,
                Some(&self.critic_grad),
                false,
            );
            drop(pass);
            self.critic_opt
                .step(&mut self.critics.params, self.critic_grad.flat());
            if let Some(bn) = self.bn.as_mut() {
                bn.updates += 1;
            }
            self.last.critic_loss = critic_loss.double_value(&[]);

            if self.updates.is_multiple_of(self.policy_delay) {
                self.update_actor(&t.obs, alpha);
            }
            if let Some(target) = self.critics.target.as_mut() {
                // Polyak averaging, t <- t + tau (s - t), in place over the whole network.
                target.lerp_from(&self.critics.params, self.cfg.tau);
            }
        });
        self.updates += 1;
        self.last.alpha = self.alpha();
        self.last
    }

    /// The batch as tensors on the learner's device, rewards scaled.
    fn tensors(&self, batch: &Batch) -> BatchTensors {
        let n = batch.size as i64;
        let device = self.device;
        let put =
            |data: &[f32], width: i64| Tensor::from_slice(data).view([n, width]).to_device(device);
        BatchTensors {
            obs: put(&batch.obs, OBS_DIM as i64),
            actions: put(&batch.actions, A),
            rewards: put(&batch.rewards, 1) * self.cfg.reward_scale,
            next_obs: put(&batch.next_obs, OBS_DIM as i64),
            // gamma^k, or 0 where the episode ended within the k steps of the target (success,
            // and the time limit unless sac.bootstrap_truncated): the replay works it out.
            discount: put(&batch.discount, 1),
        }
    }

    /// The critics' loss on a batch (the soft Bellman error of both), the pass it came from,
    /// and the loss's gradient in the pass's Q for the backward.
    fn critic_loss(&mut self, t: &BatchTensors, alpha: f64) -> (Tensor, CriticPass, Tensor) {
        let n = t.obs.size()[0];
        let next = tch::no_grad(|| self.actor.sample(&t.next_obs));
        let input = Tensor::cat(&[&t.obs, &t.actions], 1);
        let (pass, q, next_q) = match &self.critics.target {
            // The paper's SAC: the soft Bellman target from the target critics.
            Some(target_params) => {
                let next_q = tch::no_grad(|| {
                    let next_input = Tensor::cat(&[&t.next_obs, &next.action], 1);
                    Critics::forward(target_params, &next_input, None)
                        .q
                        .amin(0, false)
                });
                let pass = Critics::forward(&self.critics.params, &input, None);
                let q = pass.q.shallow_clone();
                (pass, q, next_q)
            }
            // CrossQ: current and next state-actions in one pass through the online critics,
            // the next half detached.
            None => {
                let next_input = Tensor::cat(&[&t.next_obs, &next.action], 1);
                let joint = Tensor::cat(&[&input, &next_input], 0);
                let bn = self.bn.as_ref().expect("crossq has its normalisation");
                let pass = Critics::forward(
                    &self.critics.params,
                    &joint,
                    Some((&mut self.critics.renorm, NormMode::Train, bn)),
                );
                let next_q = pass.q.narrow(1, n, n).detach().amin(0, false);
                let q = pass.q.narrow(1, 0, n);
                (pass, q, next_q)
            }
        };
        let target = &t.rewards + &t.discount * (next_q - next.log_prob * alpha);
        let diff = q - target.unsqueeze(0);
        // mean over both critics = half the sum of each critic's mean.
        let loss = diff.square().mean(Kind::Float) * 2.0;
        // Its gradient in Q is 2 diff / n; zero in the (detached) next half of CrossQ's pass.
        let g = diff * (2.0 / n as f64);
        let dq = if pass.q.size()[1] > n {
            Tensor::cat(&[&g, &g.zeros_like()], 1)
        } else {
            g
        };
        (loss, pass, dq)
    }

    /// The actor's loss, mean(alpha log pi - min Q) on fresh reparameterised actions, the
    /// sample and the critics' pass it came from, and the loss's gradient in that pass's Q.
    fn actor_loss(
        &mut self,
        obs: &Tensor,
        alpha: f64,
    ) -> (Tensor, ActorSample, CriticPass, Tensor) {
        let n = obs.size()[0] as f64;
        let sample = self.actor.sample(obs);
        let pi_input = Tensor::cat(&[obs, &sample.action], 1);
        let norm = self
            .bn
            .as_ref()
            .map(|bn| (&mut self.critics.renorm[..], NormMode::Eval, bn));
        let pass = Critics::forward(&self.critics.params, &pi_input, norm);
        let q_min = pass.q.amin(0, true);
        let loss = (&sample.log_prob * alpha - q_min.squeeze_dim(0)).mean(Kind::Float);
        // -1/n on each row's smaller critic; ties split evenly, as autograd's amin does.
        let is_min = pass.q.eq_tensor(&q_min).to_kind(Kind::Float);
        let dq =
            &is_min / is_min.sum_dim_intlist([0i64].as_slice(), true, Kind::Float) * (-1.0 / n);
        (loss, sample, pass, dq)
    }

    /// The actor (maximise min Q - alpha log pi on fresh reparameterised actions) and the
    /// temperature (move the policy's entropy toward the target).
    fn update_actor(&mut self, obs: &Tensor, alpha: f64) {
        let (actor_loss, sample, pass, dq) = self.actor_loss(obs, alpha);
        let g_input = Critics::backward(&self.critics.params, &pass, dq, None, true)
            .expect("the critics' backward gives the input's gradient when asked");
        self.actor.backward(
            obs,
            &sample,
            &g_input.narrow(1, OBS_DIM as i64, A),
            alpha,
            &self.actor_grad,
        );
        self.actor_opt
            .step(&mut self.actor.params, self.actor_grad.flat());
        if let Some(average) = self.actor.average.as_mut() {
            average.lerp_from(&self.actor.params, self.cfg.policy_average);
        }

        // alpha_loss = -mean(exp(log_alpha) (log pi + target)); its gradient in log_alpha is
        // the same expression, so plain f64 does it.
        let mean_log_prob = sample.log_prob.mean(Kind::Float).double_value(&[]);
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
    use crate::torch_rng_lock as lock;
    use rand::{Rng, SeedableRng};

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

    /// Autograd's gradient of `loss` in each parameter of `p` beside the hand-written one in
    /// `grad`: every parameter within 1e-4 of its own gradient's scale, and none all zero.
    fn assert_same_gradients(what: &str, p: &FlatParams, loss: &Tensor, grad: &FlatGrad) {
        let want = Tensor::run_backward(&[loss], p.params(), false, false);
        for ((name, _), want) in p.named_params().iter().zip(&want) {
            let want = values(want);
            let got = values(grad.get(name));
            let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(scale > 0.0, "{what}: {name} has no gradient to compare");
            let worst = want
                .iter()
                .zip(&got)
                .fold(0.0f64, |m, (w, g)| m.max((w - g).abs()));
            assert!(
                worst <= 1e-4 * scale,
                "{what}: {name} differs from autograd by {worst:.3e} (scale {scale:.3e})"
            );
        }
    }

    #[test]
    fn the_hand_written_backward_gives_autograd_gradients_for_both_variants() {
        let _rng = lock();
        // CrossQ before its renormalisation starts (plain batch norm: r and d absent) and after
        // it (r and d away from 1 and 0, from running statistics three updates old).
        for (variant, warmup) in [
            (SacVariant::Sac, 0),
            (SacVariant::Crossq, 100),
            (SacVariant::Crossq, 2),
        ] {
            let mut cfg = SacConfig {
                variant,
                ..SacConfig::default()
            };
            cfg.crossq.warmup_updates = warmup;
            let what = format!("{variant}, warm-up {warmup}");
            let mut sac = Sac::new(&cfg, 13, tch::Device::Cpu).unwrap();
            // A few updates first, so the weights, the running statistics and the ReLU
            // patterns are not the initial ones.
            for k in 0..3 {
                sac.update(&batch(64, false, 20 + k));
            }
            let t = sac.tensors(&batch(64, false, 30));
            let alpha = sac.alpha();
            // The same forward pass gives both: autograd's graph and the saved activations.
            let (loss, pass, dq) = sac.critic_loss(&t, alpha);
            tch::no_grad(|| {
                Critics::backward(
                    &sac.critics.params,
                    &pass,
                    dq,
                    Some(&sac.critic_grad),
                    false,
                )
            });
            assert_same_gradients(&what, &sac.critics.params, &loss, &sac.critic_grad);

            let (loss, sample, pass, dq) = sac.actor_loss(&t.obs, alpha);
            tch::no_grad(|| {
                let g = Critics::backward(&sac.critics.params, &pass, dq, None, true).unwrap();
                let g_action = g.narrow(1, OBS_DIM as i64, A);
                sac.actor
                    .backward(&t.obs, &sample, &g_action, alpha, &sac.actor_grad);
            });
            assert_same_gradients(&what, &sac.actor.params, &loss, &sac.actor_grad);
        }
    }
}
