//! The SAC policy network's forward pass in pure Rust, from weights the learner exports: what
//! actors and evaluators run, so they need no libtorch.
//!
//! Architecture (the learner's, layer for layer): obs -> fc1 (hidden) -> ReLU -> fc2 (hidden)
//! -> ReLU -> {mean, log_std} heads (|A| each); log_std = lo + (hi - lo) (tanh(raw) + 1) / 2;
//! action = tanh(mean + std * eps), or tanh(mean) when deterministic.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::{Observation, ACTION_DIM, OBS_DIM};
use crate::kinematics::Joints;
use crate::policy::Policy;
use crate::{Error, Result};

/// A dense layer y = W x + b, W stored row-major `[outputs][inputs]` as in PyTorch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DenseLayer {
    pub inputs: usize,
    pub outputs: usize,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

impl DenseLayer {
    fn check(&self, name: &str, inputs: usize) -> Result<()> {
        let bad = |why: String| Err(Error::Weights(format!("layer {name}: {why}")));
        if self.inputs != inputs {
            return bad(format!("{} inputs, expected {inputs}", self.inputs));
        }
        if self.weight.len() != self.inputs * self.outputs || self.bias.len() != self.outputs {
            return bad(format!(
                "{} weights and {} biases for a {}x{} layer",
                self.weight.len(),
                self.bias.len(),
                self.outputs,
                self.inputs
            ));
        }
        if !self.weight.iter().chain(&self.bias).all(|v| v.is_finite()) {
            return bad("non-finite parameter".to_owned());
        }
        Ok(())
    }

    fn forward(&self, x: &[f32], y: &mut [f32], relu: bool) {
        for (o, out) in y.iter_mut().enumerate() {
            let row = &self.weight[o * self.inputs..(o + 1) * self.inputs];
            let mut acc = self.bias[o];
            for (w, v) in row.iter().zip(x) {
                acc += w * v;
            }
            *out = if relu { acc.max(0.0) } else { acc };
        }
    }
}

/// Everything an actor needs to act: the policy network's parameters and its version (the
/// learner's update count when it exported them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyWeights {
    pub version: u64,
    pub fc1: DenseLayer,
    pub fc2: DenseLayer,
    pub mean: DenseLayer,
    pub log_std: DenseLayer,
    pub log_std_bounds: [f32; 2],
}

/// The file a SAC run's folder keeps its final policy in.
pub const POLICY_FILE: &str = "policy.json";

/// The scorecard row label of a trained SAC policy under `costs`: `sac (energy=0.1)`.
pub fn sac_agent_name(costs: &crate::CostWeights) -> String {
    format!("sac ({})", costs.label())
}

impl PolicyWeights {
    /// The policy of SAC run folder `run` (its `policy.json`), as written; [`MlpPolicy::new`]
    /// validates it. The messages are the ones reports have quoted since before this reader
    /// moved here from the CLI, so a report rebuilt from a committed reproduction repeats them.
    pub fn read_run(run: &std::path::Path) -> Result<Self> {
        let path = run.join(POLICY_FILE);
        let text = std::fs::read_to_string(&path).map_err(|e| {
            Error::Run(format!(
                "reading {} (is {} a training run?): {e}",
                path.display(),
                run.display()
            ))
        })?;
        serde_json::from_str(&text)
            .map_err(|e| Error::Run(format!("parsing {}: {e}", path.display())))
    }

    /// Shapes chain from the observation to two heads of |A| outputs; every value is finite.
    pub fn validate(&self) -> Result<()> {
        self.fc1.check("fc1", OBS_DIM)?;
        self.fc2.check("fc2", self.fc1.outputs)?;
        self.mean.check("mean", self.fc2.outputs)?;
        self.log_std.check("log_std", self.fc2.outputs)?;
        for (name, head) in [("mean", &self.mean), ("log_std", &self.log_std)] {
            if head.outputs != ACTION_DIM {
                return Err(Error::Weights(format!(
                    "layer {name}: {} outputs, expected {ACTION_DIM}",
                    head.outputs
                )));
            }
        }
        let [lo, hi] = self.log_std_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Error::Weights(format!(
                "log_std_bounds {:?}: need finite lower < upper",
                self.log_std_bounds
            )));
        }
        Ok(())
    }
}

/// The policy network as a [`Policy`]: deterministic (tanh of the mean, for evaluation) or
/// stochastic (for exploration), with preallocated scratch buffers.
pub struct MlpPolicy {
    weights: PolicyWeights,
    name: String,
    stochastic: bool,
    rng: ChaCha8Rng,
    h1: Vec<f32>,
    h2: Vec<f32>,
}

