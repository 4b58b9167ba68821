//! A network's parameters in one flat buffer, and Adam over that buffer in a handful of tensor
//! ops.
//!
//! Why by hand: SAC's update at the paper's sizes (2x128 MLPs, batch 256) is a few hundred
//! small libtorch ops, and at ~5 us of dispatch each the per-op overhead cost as much as the
//! arithmetic. libtorch's fused Adam and its `_foreach_*` ops would cut it, but tch binds
//! neither. So every parameter here is a leaf *view* of one contiguous buffer, and so is
//! every parameter's gradient in a [`FlatGrad`], which SAC's hand-written backward passes
//! write into (or `autograd.grad` gives them as one list, [`FlatParams::grad_of`], the
//! reference its tests check against); Adam, Polyak averaging, zeroing and copying are each
//! one op over the whole network, however many layers it has. `adam.rs` stays for PlaNet,
//! whose GRU lives in a `VarStore`.
//!
//! Adam (Kingma & Ba, 2015), as PyTorch's `torch.optim.Adam` computes it, per element:
//! m <- b1 m + (1 - b1) g;  v <- b2 v + (1 - b2) g^2;
//! p <- p - lr (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps).

use std::collections::HashMap;
use std::path::Path;

use tch::{Kind, Tensor};

use armprior_learner::checkpoint::{copy_named, read_named};

use crate::{Error, Result};

/// How a parameter starts.
#[derive(Debug, Clone, Copy)]
pub enum Init {
    /// U(-b, b) with b = 1/sqrt(fan_in): PyTorch's `nn.Linear` default for weights and biases
    /// alike (its Kaiming-uniform with a = sqrt(5) reduces to this bound).
    Uniform {
        fan_in: i64,
    },
    Const(f64),
}

/// One parameter of a network: its name in the checkpoint, shape and initialiser.
#[derive(Debug, Clone)]
pub struct ParamSpec {
    pub name: String,
    pub shape: Vec<i64>,
    pub init: Init,
}

impl ParamSpec {
    pub fn new(name: impl Into<String>, shape: &[i64], init: Init) -> Self {
        Self {
            name: name.into(),
            shape: shape.to_vec(),
            init,
        }
    }

    fn numel(&self) -> i64 {
        self.shape.iter().product()
    }
}

/// The parameters of one network, each a leaf tensor that requires grad and shares storage
/// with [`Self::flat`].
pub struct FlatParams {
    flat: Tensor,
    specs: Vec<ParamSpec>,
    offsets: Vec<i64>,
    views: Vec<Tensor>,
}

impl FlatParams {
    /// Allocates the parameters on `device` and initialises them from libtorch's global
    /// generator (seed it with `tch::manual_seed` first for a reproducible start).
    pub fn new(specs: Vec<ParamSpec>, device: tch::Device) -> Self {
        let mut offsets = Vec::with_capacity(specs.len());
        let mut total = 0;
        for s in &specs {
            offsets.push(total);
            total += s.numel();
        }
        let flat = Tensor::zeros([total], (Kind::Float, device));
        let views = specs
            .iter()
            .zip(&offsets)
            .map(|(s, &off)| {
                let mut v = flat.narrow(0, off, s.numel()).view(s.shape.as_slice());
                tch::no_grad(|| match s.init {
                    Init::Uniform { fan_in } => {
                        let b = 1.0 / (fan_in as f64).sqrt();
                        let _ = v.uniform_(-b, b);
                    }
                    Init::Const(c) => {
                        let _ = v.fill_(c);
                    }
                });
                v.set_requires_grad(true)
            })
            .collect();
        Self {
            flat,
            specs,
            offsets,
            views,
        }
    }

    /// The parameters, in the order of their specs.
    pub fn params(&self) -> &[Tensor] {
        &self.views
    }

    /// The parameter named `name`.
    pub fn get(&self, name: &str) -> &Tensor {
        let i = self
            .specs
            .iter()
            .position(|s| s.name == name)
            .unwrap_or_else(|| panic!("no parameter {name}"));
        &self.views[i]
    }

    /// Every parameter in one buffer (no grad).
    pub fn flat(&self) -> &Tensor {
        &self.flat
    }

