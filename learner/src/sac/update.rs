//! Soft Actor-Critic on libtorch, read top to bottom: the networks, then one flat update.
//!
//! Actor: obs -> 128 -> ReLU -> 128 -> ReLU -> (mean, log_std); a = tanh(u), u ~ N(mean, std).
//! Critics: two (obs, a) -> 128 -> ReLU -> 128 -> ReLU -> 1, with Polyak-averaged targets.
//! Temperature: log(alpha) learned toward the target entropy (-|A| by default).

use armprior_common::config::SacConfig;
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::{DenseLayer, PolicyWeights};
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

use crate::adam::Adam;
use crate::sac::replay::Batch;
use crate::{Error, Result};

const LOG_2PI: f64 = 1.837_877_066_409_345_5;

struct Actor {
    fc1: nn::Linear,
    fc2: nn::Linear,
    mean: nn::Linear,
    log_std: nn::Linear,
    bounds: [f64; 2],
}

impl Actor {
    fn new(p: &nn::Path, hidden: i64, bounds: [f64; 2]) -> Self {
        let c = Default::default();
        Self {
            fc1: nn::linear(p / "fc1", OBS_DIM as i64, hidden, c),
            fc2: nn::linear(p / "fc2", hidden, hidden, c),
            mean: nn::linear(p / "mean", hidden, ACTION_DIM as i64, c),
            log_std: nn::linear(p / "log_std", hidden, ACTION_DIM as i64, c),
            bounds,
        }
    }

    /// Mean and log standard deviation of the pre-tanh Gaussian.
    fn distribution(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let h = self.fc2.forward(&self.fc1.forward(obs).relu()).relu();
        let [lo, hi] = self.bounds;
        // Squash log_std smoothly into [lo, hi] (as CleanRL does).
        let log_std = (self.log_std.forward(&h).tanh() + 1.0) * (0.5 * (hi - lo)) + lo;
        (self.mean.forward(&h), log_std)
    }

    /// A reparameterised sample a = tanh(u) and its log-probability (summed over dims),
    /// including the tanh change of variables log(1 - tanh(u)^2).
    fn sample(&self, obs: &Tensor) -> (Tensor, Tensor) {
        let (mean, log_std) = self.distribution(obs);
        let std = log_std.exp();
        let eps = mean.randn_like();
        let u = &mean + &std * &eps;
        let action = u.tanh();
        let gaussian = (eps.square() * -0.5) - &log_std - 0.5 * LOG_2PI;
        let squash = (-action.square() + (1.0 + 1e-6)).log();
        let log_prob = (gaussian - squash).sum_dim_intlist([1i64].as_slice(), true, Kind::Float);
        (action, log_prob)
    }
}

fn critic(p: &nn::Path, hidden: i64) -> nn::Sequential {
    let c = Default::default();
    nn::seq()
        .add(nn::linear(
            p / "fc1",
            (OBS_DIM + ACTION_DIM) as i64,
            hidden,
            c,
        ))
        .add_fn(|x| x.relu())
        .add(nn::linear(p / "fc2", hidden, hidden, c))
        .add_fn(|x| x.relu())
        .add(nn::linear(p / "out", hidden, 1, c))
}

/// Losses and temperature of one update, for the live metrics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f64,
    pub actor_loss: f64,
    pub alpha_loss: f64,
    pub alpha: f64,
    /// Mean of -log pi(a|s) over the batch.
    pub entropy: f64,
}

/// The learner's networks, optimisers and temperature.
pub struct Sac {
    cfg: SacConfig,
    target_entropy: f64,
    actor_vs: nn::VarStore,
    critic_vs: nn::VarStore,
    target_vs: nn::VarStore,
    alpha_vs: nn::VarStore,
    actor: Actor,
    q1: nn::Sequential,
    q2: nn::Sequential,
    q1_target: nn::Sequential,
    q2_target: nn::Sequential,
    log_alpha: Tensor,
    /// (target, source) parameter pairs for Polyak averaging, matched by name once.
    polyak: Vec<(Tensor, Tensor)>,
    actor_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Adam,
    updates: u64,
}