impl MlpPolicy {
    /// Validates the weights first; a policy never runs on malformed parameters.
    pub fn new(weights: PolicyWeights, name: impl Into<String>, stochastic: bool) -> Result<Self> {
        weights.validate()?;
        let hidden1 = weights.fc1.outputs;
        let hidden2 = weights.fc2.outputs;
        Ok(Self {
            weights,
            name: name.into(),
            stochastic,
            rng: ChaCha8Rng::seed_from_u64(0),
            h1: vec![0.0; hidden1],
            h2: vec![0.0; hidden2],
        })
    }

    /// Swap in new weights; malformed ones are refused and the current ones kept.
    pub fn set_weights(&mut self, weights: PolicyWeights) -> Result<()> {
        weights.validate()?;
        self.h1.resize(weights.fc1.outputs, 0.0);
        self.h2.resize(weights.fc2.outputs, 0.0);
        self.weights = weights;
        Ok(())
    }

    pub fn weights(&self) -> &PolicyWeights {
        &self.weights
    }

    /// The mean and log standard deviation of the pre-tanh Gaussian for `obs`.
    pub fn distribution(&mut self, obs: &[f32; OBS_DIM]) -> ([f32; ACTION_DIM], [f32; ACTION_DIM]) {
        let w = &self.weights;
        w.fc1.forward(obs, &mut self.h1, true);
        w.fc2.forward(&self.h1, &mut self.h2, true);
        let mut mean = [0.0; ACTION_DIM];
        let mut raw = [0.0; ACTION_DIM];
        w.mean.forward(&self.h2, &mut mean, false);
        w.log_std.forward(&self.h2, &mut raw, false);
        let [lo, hi] = w.log_std_bounds;
        let log_std = raw.map(|r| lo + 0.5 * (hi - lo) * (r.tanh() + 1.0));
        (mean, log_std)
    }
}

impl Policy for MlpPolicy {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn reset(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ crate::seeds::POLICY_NOISE);
    }

    fn act(&mut self, obs: &Observation) -> Joints {
        let (mean, log_std) = self.distribution(&obs.to_array());
        let mut action = [0.0; ACTION_DIM];
        for i in 0..ACTION_DIM {
            let noise = if self.stochastic {
                crate::env::standard_normal(&mut self.rng) as f32
            } else {
                0.0
            };
            action[i] = f64::from((mean[i] + log_std[i].exp() * noise).tanh());
        }
        action
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layer(inputs: usize, outputs: usize, value: f32) -> DenseLayer {
        DenseLayer {
            inputs,
            outputs,
            weight: vec![value; inputs * outputs],
            bias: vec![0.0; outputs],
        }
    }

    fn weights() -> PolicyWeights {
        PolicyWeights {
            version: 1,
            fc1: layer(OBS_DIM, 4, 0.1),
            fc2: layer(4, 4, 0.5),
            mean: layer(4, ACTION_DIM, 0.25),
            log_std: layer(4, ACTION_DIM, 0.0),
            log_std_bounds: [-5.0, 2.0],
        }
    }

    #[test]
    fn forward_pass_by_hand() {
        // obs all ones (21 values): fc1 = relu(21 * 0.1) = 2.1 each; fc2 = relu(4 * 2.1 * 0.5)
        // = 4.2 each; mean = 4 * 4.2 * 0.25 = 4.2; raw log_std = 0 -> -5 + 3.5 * 1 = -1.5.
        let mut p = MlpPolicy::new(weights(), "net", false).unwrap();
        let (mean, log_std) = p.distribution(&[1.0; OBS_DIM]);
        for i in 0..ACTION_DIM {
            assert!((mean[i] - 4.2).abs() < 1e-5, "{mean:?}");
            assert!((log_std[i] + 1.5).abs() < 1e-6, "{log_std:?}");
        }
    }

    #[test]
    fn malformed_weights_are_refused_and_the_old_ones_kept() {
        let mut p = MlpPolicy::new(weights(), "net", false).unwrap();
        let mut bad = weights();
        bad.fc2.weight.pop();
        assert!(p.set_weights(bad).unwrap_err().to_string().contains("fc2"));
        let mut nan = weights();
        nan.mean.bias[0] = f32::NAN;
        assert!(p
            .set_weights(nan)
            .unwrap_err()
            .to_string()
            .contains("non-finite"));
        assert_eq!(p.weights(), &weights());
    }
}