    pub fn numel(&self) -> i64 {
        self.flat.size()[0]
    }

    /// The gradients `run_backward` returned for [`Self::params`], as one flat tensor; a
    /// parameter the loss does not depend on comes back undefined and counts as zero.
    pub fn flat_grad(&self, grads: &[Tensor]) -> Tensor {
        let pieces: Vec<Tensor> = grads
            .iter()
            .zip(&self.views)
            .map(|(g, p)| {
                if g.defined() {
                    g.reshape([-1])
                } else {
                    p.detach().zeros_like().reshape([-1])
                }
            })
            .collect();
        Tensor::cat(&pieces, 0)
    }

    /// Gradients of `loss` with respect to these parameters only, as one flat tensor. Nothing
    /// accumulates in `.grad`, so no zeroing, and other networks the loss passes through get
    /// no weight gradients computed at all.
    pub fn grad_of(&self, loss: &Tensor) -> Tensor {
        let grads = Tensor::run_backward(&[loss], &self.views, false, false);
        self.flat_grad(&grads)
    }

    /// A zeroed gradient buffer laid out as these parameters, for a hand-written backward.
    pub fn grad_buffer(&self) -> FlatGrad {
        let flat = self.flat.zeros_like();
        let views = self.named(&flat, "").into_iter().map(|(_, v)| v).collect();
        FlatGrad {
            flat,
            names: self.specs.iter().map(|s| s.name.clone()).collect(),
            views,
        }
    }

    /// `self <- self + weight (source - self)`, in place (Polyak averaging).
    pub fn lerp_from(&mut self, source: &FlatParams, weight: f64) {
        tch::no_grad(|| {
            let _ = self.flat.lerp_(&source.flat, weight);
        });
    }

    /// Copies every parameter of `source` (same layout) into `self`.
    pub fn copy_from(&mut self, source: &FlatParams) {
        tch::no_grad(|| self.flat.copy_(&source.flat));
    }

    /// Named slices of a flat tensor laid out like these parameters.
    fn named(&self, t: &Tensor, suffix: &str) -> Vec<(String, Tensor)> {
        self.specs
            .iter()
            .zip(&self.offsets)
            .map(|(s, &off)| {
                (
                    format!("{}{suffix}", s.name),
                    t.narrow(0, off, s.numel()).view(s.shape.as_slice()),
                )
            })
            .collect()
    }

    /// The parameters by name, as a checkpoint stores them.
    pub fn named_params(&self) -> Vec<(String, Tensor)> {
        self.named(&self.flat, "")
    }

    /// Writes the parameters (plus any `extra` named tensors) as a safetensors file.
    pub fn save(&self, path: &Path, extra: &[(String, Tensor)]) -> Result<()> {
        let mut named = self.named_params();
        named.extend(extra.iter().map(|(n, t)| (n.clone(), t.shallow_clone())));
        let refs: Vec<(&str, &Tensor)> = named.iter().map(|(n, t)| (n.as_str(), t)).collect();
        Tensor::write_safetensors(&refs, path)?;
        Ok(())
    }

    /// Restores every parameter from `saved`, checking each one's shape; the caller reads
    /// the file (and any extra tensors in it).
    pub fn load(&mut self, saved: &HashMap<String, Tensor>, path: &Path) -> Result<()> {
        let target = self.flat.shallow_clone();
        copy_named(self.named(&target, ""), saved, path)
    }
}

/// A gradient laid out as a [`FlatParams`]: one flat buffer and a view of it per parameter.
/// SAC's hand-written backward passes (`sac::update`) write each parameter's gradient into
/// its view with libtorch's `*_out` ops, so a gradient costs no allocation and no
/// concatenation, and Adam reads [`Self::flat`].
pub struct FlatGrad {
    flat: Tensor,
    names: Vec<String>,
    views: Vec<Tensor>,
}

impl FlatGrad {
    /// The view of the parameter named `name`.
    pub fn get(&self, name: &str) -> &Tensor {
        let i = self
            .names
            .iter()
            .position(|n| n == name)
            .unwrap_or_else(|| panic!("no parameter {name}"));
        &self.views[i]
    }