impl Sac {
    /// Fresh networks initialised from `seed` (libtorch's global generator).
    pub fn new(cfg: &SacConfig, seed: u64) -> Result<Self> {
        tch::manual_seed(seed as i64);
        let device = Device::Cpu;
        let hidden = cfg.hidden as i64;
        let actor_vs = nn::VarStore::new(device);
        let critic_vs = nn::VarStore::new(device);
        let mut target_vs = nn::VarStore::new(device);
        let alpha_vs = nn::VarStore::new(device);
        let actor = Actor::new(&actor_vs.root(), hidden, cfg.log_std_bounds);
        let q1 = critic(&(critic_vs.root() / "q1"), hidden);
        let q2 = critic(&(critic_vs.root() / "q2"), hidden);
        let q1_target = critic(&(target_vs.root() / "q1"), hidden);
        let q2_target = critic(&(target_vs.root() / "q2"), hidden);
        target_vs.copy(&critic_vs)?;
        target_vs.freeze();
        let sources = critic_vs.variables();
        let polyak = target_vs
            .variables()
            .into_iter()
            .map(|(name, target)| (target, sources[&name].shallow_clone()))
            .collect();
        let log_alpha =
            alpha_vs
                .root()
                .var("log_alpha", &[1], nn::Init::Const(cfg.initial_alpha.ln()));
        let actor_opt = Adam::new(&actor_vs, cfg.actor_lr);
        let critic_opt = Adam::new(&critic_vs, cfg.critic_lr);
        let alpha_opt = Adam::new(&alpha_vs, cfg.alpha_lr);
        Ok(Self {
            target_entropy: cfg.target_entropy.unwrap_or(-(ACTION_DIM as f64)),
            cfg: cfg.clone(),
            actor_vs,
            critic_vs,
            target_vs,
            alpha_vs,
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            polyak,
            actor_opt,
            critic_opt,
            alpha_opt,
            updates: 0,
        })
    }

