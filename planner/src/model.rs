//! PlaNet's recurrent state-space model (Hafner et al., 2019, section 3) on state observations.
//!
//! State s_t = (h_t, z_t): h_t deterministic (a GRU cell), z_t a diagonal Gaussian.
//! - transition:  h_t = GRU(h_{t-1}, relu(W [z_{t-1}, a_{t-1}]))
//! - prior:       p(z_t | h_t)         (one hidden layer, as PlaNet's RSSM cell)
//! - posterior:   q(z_t | h_t, e(o_t)) with e the encoder (a 2-layer MLP)
//! - decoders:    o_t and reward_scale * r_t from [h_t, z_t] (2-layer MLPs, unit-variance
//!   Gaussians, so their log-likelihoods are half squared errors)
//! - value:       reward_scale * the discounted task return from [h_t, z_t] (a 2-layer MLP,
//!   only with `planet.model.terminal_value`; the trainer fits it on detached features)
//!
//! Standard deviations are softplus(.) + `planet.model.min_std`. The first frame of a sequence
//! starts from h = 0, z = 0 and a zero action, the same way the planner's belief starts an
//! episode, so training and acting see the same first step.
//!
//! This one module is the model's maths: the trainer runs it with gradients over sequence
//! batches, the planner without them over candidate batches. Both use libtorch's GEMMs, which
//! is where the planner's time goes (a pure-Rust copy of the forward pass, as SAC's actors
//! have, would need its own GEMM to come near them; see the README's planner benchmark).

use armprior_common::{PlanetConfig, ACTION_DIM, OBS_DIM};
use tch::nn::{self, Module};
use tch::{Kind, Tensor};

/// Sizes of the model, from the config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sizes {
    pub obs: i64,
    pub action: i64,
    pub deterministic: i64,
    pub stochastic: i64,
    pub hidden: i64,
    pub min_std: f64,
    /// Whether the model has a value head (`planet.model.terminal_value`).
    pub value: bool,
}

impl Sizes {
    pub fn new(cfg: &PlanetConfig) -> Self {
        Self {
            obs: OBS_DIM as i64,
            action: ACTION_DIM as i64,
            deterministic: cfg.model.deterministic as i64,
            stochastic: cfg.model.stochastic as i64,
            hidden: cfg.model.hidden as i64,
            min_std: cfg.model.min_std,
            value: cfg.model.terminal_value,
        }
    }

    /// Width of the features [h, z] the decoders read.
    pub fn feature(&self) -> i64 {
        self.deterministic + self.stochastic
    }
}

/// A diagonal Gaussian.
pub struct Gaussian {
    pub mean: Tensor,
    pub std: Tensor,
}

impl Gaussian {
    /// KL(self || other), summed over the last dimension.
    pub fn kl(&self, other: &Gaussian) -> Tensor {
        let var_ratio = (&self.std / &other.std).square();
        let mean_term = ((&self.mean - &other.mean) / &other.std).square();
        ((var_ratio + mean_term - 1.0) * 0.5 - (&self.std / &other.std).log()).sum_dim_intlist(
            -1,
            false,
            Kind::Float,
        )
    }
}

/// Two hidden ReLU layers and a linear output.
struct Mlp {
    layers: [nn::Linear; 3],
}

impl Mlp {
    fn new(p: nn::Path, input: i64, hidden: i64, output: i64) -> Self {
        let c = Default::default;
        Self {
            layers: [
                nn::linear(&p / "l1", input, hidden, c()),
                nn::linear(&p / "l2", hidden, hidden, c()),
                nn::linear(&p / "out", hidden, output, c()),
            ],
        }
    }

    fn forward(&self, x: &Tensor) -> Tensor {
        let [l1, l2, out] = &self.layers;
        out.forward(&l2.forward(&l1.forward(x).relu()).relu())
    }

    /// Multiply-adds of one row through the network.
    fn macs(input: i64, hidden: i64, output: i64) -> i64 {
        input * hidden + hidden * hidden + hidden * output
    }
}

/// What the trainer's step-by-step loop needs of a chunk batch's actions and embeddings,
/// worked out for all its frames at once ([`Rssm::frame_inputs`]).
///
/// The transition's input layer reads [z_{t-1}, a_{t-1}] and the posterior's first layer
/// [h_t, e(o_t)]; each is linear in that concatenation, so it is W_z z + (W_a a + b) and
/// W_h h + (W_e e + b). The action's and the embedding's parts do not depend on the
/// recurrence, so they are one `[frames x batch]`-row matrix multiply each instead of a
/// 50-row one per frame, and the loop no longer concatenates its inputs.
pub struct FrameInputs {
    /// W_a a_{t-1} + b of the input layer, `[frames, batch, hidden]`.
    action: Tensor,
    /// W_e e(o_t) + b of the posterior's first layer, `[frames, batch, hidden]`.
    embedding: Tensor,
    /// W_z transposed, `[stochastic, hidden]` (a view of the input layer's weight).
    input_z: Tensor,
    /// W_h transposed, `[deterministic, hidden]` (a view of the posterior's weight).
    posterior_h: Tensor,
}