    /// The whole gradient, in the parameters' flat order.
    pub fn flat(&self) -> &Tensor {
        &self.flat
    }
}

/// Adam's hyperparameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

/// Adam over one [`FlatParams`]: the moments are flat too, and a step is seven ops.
pub struct FlatAdam {
    cfg: AdamConfig,
    m: Tensor,
    v: Tensor,
    /// Scratch for the denominator, reused so a step allocates nothing.
    denom: Tensor,
    steps: i64,
}

impl FlatAdam {
    pub fn new(params: &FlatParams, cfg: AdamConfig) -> Self {
        Self {
            cfg,
            m: params.flat.zeros_like(),
            v: params.flat.zeros_like(),
            denom: params.flat.zeros_like(),
            steps: 0,
        }
    }

    /// One step from the flat gradient `grad` ([`FlatGrad::flat`] or [`FlatParams::grad_of`]).
    pub fn step(&mut self, params: &mut FlatParams, grad: &Tensor) {
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.cfg;
        self.steps += 1;
        let bias1 = 1.0 - beta1.powi(self.steps as i32);
        let bias2_sqrt = (1.0 - beta2.powi(self.steps as i32)).sqrt();
        // p += m / denom with denom = (sqrt(v) / bias2_sqrt + eps) * (-bias1 / lr), which is
        // PyTorch's update with the step size folded into the denominator.
        let scale = -bias1 / lr;
        tch::no_grad(|| {
            let _ = self.m.lerp_(grad, 1.0 - beta1);
            let _ = self.v.lerp_(&grad.square(), 1.0 - beta2);
            self.denom.copy_(&self.v);
            let _ = self.denom.sqrt_();
            let _ = self.denom.g_mul_scalar_(scale / bias2_sqrt);
            let _ = self.denom.g_add_scalar_(eps * scale);
            let _ = params.flat.addcdiv_(&self.m, &self.denom);
        });
    }

    /// The moments by parameter name and the step count as a safetensors file, in the same
    /// layout as `adam.rs` writes (`NAME.m`, `NAME.v`, `steps`).
    pub fn save(&self, params: &FlatParams, path: &Path) -> Result<()> {
        let steps = Tensor::from_slice(&[self.steps]);
        let mut named = vec![("steps".to_owned(), steps)];
        named.extend(params.named(&self.m, ".m"));
        named.extend(params.named(&self.v, ".v"));
        let refs: Vec<(&str, &Tensor)> = named.iter().map(|(n, t)| (n.as_str(), t)).collect();
        Tensor::write_safetensors(&refs, path)?;
        Ok(())
    }

    /// Restores what [`Self::save`] wrote; every moment must match its parameter's shape.
    pub fn load(&mut self, params: &FlatParams, path: &Path) -> Result<()> {
        let saved = read_named(path)?;
        let steps = saved
            .get("steps")
            .ok_or_else(|| Error::Checkpoint(format!("{}: no step count", path.display())))?
            .int64_value(&[0]);
        let mut slots = params.named(&self.m, ".m");
        slots.extend(params.named(&self.v, ".v"));
        copy_named(slots, &saved, path)?;
        self.steps = steps;
        Ok(())
    }
}

/// Adam on one scalar in f64 (SAC's log temperature): one parameter does not need libtorch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarAdam {
    cfg: AdamConfig,
    pub m: f64,
    pub v: f64,
    pub steps: i64,
}

impl ScalarAdam {
    pub fn new(cfg: AdamConfig) -> Self {
        Self {
            cfg,
            m: 0.0,
            v: 0.0,
            steps: 0,
        }
    }