    /// Gradient updates taken so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    pub fn alpha(&self) -> f64 {
        self.log_alpha.exp().double_value(&[0])
    }

    /// One SAC update on `batch`.
    pub fn update(&mut self, batch: &Batch) -> UpdateStats {
        let n = batch.size as i64;
        let obs = Tensor::from_slice(&batch.obs).view([n, OBS_DIM as i64]);
        let actions = Tensor::from_slice(&batch.actions).view([n, ACTION_DIM as i64]);
        let rewards = Tensor::from_slice(&batch.rewards).view([n, 1]) * self.cfg.reward_scale;
        let next_obs = Tensor::from_slice(&batch.next_obs).view([n, OBS_DIM as i64]);
        let done = Tensor::from_slice(&batch.done).view([n, 1]);
        let alpha = self.log_alpha.exp().detach();

        // Critics: soft Bellman target from the target critics. `done` masks the bootstrap:
        // success, and the time limit unless sac.bootstrap_truncated (decided on the way into
        // the replay, `SacLearner::push_batch`).
        let target = tch::no_grad(|| {
            let (next_action, next_log_prob) = self.actor.sample(&next_obs);
            let next_input = Tensor::cat(&[&next_obs, &next_action], 1);
            let next_q = self
                .q1_target
                .forward(&next_input)
                .minimum(&self.q2_target.forward(&next_input))
                - &alpha * next_log_prob;
            &rewards + (1.0 - &done) * self.cfg.gamma * next_q
        });
        let input = Tensor::cat(&[&obs, &actions], 1);
        let critic_loss = (self.q1.forward(&input) - &target)
            .square()
            .mean(Kind::Float)
            + (self.q2.forward(&input) - &target)
                .square()
                .mean(Kind::Float);
        self.critic_opt.zero_grad();
        critic_loss.backward();
        self.critic_opt.step();

        // Actor: maximise min Q - alpha log pi on fresh reparameterised actions.
        let (pi_action, log_prob) = self.actor.sample(&obs);
        let pi_input = Tensor::cat(&[&obs, &pi_action], 1);
        let q_pi = self
            .q1
            .forward(&pi_input)
            .minimum(&self.q2.forward(&pi_input));
        let actor_loss = (&alpha * &log_prob - q_pi).mean(Kind::Float);
        self.actor_opt.zero_grad();
        actor_loss.backward();
        self.actor_opt.step();

        // Temperature: move the policy's entropy toward the target.
        let log_prob = log_prob.detach();
        let alpha_loss =
            (-(&self.log_alpha.exp()) * (&log_prob + self.target_entropy)).mean(Kind::Float);
        self.alpha_opt.zero_grad();
        alpha_loss.backward();
        self.alpha_opt.step();

        // Targets: Polyak averaging, t <- t + tau (s - t), in place.
        tch::no_grad(|| {
            for (target, source) in &mut self.polyak {
                let _ = target.lerp_(source, self.cfg.tau);
            }
        });
        self.updates += 1;
        UpdateStats {
            critic_loss: critic_loss.double_value(&[]),
            actor_loss: actor_loss.double_value(&[]),
            alpha_loss: alpha_loss.double_value(&[]),
            alpha: self.alpha(),
            entropy: -log_prob.mean(Kind::Float).double_value(&[]),
        }
    }

    /// The actor's parameters for the pure-Rust forward pass.
    pub fn policy_weights(&self) -> Result<PolicyWeights> {
        let vars = self.actor_vs.variables();
        let layer = |name: &str| -> Result<DenseLayer> {
            let w = &vars[&format!("{name}.weight")];
            let b = &vars[&format!("{name}.bias")];
            let size = w.size();
            Ok(DenseLayer {
                inputs: size[1] as usize,
                outputs: size[0] as usize,
                weight: Vec::<f32>::try_from(w.flatten(0, -1))?,
                bias: Vec::<f32>::try_from(b.flatten(0, -1))?,
            })
        };
        let [lo, hi] = self.cfg.log_std_bounds;
        Ok(PolicyWeights {
            version: self.updates,
            fc1: layer("fc1")?,
            fc2: layer("fc2")?,
            mean: layer("mean")?,
            log_std: layer("log_std")?,
            log_std_bounds: [lo as f32, hi as f32],
        })
    }

    /// Mean and log-std of the actor for a batch of observations `[n][OBS_DIM]`, through
    /// libtorch (to check the pure-Rust forward pass against).
    pub fn actor_distribution(&self, obs: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let n = (obs.len() / OBS_DIM) as i64;
        let x = Tensor::from_slice(obs).view([n, OBS_DIM as i64]);
        let (mean, log_std) = tch::no_grad(|| self.actor.distribution(&x));
        (
            Vec::<f32>::try_from(mean.flatten(0, -1)).expect("float tensor"),
            Vec::<f32>::try_from(log_std.flatten(0, -1)).expect("float tensor"),
        )
    }

    /// Save every network, the temperature and the three optimisers' moments as safetensors
    /// files in `dir` (readable from Python with `safetensors.torch.load_file`).
    pub fn save(&self, dir: &std::path::Path) -> Result<()> {
        for (vs, name) in self.stores() {
            vs.save(dir.join(format!("{name}.safetensors")))?;
        }
        for (opt, name) in [
            (&self.actor_opt, "actor"),
            (&self.critic_opt, "critic"),
            (&self.alpha_opt, "log_alpha"),
        ] {
            opt.save(&dir.join(format!("{name}.adam.safetensors")))?;
        }
        Ok(())
    }

    /// Load what [`Self::save`] wrote.
    pub fn load(&mut self, dir: &std::path::Path, updates: u64) -> Result<()> {
        for (name, vs) in [
            ("actor", &mut self.actor_vs),
            ("critic", &mut self.critic_vs),
            ("critic_target", &mut self.target_vs),
            ("log_alpha", &mut self.alpha_vs),
        ] {
            let path = dir.join(format!("{name}.safetensors"));
            if !path.is_file() {
                return Err(Error::Checkpoint(format!("missing {}", path.display())));
            }
            vs.load(&path)?;
        }
        for (name, opt) in [
            ("actor", &mut self.actor_opt),
            ("critic", &mut self.critic_opt),
            ("log_alpha", &mut self.alpha_opt),
        ] {
            let path = dir.join(format!("{name}.adam.safetensors"));
            if !path.is_file() {
                return Err(Error::Checkpoint(format!("missing {}", path.display())));
            }
            opt.load(&path)?;
        }
        self.updates = updates;
        Ok(())
    }

    fn stores(&self) -> [(&nn::VarStore, &str); 4] {
        [
            (&self.actor_vs, "actor"),
            (&self.critic_vs, "critic"),
            (&self.target_vs, "critic_target"),
            (&self.alpha_vs, "log_alpha"),
        ]
    }
}
