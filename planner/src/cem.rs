//! Decision-time planning: the cross-entropy method over the world model, with the
//! human-prior costs priced on the model's decoded imagined observations.
//!
//! Per action: a Gaussian over action sequences of `planet.horizon` steps starts at N(0, 1);
//! each of `planet.iterations` iterations draws `planet.candidates` sequences (clipped to
//! [-1, 1]), rolls all of them out at once from the current belief through the transition and
//! the prior's mean, scores each by
//!   sum_k ( dec_r(h_k, z_k) / reward_scale - sum_cost w_cost r_cost(dec_o(h_k, z_k), a_k) )
//! and refits the Gaussian to the best `planet.top_k`. The first action of the final mean is
//! taken (plus `planet.exploration_noise` while collecting data).
//!
//! The costs come from [`CostTerms::compute`], the code the simulator's reward uses, on inputs
//! read from decoded observation vectors by [`cost_inputs_from_vectors`]; x_ini and the target
//! are the real ones (constant in an episode), the elapsed time is the real one plus the
//! imagined steps. The observation decoder runs only when some weight is non-zero.
//!
//! The belief of each arm is filtered with the posterior mean: h_t = GRU(h_{t-1}, z_{t-1},
//! a_{t-1}), z_t = mean q(z | h_t, o_t), starting each episode from zeros as the trainer's
//! sequences do.
//!
//! Where planning runs: inside each actor and evaluator, on its own cores. `armprior
//! planbench` puts one default-setting action at about a second on one core here, against a
//! Zenoh query round trip of well under a millisecond, so a planning service would not save
//! latency; it would only move the work, and in-process planning scales with the actors.

use armprior_bus::{self as bus, Agent, ModelMessage, Refused, WeightsUpdate};
use armprior_common::config::EnvConfig;
use armprior_common::costs::{CostTerms, CostWeights};
use armprior_common::env::{cost_inputs_from_vectors, standard_normal};
use armprior_common::kinematics::Joints;
use armprior_common::{Observation, PlanetConfig, ACTION_DIM, OBS_DIM};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tch::{nn, Device, Kind, Tensor};

use crate::model::{Rssm, Sizes};
use crate::trainer::import_tensors;

/// The CEM settings (a subset of [`PlanetConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CemSettings {
    pub horizon: usize,
    pub iterations: usize,
    pub candidates: usize,
    pub top_k: usize,
}

impl CemSettings {
    pub fn new(cfg: &PlanetConfig) -> Self {
        Self {
            horizon: cfg.horizon,
            iterations: cfg.iterations,
            candidates: cfg.candidates,
            top_k: cfg.top_k,
        }
    }
}

struct Belief {
    h: Tensor,
    z: Tensor,
    prev_action: Tensor,
}

/// What one planning call did, for the benchmark.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanStats {
    /// Imagined steps rolled out (candidates x horizon x iterations).
    pub imagined_steps: u64,
    /// Whether the observation decoder ran (costs active).
    pub decoded: bool,
}

/// A planning agent: one world model, a belief per arm, CEM per action.
pub struct PlanningAgent {
    env: EnvConfig,
    cem: CemSettings,
    reward_scale: f64,
    exploration_noise: f64,
    vs: nn::VarStore,
    model: Rssm,
    version: Option<u64>,
    weights: CostWeights,
    beliefs: Vec<Belief>,
    rng: ChaCha8Rng,
    last_stats: PlanStats,
}

impl PlanningAgent {
    /// An agent with an untrained model (it acts once weights arrive); `explore` adds the
    /// exploration noise (actors), without it the plan is taken as is (evaluators).
    pub fn new(
        planet: &PlanetConfig,
        env: &EnvConfig,
        weights: CostWeights,
        explore: bool,
    ) -> Self {
        let vs = nn::VarStore::new(Device::Cpu);
        let model = Rssm::new(&vs.root(), Sizes::new(planet));
        Self {
            env: env.clone(),
            cem: CemSettings::new(planet),
            reward_scale: planet.reward_scale,
            exploration_noise: if explore {
                planet.exploration_noise
            } else {
                0.0
            },
            vs,
            model,
            version: None,
            weights,
            beliefs: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            last_stats: PlanStats::default(),
        }
    }