    /// `p` after one step on gradient `g`.
    pub fn step(&mut self, p: f64, g: f64) -> f64 {
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
        } = self.cfg;
        self.steps += 1;
        self.m = beta1 * self.m + (1.0 - beta1) * g;
        self.v = beta2 * self.v + (1.0 - beta2) * g * g;
        let m_hat = self.m / (1.0 - beta1.powi(self.steps as i32));
        let v_hat = self.v / (1.0 - beta2.powi(self.steps as i32));
        p - lr * m_hat / (v_hat.sqrt() + eps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::new("w", &[3, 2], Init::Uniform { fan_in: 3 }),
            ParamSpec::new("b", &[2], Init::Const(0.5)),
        ]
    }

    #[test]
    fn params_are_views_of_one_buffer() {
        let _rng = crate::torch_rng_lock();
        tch::manual_seed(0);
        let p = FlatParams::new(specs(), tch::Device::Cpu);
        assert_eq!(p.numel(), 8);
        assert_eq!(Vec::<f32>::try_from(p.get("b")).unwrap(), vec![0.5, 0.5]);
        let w = Vec::<f32>::try_from(p.get("w").reshape([-1])).unwrap();
        let bound = 1.0 / 3f32.sqrt();
        assert!(w.iter().all(|x| x.abs() <= bound), "{w:?}");
        let flat = Vec::<f32>::try_from(p.flat()).unwrap();
        assert_eq!(&flat[..6], &w[..]);
        assert!(p.params().iter().all(|t| t.requires_grad()));
    }

    #[test]
    fn flat_adam_matches_the_scalar_reference() {
        // Each element of a flat step must equal ScalarAdam (the formula in plain f64) on
        // that element alone, over several steps with changing gradients.
        let _rng = crate::torch_rng_lock();
        tch::manual_seed(1);
        let mut p = FlatParams::new(specs(), tch::Device::Cpu);
        let cfg = AdamConfig {
            lr: 0.01,
            beta1: 0.5,
            beta2: 0.999,
            eps: 1e-8,
        };
        let mut adam = FlatAdam::new(&p, cfg);
        let mut start: Vec<f64> = Vec::<f32>::try_from(p.flat())
            .unwrap()
            .iter()
            .map(|&x| x as f64)
            .collect();
        let mut reference = vec![ScalarAdam::new(cfg); 8];
        for step in 0..5 {
            // loss = sum(c_i p_i^2): gradient 2 c_i p_i.
            let c = Tensor::from_slice(&[1.0f32, -2.0, 3.0, 0.5, 1.5, -1.0, 2.0, 0.25]);
            let loss = (p.params()[0].reshape([-1]).square() * c.narrow(0, 0, 6)).sum(Kind::Float)
                + (p.params()[1].square() * c.narrow(0, 6, 2)).sum(Kind::Float);
            let grad = p.grad_of(&loss);
            let g: Vec<f32> = Vec::<f32>::try_from(&grad).unwrap();
            adam.step(&mut p, &grad);
            for (i, r) in reference.iter_mut().enumerate() {
                start[i] = r.step(start[i], g[i] as f64);
            }
            let got = Vec::<f32>::try_from(p.flat()).unwrap();
            for i in 0..8 {
                assert!(
                    (got[i] as f64 - start[i]).abs() < 1e-5,
                    "step {step} element {i}: {} against {}",
                    got[i],
                    start[i]
                );
            }
        }
    }

    #[test]
    fn adam_state_round_trips_and_refuses_a_wrong_shape() {
        let _rng = crate::torch_rng_lock();
        tch::manual_seed(2);
        let mut p = FlatParams::new(specs(), tch::Device::Cpu);
        let cfg = AdamConfig {
            lr: 0.1,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        };
        let mut adam = FlatAdam::new(&p, cfg);
        let loss = p.params()[0].square().sum(Kind::Float);
        let grad = p.grad_of(&loss);
        adam.step(&mut p, &grad);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.safetensors");
        adam.save(&p, &path).unwrap();
        let mut restored = FlatAdam::new(&p, cfg);
        restored.load(&p, &path).unwrap();
        assert_eq!(restored.steps, 1);
        assert!(restored.m.allclose(&adam.m, 0.0, 0.0, false));
        assert!(restored.v.allclose(&adam.v, 0.0, 0.0, false));

        let other = FlatParams::new(
            vec![ParamSpec::new("w", &[2, 3], Init::Const(0.0))],
            tch::Device::Cpu,
        );
        let mut wrong = FlatAdam::new(&other, cfg);
        let err = wrong.load(&other, &path).unwrap_err().to_string();
        assert!(err.contains("w.m") && err.contains("[2, 3]"), "{err}");
    }
}