/// The recurrent state-space model. Its parameters live in the `VarStore` of the path it was
/// built on.
pub struct Rssm {
    pub sizes: Sizes,
    encoder: [nn::Linear; 2],
    input: nn::Linear,
    w_ih: Tensor,
    w_hh: Tensor,
    b_ih: Tensor,
    b_hh: Tensor,
    prior: [nn::Linear; 2],
    posterior: [nn::Linear; 2],
    obs_decoder: Mlp,
    reward_decoder: Mlp,
    value: Option<Mlp>,
}

impl Rssm {
    pub fn new(p: &nn::Path, sizes: Sizes) -> Self {
        let Sizes {
            obs,
            action,
            deterministic: d,
            stochastic: s,
            hidden: h,
            ..
        } = sizes;
        let c = Default::default;
        // The GRU cell initialised as torch.nn.GRUCell: U(-1/sqrt(d), 1/sqrt(d)).
        let bound = 1.0 / (d as f64).sqrt();
        let uniform = nn::Init::Uniform {
            lo: -bound,
            up: bound,
        };
        let gru = p / "gru";
        Self {
            sizes,
            encoder: [
                nn::linear(p / "encoder" / "l1", obs, h, c()),
                nn::linear(p / "encoder" / "l2", h, h, c()),
            ],
            input: nn::linear(p / "input", s + action, h, c()),
            w_ih: gru.var("w_ih", &[3 * d, h], uniform),
            w_hh: gru.var("w_hh", &[3 * d, d], uniform),
            b_ih: gru.var("b_ih", &[3 * d], uniform),
            b_hh: gru.var("b_hh", &[3 * d], uniform),
            prior: [
                nn::linear(p / "prior" / "l1", d, h, c()),
                nn::linear(p / "prior" / "out", h, 2 * s, c()),
            ],
            posterior: [
                nn::linear(p / "posterior" / "l1", d + h, h, c()),
                nn::linear(p / "posterior" / "out", h, 2 * s, c()),
            ],
            obs_decoder: Mlp::new(p / "obs_decoder", d + s, h, obs),
            reward_decoder: Mlp::new(p / "reward_decoder", d + s, h, 1),
            value: sizes.value.then(|| Mlp::new(p / "value", d + s, h, 1)),
        }
    }

    /// The encoder's embedding of observations `[.., obs]`.
    pub fn encode(&self, obs: &Tensor) -> Tensor {
        let [l1, l2] = &self.encoder;
        l2.forward(&l1.forward(obs).relu()).relu()
    }

    /// h_t from h_{t-1}, z_{t-1} and a_{t-1}, batched over the first dimension.
    pub fn deterministic(&self, h: &Tensor, z: &Tensor, action: &Tensor) -> Tensor {
        self.gru(
            h,
            &self.input.forward(&Tensor::cat(&[z, action], -1)).relu(),
        )
    }

    /// The GRU cell: h_t from h_{t-1} and the input layer's output `x`.
    fn gru(&self, h: &Tensor, x: &Tensor) -> Tensor {
        x.gru_cell(
            h,
            &self.w_ih,
            &self.w_hh,
            Some(&self.b_ih),
            Some(&self.b_hh),
        )
    }

    /// The parts of a training sequence's steps that do not go through the recurrence, for
    /// every frame at once: see [`FrameInputs`].
    pub fn frame_inputs(&self, actions: &Tensor, embedded: &Tensor) -> FrameInputs {
        let Sizes {
            action: a,
            deterministic: d,
            stochastic: s,
            hidden,
            ..
        } = self.sizes;
        let [posterior, _] = &self.posterior;
        FrameInputs {
            action: actions.linear(&self.input.ws.narrow(1, s, a), self.input.bs.as_ref()),
            embedding: embedded.linear(&posterior.ws.narrow(1, d, hidden), posterior.bs.as_ref()),
            input_z: self.input.ws.narrow(1, 0, s).tr(),
            posterior_h: posterior.ws.narrow(1, 0, d).tr(),
        }
    }

    /// [`Self::deterministic`] at frame `k` of `inputs`: the same h_t, the action's part of
    /// the input layer read from `inputs` rather than multiplied again.
    pub fn deterministic_at(&self, h: &Tensor, z: &Tensor, inputs: &FrameInputs, k: i64) -> Tensor {
        self.gru(h, &inputs.action.get(k).addmm(z, &inputs.input_z).relu())
    }