    /// Loads a model message directly (the `eval --policy DIR` path and tests).
    pub fn load(&mut self, message: &ModelMessage) -> armprior_common::Result<()> {
        import_tensors(&self.vs, &message.tensors)
            .map_err(|e| armprior_common::Error::Weights(e.to_string()))?;
        self.version = Some(message.version);
        Ok(())
    }

    /// Loads a model saved by the trainer (`model.safetensors` of a run folder) as version
    /// `version`.
    pub fn load_file(
        &mut self,
        path: &std::path::Path,
        version: u64,
    ) -> armprior_common::Result<()> {
        self.vs
            .load(path)
            .map_err(|e| armprior_common::Error::Weights(format!("{}: {e}", path.display())))?;
        self.version = Some(version);
        Ok(())
    }

    pub fn cem(&self) -> CemSettings {
        self.cem
    }

    pub fn set_cem(&mut self, cem: CemSettings) {
        self.cem = cem;
    }

    pub fn model(&self) -> &Rssm {
        &self.model
    }

    pub fn last_stats(&self) -> PlanStats {
        self.last_stats
    }

    fn belief(&mut self, arm: usize) -> &mut Belief {
        while self.beliefs.len() <= arm {
            self.beliefs.push(self.zero_belief());
        }
        &mut self.beliefs[arm]
    }

    fn zero_belief(&self) -> Belief {
        let s = self.model.sizes;
        let zeros = |n: i64| Tensor::zeros([1, n], (Kind::Float, Device::Cpu));
        Belief {
            h: zeros(s.deterministic),
            z: zeros(s.stochastic),
            prev_action: zeros(s.action),
        }
    }

    /// Updates arm `arm`'s belief with `obs` and plans from it: the action before noise.
    pub fn plan(&mut self, arm: usize, obs: &Observation) -> Joints {
        let vector = obs.to_array();
        self.belief(arm);
        let belief = &self.beliefs[arm];
        let (h, z) = tch::no_grad(|| {
            let o = Tensor::from_slice(&vector).view([1, OBS_DIM as i64]);
            let h = self
                .model
                .deterministic(&belief.h, &belief.z, &belief.prev_action);
            let z = self.model.posterior(&h, &self.model.encode(&o)).mean;
            (h, z)
        });
        let elapsed = (obs.time_fraction * f64::from(self.env.episode_steps)).round();
        let action = tch::no_grad(|| self.cem_from(&h, &z, &vector, obs, elapsed));
        let belief = &mut self.beliefs[arm];
        belief.h = h;
        belief.z = z;
        action
    }

