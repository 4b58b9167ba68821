//! Adam (Kingma & Ba, 2015) over a set of libtorch parameters, with its state in plain tensors
//! so a checkpoint can save and restore it. tch's own `nn::Optimizer` wraps the C++ optimiser
//! and exposes no state, so a resumed run would restart its moment estimates from zero.
//!
//! Per parameter p with gradient g, step t (defaults of PyTorch: beta1 0.9, beta2 0.999,
//! eps 1e-8):
//! m <- beta1 m + (1 - beta1) g;  v <- beta2 v + (1 - beta2) g^2;
//! p <- p - lr (m / (1 - beta1^t)) / (sqrt(v / (1 - beta2^t)) + eps).

use std::path::Path;

use tch::{Kind, Tensor};

use crate::checkpoint::{copy_named, read_named};
use crate::{Error, Result};

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPS: f64 = 1e-8;

pub struct Adam {
    lr: f64,
    eps: f64,
    /// (name, parameter, first moment, second moment), in a fixed order.
    slots: Vec<(String, Tensor, Tensor, Tensor)>,
    steps: i64,
}

impl Adam {
    /// An optimiser for the trainable variables of `vs`.
    pub fn new(vs: &tch::nn::VarStore, lr: f64) -> Self {
        let mut vars: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        let slots = vars
            .into_iter()
            .filter(|(_, p)| p.requires_grad())
            .map(|(name, p)| {
                let m = p.zeros_like();
                let v = p.zeros_like();
                (name, p, m, v)
            })
            .collect();
        Self {
            lr,
            eps: EPS,
            slots,
            steps: 0,
        }
    }

    /// The same with another epsilon (PlaNet uses 1e-4).
    pub fn with_eps(mut self, eps: f64) -> Self {
        self.eps = eps;
        self
    }

    /// The learning rate of the next steps (a schedule sets it before each step).
    pub fn set_lr(&mut self, lr: f64) {
        self.lr = lr;
    }

    /// Rescales the gradients to a global L2 norm of at most `max_norm`; returns the norm
    /// before rescaling.
    pub fn clip_grad_norm(&mut self, max_norm: f64) -> f64 {
        let grads: Vec<Tensor> = self
            .slots
            .iter()
            .map(|(_, p, _, _)| p.grad())
            .filter(|g| g.defined())
            .collect();
        if grads.is_empty() {
            return 0.0;
        }
        let squares: Vec<Tensor> = grads.iter().map(|g| g.square().sum(Kind::Float)).collect();
        let norm = Tensor::stack(&squares, 0)
            .sum(Kind::Float)
            .sqrt()
            .double_value(&[]);
        if norm > max_norm && norm.is_finite() {
            let scale = max_norm / (norm + 1e-6);
            tch::no_grad(|| {
                for g in &grads {
                    let _ = g.shallow_clone().g_mul_scalar_(scale);
                }
            });
        }
        norm
    }

    pub fn zero_grad(&mut self) {
        for (_, p, _, _) in &self.slots {
            let mut g = p.grad();
            if g.defined() {
                let _ = g.detach_().zero_();
            }
        }
    }

    /// One Adam step from the gradients the last `backward` left.
    pub fn step(&mut self) {
        self.steps += 1;
        let bias1 = 1.0 - BETA1.powi(self.steps as i32);
        let bias2_sqrt = (1.0 - BETA2.powi(self.steps as i32)).sqrt();
        let step_size = -self.lr / bias1;
        tch::no_grad(|| {
            for (_, p, m, v) in &mut self.slots {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let _ = m.lerp_(&g, 1.0 - BETA1);
                let _ = v.lerp_(&g.square(), 1.0 - BETA2);
                let denom = (v.sqrt() / bias2_sqrt) + self.eps;
                let _ = p.addcdiv_(&(&*m * step_size), &denom);
            }
        });
    }

    /// The moments and step count as a safetensors file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let steps = Tensor::from_slice(&[self.steps]);
        let mut named: Vec<(String, &Tensor)> = vec![("steps".into(), &steps)];
        for (name, _, m, v) in &self.slots {
            named.push((format!("{name}.m"), m));
            named.push((format!("{name}.v"), v));
        }
        Tensor::write_safetensors(&named, path)?;
        Ok(())
    }

    /// Restores what [`Self::save`] wrote; every moment must match its parameter's shape.
    pub fn load(&mut self, path: &Path) -> Result<()> {
        let saved = read_named(path)?;
        let steps = saved
            .get("steps")
            .ok_or_else(|| Error::Checkpoint(format!("{}: no step count", path.display())))?
            .int64_value(&[0]);
        let slots = self
            .slots
            .iter()
            .flat_map(|(name, _, m, v)| {
                [
                    (format!("{name}.m"), m.shallow_clone()),
                    (format!("{name}.v"), v.shallow_clone()),
                ]
            })
            .collect();
        copy_named(slots, &saved, path)?;
        self.steps = steps;
        Ok(())
    }
}