    /// [`Self::posterior`] at frame `k` of `inputs`: the embedding's part of its first layer
    /// read from `inputs`.
    pub fn posterior_at(&self, h: &Tensor, inputs: &FrameInputs, k: i64) -> Gaussian {
        let [_, out] = &self.posterior;
        let hidden = inputs.embedding.get(k).addmm(h, &inputs.posterior_h).relu();
        self.gaussian(out.forward(&hidden))
    }

    fn gaussian(&self, out: Tensor) -> Gaussian {
        let parts = out.chunk(2, -1);
        Gaussian {
            mean: parts[0].shallow_clone(),
            std: parts[1].softplus() + self.sizes.min_std,
        }
    }

    pub fn prior(&self, h: &Tensor) -> Gaussian {
        let [l1, out] = &self.prior;
        self.gaussian(out.forward(&l1.forward(h).relu()))
    }

    pub fn posterior(&self, h: &Tensor, embedding: &Tensor) -> Gaussian {
        let [l1, out] = &self.posterior;
        self.gaussian(out.forward(&l1.forward(&Tensor::cat(&[h, embedding], -1)).relu()))
    }

    /// The decoded observation of features [h, z].
    pub fn decode_obs(&self, features: &Tensor) -> Tensor {
        self.obs_decoder.forward(features)
    }

    /// The decoded `reward_scale * r` of features [h, z], without the trailing unit dimension.
    pub fn decode_reward(&self, features: &Tensor) -> Tensor {
        self.reward_decoder.forward(features).squeeze_dim(-1)
    }

    /// The value head's `reward_scale * V` of features [h, z] (no trailing unit dimension),
    /// where the model has one.
    pub fn value(&self, features: &Tensor) -> Option<Tensor> {
        self.value
            .as_ref()
            .map(|v| v.forward(features).squeeze_dim(-1))
    }

    /// Multiply-adds of the value head for one row (0 without one): the planner runs it once
    /// per candidate sequence, at its last imagined step.
    pub fn value_macs(&self) -> i64 {
        let Sizes {
            deterministic: d,
            stochastic: s,
            hidden: h,
            ..
        } = self.sizes;
        if self.value.is_some() {
            Mlp::macs(d + s, h, 1)
        } else {
            0
        }
    }

    /// Multiply-adds of one imagined step of one candidate in planning: the transition, the
    /// prior's hidden layer and mean, and the reward decoder; plus the observation decoder when
    /// costs are priced. Counted from the layer shapes (the FLOP/s benchmark uses 2 per MAC).
    pub fn planning_macs_per_step(&self, with_obs: bool) -> i64 {
        let Sizes {
            obs,
            action,
            deterministic: d,
            stochastic: s,
            hidden: h,
            ..
        } = self.sizes;
        let transition = (s + action) * h + 3 * d * h + 3 * d * d;
        let prior = d * h + h * 2 * s;
        let reward = Mlp::macs(d + s, h, 1);
        let decoded = if with_obs {
            Mlp::macs(d + s, h, obs)
        } else {
            0
        };
        transition + prior + reward + decoded
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kl_of_two_gaussians_matches_the_closed_form() {
        // KL(N(1, 0.5^2) || N(0, 1)) = ln(1 / 0.5) + (0.25 + 1) / 2 - 1/2 = 0.693147 + 0.125.
        let q = Gaussian {
            mean: Tensor::from_slice(&[1.0f32]),
            std: Tensor::from_slice(&[0.5f32]),
        };
        let p = Gaussian {
            mean: Tensor::from_slice(&[0.0f32]),
            std: Tensor::from_slice(&[1.0f32]),
        };
        let kl = q.kl(&p).double_value(&[]);
        assert!((kl - (2f64.ln() + 0.125)).abs() < 1e-6, "{kl}");
        assert!(p.kl(&p).double_value(&[]).abs() < 1e-7);
    }

    #[test]
    fn planning_macs_count_every_layer_of_the_default_model() {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let model = Rssm::new(&vs.root(), Sizes::new(&PlanetConfig::default()));
        // By hand for d = 200, s = 30, h = 200, 21 observations, 3 actions:
        // input 33*200 = 6600; GRU 3*200*200 * 2 = 240000; prior 200*200 + 200*60 = 52000;
        // reward 230*200 + 200*200 + 200 = 86200; observation 230*200 + 40000 + 4200 = 90200.
        assert_eq!(
            model.planning_macs_per_step(false),
            6600 + 240000 + 52000 + 86200
        );
        assert_eq!(model.planning_macs_per_step(true), 384800 + 90200);
    }
}