    /// CEM from belief (h, z) [1, ..]; `elapsed` control steps taken so far: every
    /// candidate rolled out through the model at once, scored by predicted reward minus the
    /// decision-time costs.
    fn cem_from(
        &mut self,
        h: &Tensor,
        z: &Tensor,
        obs_vector: &[f32; OBS_DIM],
        obs: &Observation,
        elapsed: f64,
    ) -> Joints {
        let CemSettings {
            horizon: hz,
            candidates: n,
            iterations,
            ..
        } = self.cem;
        let a = ACTION_DIM;
        let costs_active = self.weights.as_array().iter().any(|&w| w != 0.0);
        let h0 = h.repeat([n as i64, 1]);
        let z0 = z.repeat([n as i64, 1]);
        let (model, env, weights, reward_scale) =
            (&self.model, &self.env, &self.weights, self.reward_scale);
        let score = |actions: &[f32], scores: &mut [f64]| {
            let sequence = Tensor::from_slice(actions).view([hz as i64, n as i64, a as i64]);
            let mut h = h0.shallow_clone();
            let mut z = z0.shallow_clone();
            let mut features = Vec::with_capacity(hz);
            for k in 0..hz {
                h = model.deterministic(&h, &z, &sequence.get(k as i64));
                z = model.prior(&h).mean;
                features.push(Tensor::cat(&[&h, &z], -1));
            }
            let features = Tensor::stack(&features, 0);
            let returns = model
                .decode_reward(&features)
                .sum_dim_intlist(0, false, Kind::Float);
            let returns = Vec::<f32>::try_from(&returns).expect("float returns");
            for (s, r) in scores.iter_mut().zip(&returns) {
                *s = f64::from(*r) / reward_scale;
            }
            if costs_active {
                let decoded = model.decode_obs(&features).contiguous();
                let decoded = Vec::<f32>::try_from(&decoded.flatten(0, -1)).expect("floats");
                for (c, score) in scores.iter_mut().enumerate() {
                    let mut penalty = 0.0;
                    for k in 0..hz {
                        let next = &decoded[(k * n + c) * OBS_DIM..(k * n + c + 1) * OBS_DIM];
                        let prev = if k == 0 {
                            obs_vector.as_slice()
                        } else {
                            &decoded[((k - 1) * n + c) * OBS_DIM..((k - 1) * n + c + 1) * OBS_DIM]
                        };
                        let at = (k * n + c) * a;
                        let action = std::array::from_fn(|j| f64::from(actions[at + j]));
                        let inputs = cost_inputs_from_vectors(
                            env,
                            elapsed + (k + 1) as f64,
                            action,
                            prev,
                            next,
                            obs.x_ini,
                            obs.target,
                        );
                        penalty += CostTerms::compute(&inputs).weighted_sum(weights);
                    }
                    *score -= penalty;
                }
            }
        };
        let mean = cross_entropy(self.cem, &mut self.rng, score);
        self.last_stats = PlanStats {
            imagined_steps: (hz * n * iterations) as u64,
            decoded: costs_active,
        };
        std::array::from_fn(|j| f64::from(mean[j]).clamp(-1.0, 1.0))
    }
}

/// The cross-entropy method over action sequences of `settings.horizon` steps: a Gaussian
/// per (step, joint) starts at N(0, 1); each iteration draws `candidates` sequences (clipped
/// to [-1, 1]), time-major (`[horizon][candidates][ACTION_DIM]`), `score` fills one score per
/// candidate (higher is better), and the Gaussian is refitted to the best `top_k`. Returns the
/// final mean, `[horizon][ACTION_DIM]`.
pub fn cross_entropy(
    settings: CemSettings,
    rng: &mut ChaCha8Rng,
    mut score: impl FnMut(&[f32], &mut [f64]),
) -> Vec<f32> {
    let CemSettings {
        horizon: hz,
        iterations,
        candidates: n,
        top_k,
    } = settings;
    let a = ACTION_DIM;
    let mut mean = vec![0.0f32; hz * a];
    let mut std = vec![1.0f32; hz * a];
    let mut actions = vec![0.0f32; hz * n * a];
    let mut scores = vec![0.0f64; n];
    let mut order: Vec<usize> = (0..n).collect();
    for _ in 0..iterations {
        for k in 0..hz {
            for c in 0..n {
                for j in 0..a {
                    let x = mean[k * a + j] + std[k * a + j] * standard_normal(rng) as f32;
                    actions[(k * n + c) * a + j] = x.clamp(-1.0, 1.0);
                }
            }
        }
        score(&actions, &mut scores);
        // The best top_k, then the refit of mean and standard deviation per (step, joint).
        order.sort_unstable_by(|&x, &y| scores[y].total_cmp(&scores[x]));
        let elite = &order[..top_k];
        for k in 0..hz {
            for j in 0..a {
                let values = elite.iter().map(|&c| actions[(k * n + c) * a + j]);
                let m = values.clone().sum::<f32>() / top_k as f32;
                let var = values.map(|v| (v - m) * (v - m)).sum::<f32>() / top_k as f32;
                mean[k * a + j] = m;
                std[k * a + j] = var.sqrt();
            }
        }
    }
    mean
}

impl Agent for PlanningAgent {
    fn name(&self) -> String {
        format!("planet ({})", self.weights.label())
    }

    fn apply_weights(
        &mut self,
        bytes: &[u8],
        gate: &mut bus::WeightsGate,
    ) -> Result<WeightsUpdate, Refused> {
        let message: ModelMessage = gate.open(bytes)?;
        self.load(&message).map_err(Refused::Weights)?;
        gate.commit(&message.learner, message.version);
        Ok(WeightsUpdate {
            version: message.version,
            env_steps: message.env_steps,
            last: message.last,
        })
    }

    fn version(&self) -> Option<u64> {
        self.version
    }

    fn reset(&mut self, arm: usize, seed: u64) {
        let fresh = self.zero_belief();
        *self.belief(arm) = fresh;
        // Per-episode noise stream, apart from the environment's and the random policy's.
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0xce11_91a7);
    }

    fn act(&mut self, arm: usize, obs: &Observation) -> Joints {
        let planned = self.plan(arm, obs);
        let noise = self.exploration_noise;
        let action = planned.map(|a| {
            let x = a + noise * standard_normal(&mut self.rng);
            x.clamp(-1.0, 1.0)
        });
        self.beliefs[arm].prev_action =
            Tensor::from_slice(&action.map(|a| a as f32)).view([1, ACTION_DIM as i64]);
        action
    }

    fn set_cost_weights(&mut self, weights: CostWeights) -> bool {
        self.weights = weights;
        true
    }

    fn cost_weights(&self) -> Option<CostWeights> {
        Some(self.weights)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cross_entropy_finds_the_optimum_of_a_toy_objective() {
        // A toy "model" whose return is -sum_k sum_j (a_kj - a*_kj)^2: the optimum is the
        // sequence a*, inside [-1, 1], with return 0. CEM from N(0, 1) must land on it.
        let (horizon, a) = (4, ACTION_DIM);
        let best: Vec<f32> = (0..horizon * a)
            .map(|i| -0.8 + 1.6 * i as f32 / (horizon * a - 1) as f32)
            .collect();
        let settings = CemSettings {
            horizon,
            iterations: 10,
            candidates: 400,
            top_k: 40,
        };
        let n = settings.candidates;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut calls = 0;
        let mean = cross_entropy(settings, &mut rng, |actions, scores| {
            calls += 1;
            for (c, score) in scores.iter_mut().enumerate() {
                *score = -(0..horizon * a)
                    .map(|i| {
                        let (k, j) = (i / a, i % a);
                        let d = actions[(k * n + c) * a + j] - best[i];
                        f64::from(d * d)
                    })
                    .sum::<f64>();
            }
        });
        assert_eq!(calls, 10);
        for (m, b) in mean.iter().zip(&best) {
            assert!((m - b).abs() < 0.05, "mean {mean:?} against {best:?}");
        }
    }

    #[test]
    fn cross_entropy_respects_the_action_bounds() {
        // The return grows with every action without limit; the best feasible sequence is all
        // ones, which clipping to [-1, 1] makes reachable and never exceedable.
        let settings = CemSettings {
            horizon: 2,
            iterations: 6,
            candidates: 200,
            top_k: 20,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut worst_seen = 0.0f32;
        let mean = cross_entropy(settings, &mut rng, |actions, scores| {
            worst_seen = actions.iter().fold(worst_seen, |w, &x| w.max(x.abs()));
            let n = scores.len();
            let per = actions.len() / n;
            for (c, score) in scores.iter_mut().enumerate() {
                // Candidate c's components, step by step (time-major layout).
                *score = (0..per)
                    .map(|i| {
                        let (k, j) = (i / ACTION_DIM, i % ACTION_DIM);
                        f64::from(actions[(k * n + c) * ACTION_DIM + j])
                    })
                    .sum();
            }
        });
        assert!(worst_seen <= 1.0);
        assert!(mean.iter().all(|&m| m > 0.95), "{mean:?}");
    }
}
