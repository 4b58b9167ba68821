//! Decision-time planning: a search over action sequences ([`crate::search`]: iCEM by
//! default, or the paper's CEM) on the world model, with the human-prior costs priced on the
//! model's decoded imagined observations.
//!
//! Per action, candidate sequences of `planet.search.horizon` steps are rolled out all at once from
//! the current belief through the transition and the prior's mean, and each is scored by
//!   sum_k ( dec_r(h_k, z_k) / reward_scale - sum_cost w_cost r_cost(dec_o(h_k, z_k), a_k) )
//! The first action of the chosen sequence is taken (plus `planet.train.exploration_noise` while
//! collecting data), or its first `planet.search.replan_every` actions one per control step before
//! the next search.
//!
//! The costs come from [`CostTerms::compute`], the code the simulator's reward uses, on inputs
//! read from decoded observation vectors by [`cost_inputs_from_vectors`]; x_ini and the target
//! are the real ones (constant in an episode), the elapsed time is the real one plus the
//! imagined steps. The observation decoder runs when some weight is non-zero or
//! `planet.objective.imagined_termination` reads the decoded hand, which ends a plan's score at the
//! first imagined step within the target tolerance (`planet.objective.discount` weighs step k by
//! discount^k). With `planet.model.terminal_value` a plan that has not ended there also scores
//! discount^horizon V(h_H, z_H) / reward_scale, the value head's estimate of the task return
//! after its last step (the costs are priced over the horizon only).
//!
//! The belief of each arm is filtered with the posterior mean: h_t = GRU(h_{t-1}, z_{t-1},
//! a_{t-1}), z_t = mean q(z | h_t, o_t), starting each episode from zeros as the trainer's
//! sequences do.
//!
//! Where planning runs: inside each actor and evaluator, on its own cores. `armprior
//! planbench` puts one action at milliseconds (iCEM) to seconds (the paper's CEM) on one core
//! here, against a Zenoh query round trip of well under a millisecond, so a planning service
//! would not save latency; it would only move the work, and in-process planning scales with
//! the actors.

use armprior_agent::{Agent, Refused, WeightsUpdate};
use armprior_bus::{self as bus, ModelMessage};
use armprior_common::config::EnvConfig;
use armprior_common::costs::{CostTerms, CostWeights};
use armprior_common::env::{cost_inputs_from_vectors, layout, standard_normal};
use armprior_common::kinematics::{Joints, Vec2};
use armprior_common::{Observation, PlanetConfig, PlannerKind, ACTION_DIM, OBS_DIM};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use tch::{nn, Device, Kind, Tensor};

use crate::model::{Rssm, Sizes};
use crate::search::{self, ColouredNoise, PlanMemory};
use crate::trainer::import_tensors;

struct Belief {
    h: Tensor,
    z: Tensor,
    prev_action: Tensor,
    /// iCEM's warm start within the episode.
    plan: PlanMemory,
    /// The chosen sequence's actions still to take before the next search (`replan_every`).
    queued: VecDeque<Joints>,
}

/// What one planning call did, for the benchmark.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PlanStats {
    /// Imagined steps rolled out (sequences scored x horizon).
    pub imagined_steps: u64,
    /// Whether the observation decoder ran (costs active, or the imagined termination).
    pub decoded: bool,
}

/// A planning agent: one world model, a belief per arm, a search per action.
pub struct PlanningAgent {
    env: EnvConfig,
    device: Device,
    /// The planner's settings (the `[planet]` fields after `planner`).
    settings: PlanetConfig,
    noise: ColouredNoise,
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
    /// An agent with an untrained model on `device` (it acts once weights arrive); `explore`
    /// adds the exploration noise (actors), without it the plan is taken as is (evaluators).
    pub fn new(
        planet: &PlanetConfig,
        env: &EnvConfig,
        weights: CostWeights,
        explore: bool,
        device: Device,
    ) -> Self {
        let vs = nn::VarStore::new(device);
        let model = Rssm::new(&vs.root(), Sizes::new(planet));
        Self {
            env: env.clone(),
            device,
            settings: planet.clone(),
            noise: ColouredNoise::new(planet.search.horizon, planet.search.noise_beta),
            reward_scale: planet.model.reward_scale,
            exploration_noise: if explore {
                planet.train.exploration_noise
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
        self.vs.load(path).map_err(|e| {
            let hint = if self.model.sizes.value {
                " (planet.model.terminal_value = true plans with a value head: a model trained \
                 without one has none; set it to false)"
            } else {
                ""
            };
            armprior_common::Error::Weights(format!("{}: {e}{hint}", path.display()))
        })?;
        self.version = Some(version);
        Ok(())
    }

    pub fn settings(&self) -> &PlanetConfig {
        &self.settings
    }

    /// Plans with other settings from the next action on (every arm's warm start dropped).
    /// Only the planner's fields of `settings` are read (`planner` to `terminal_value`);
    /// the model keeps the sizes it was built with, so a model without a value head plans
    /// without one whatever `settings.model.terminal_value` says.
    pub fn set_settings(&mut self, mut settings: PlanetConfig) {
        if settings.model.terminal_value && !self.model.sizes.value {
            tracing::warn!("planet.model.terminal_value ignored: this model has no value head");
            settings.model.terminal_value = false;
        }
        if (settings.search.horizon, settings.search.noise_beta)
            != (self.noise.horizon(), self.settings.search.noise_beta)
        {
            self.noise = ColouredNoise::new(settings.search.horizon, settings.search.noise_beta);
        }
        self.settings = settings;
        for belief in &mut self.beliefs {
            belief.plan = PlanMemory::default();
            belief.queued.clear();
        }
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
        let zeros = |n: i64| Tensor::zeros([1, n], (Kind::Float, self.device));
        Belief {
            h: zeros(s.deterministic),
            z: zeros(s.stochastic),
            prev_action: zeros(s.action),
            plan: PlanMemory::default(),
            queued: VecDeque::new(),
        }
    }

    /// Updates arm `arm`'s belief with `obs` and plans from it: the action before noise.
    pub fn plan(&mut self, arm: usize, obs: &Observation) -> Joints {
        let vector = obs.to_array();
        self.belief(arm);
        let belief = &self.beliefs[arm];
        let (h, z) = tch::no_grad(|| {
            let o = Tensor::from_slice(&vector)
                .view([1, OBS_DIM as i64])
                .to_device(self.device);
            let h = self
                .model
                .deterministic(&belief.h, &belief.z, &belief.prev_action);
            let z = self.model.posterior(&h, &self.model.encode(&o)).mean;
            (h, z)
        });
        let belief = &mut self.beliefs[arm];
        let action = if let Some(next) = belief.queued.pop_front() {
            let keep = self.settings.search.carried();
            belief
                .plan
                .advance(keep, self.settings.search.init_std as f32, &mut self.rng);
            self.last_stats = PlanStats::default();
            next
        } else {
            let elapsed = (obs.time_fraction * f64::from(self.env.episode_steps)).round();
            let chosen = tch::no_grad(|| self.search_from(arm, &h, &z, &vector, obs, elapsed));
            let mut steps = chosen
                .chunks_exact(ACTION_DIM)
                .take(self.settings.search.replan_every)
                .map(|a| std::array::from_fn(|j| f64::from(a[j]).clamp(-1.0, 1.0)));
            let first = steps.next().expect("a plan of at least one step");
            self.beliefs[arm].queued.extend(steps);
            first
        };
        let belief = &mut self.beliefs[arm];
        belief.h = h;
        belief.z = z;
        action
    }

    /// The search from belief (h, z) [1, ..] of arm `arm`; `elapsed` control steps taken so
    /// far: every candidate rolled out through the model at once, scored by predicted reward
    /// minus the decision-time costs. Returns the chosen sequence, `[horizon][ACTION_DIM]`.
    fn search_from(
        &mut self,
        arm: usize,
        h: &Tensor,
        z: &Tensor,
        obs_vector: &[f32; OBS_DIM],
        obs: &Observation,
        elapsed: f64,
    ) -> Vec<f32> {
        let hz = self.settings.search.horizon;
        let a = ACTION_DIM;
        let costs_active = self.weights.as_array().iter().any(|&w| w != 0.0);
        let terminal = self.settings.objective.imagined_termination;
        let discount = self.settings.objective.discount;
        let valued = self.settings.model.terminal_value;
        let (model, env, weights, reward_scale, device) = (
            &self.model,
            &self.env,
            &self.weights,
            self.reward_scale,
            self.device,
        );
        let score = |actions: &[f32], scores: &mut [f64]| {
            let n = scores.len();
            let sequence = Tensor::from_slice(actions)
                .view([hz as i64, n as i64, a as i64])
                .to_device(device);
            let mut h = h.expand([n as i64, -1], false);
            let mut z = z.expand([n as i64, -1], false);
            let mut features = Vec::with_capacity(hz);
            for k in 0..hz {
                h = model.deterministic(&h, &z, &sequence.get(k as i64));
                z = model.prior(&h).mean;
                features.push(Tensor::cat(&[&h, &z], -1));
            }
            // [n] values after the last step, where the plan is valued.
            let values = valued
                .then(|| model.value(&features[hz - 1]))
                .flatten()
                .map(|v| Vec::<f32>::try_from(&v.to_device(Device::Cpu)).expect("float values"));
            let features = Tensor::stack(&features, 0);
            // [hz][n] predicted task rewards, and the decoded observations where the costs or
            // the imagined termination read them.
            let rewards = model.decode_reward(&features).to_device(Device::Cpu);
            let rewards = Vec::<f32>::try_from(&rewards.flatten(0, -1)).expect("float rewards");
            let decoded = (costs_active || terminal).then(|| {
                let decoded = model.decode_obs(&features).to_device(Device::Cpu);
                Vec::<f32>::try_from(&decoded.flatten(0, -1)).expect("floats")
            });
            let frame = |k: usize, c: usize| {
                let decoded = decoded.as_deref().expect("decoded observations");
                &decoded[(k * n + c) * OBS_DIM..(k * n + c + 1) * OBS_DIM]
            };
            for (c, score) in scores.iter_mut().enumerate() {
                let (mut total, mut weight) = (0.0, 1.0);
                let mut ended = false;
                for k in 0..hz {
                    let mut value = f64::from(rewards[k * n + c]) / reward_scale;
                    if costs_active {
                        let prev = if k == 0 {
                            obs_vector.as_slice()
                        } else {
                            frame(k - 1, c)
                        };
                        let at = (k * n + c) * a;
                        let action = std::array::from_fn(|j| f64::from(actions[at + j]));
                        let inputs = cost_inputs_from_vectors(
                            env,
                            elapsed + (k + 1) as f64,
                            action,
                            prev,
                            frame(k, c),
                            obs.x_ini,
                            obs.target,
                        );
                        value -= CostTerms::compute(&inputs).weighted_sum(weights);
                    }
                    total += weight * value;
                    weight *= discount;
                    // The real episode ends on reaching the target: so does the imagined one.
                    if terminal && reached(frame(k, c), obs.target, env.target_tolerance) {
                        ended = true;
                        break;
                    }
                }
                if let (Some(values), false) = (&values, ended) {
                    total += weight * f64::from(values[c]) / reward_scale;
                }
                *score = total;
            }
        };
        let (chosen, stats) = match self.settings.search.planner {
            PlannerKind::Cem => search::cross_entropy(&self.settings.search, &mut self.rng, score),
            PlannerKind::Icem => search::icem(
                &self.settings.search,
                &mut self.beliefs[arm].plan,
                &mut self.noise,
                &mut self.rng,
                score,
            ),
        };
        self.last_stats = PlanStats {
            imagined_steps: (hz * stats.sequences) as u64,
            decoded: costs_active || terminal,
        };
        chosen
    }
}

/// Whether the hand of observation vector `frame` (decoded or real) is within `tolerance` of
/// `target`, the environment's success test.
pub(crate) fn reached(frame: &[f32], target: Vec2, tolerance: f64) -> bool {
    let x = &frame[layout::X];
    let (dx, dy) = (f64::from(x[0]) - target[0], f64::from(x[1]) - target[1]);
    dx.hypot(dy) <= tolerance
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
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ armprior_common::seeds::PLANNER_NOISE);
    }

    fn act(&mut self, arm: usize, obs: &Observation) -> Joints {
        let planned = self.plan(arm, obs);
        let noise = self.exploration_noise;
        let action = planned.map(|a| {
            let x = a + noise * standard_normal(&mut self.rng);
            x.clamp(-1.0, 1.0)
        });
        self.beliefs[arm].prev_action = Tensor::from_slice(&action.map(|a| a as f32))
            .view([1, ACTION_DIM as i64])
            .to_device(self.device);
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
    use armprior_common::ReachEnv;

    #[test]
    fn a_model_without_a_value_head_is_refused_for_terminal_value_plans() {
        let env = EnvConfig::default();
        let plain = PlanetConfig::default();
        let mut valued = PlanetConfig::default();
        valued.model.terminal_value = true;
        let dir = tempfile::tempdir().unwrap();
        // A fresh model trained with `cfg`, saved as a run folder's model file.
        let saved = |cfg: &PlanetConfig, name: &str| {
            let path = dir.path().join(name);
            let trainer = crate::trainer::ModelTrainer::new(cfg, &env, 0, Device::Cpu);
            trainer.save_model(&path).unwrap();
            path
        };
        let agent = |cfg: &PlanetConfig| {
            PlanningAgent::new(cfg, &env, CostWeights::default(), false, Device::Cpu)
        };
        let error = agent(&valued)
            .load_file(&saved(&plain, "plain.safetensors"), 1)
            .unwrap_err()
            .to_string();
        assert!(error.contains("terminal_value"), "{error}");
        // A model with a value head still plans without it when asked to.
        let mut agent = agent(&plain);
        agent
            .load_file(&saved(&valued, "valued.safetensors"), 1)
            .unwrap();
        // And a model without one ignores the setting rather than planning half-valued.
        agent.set_settings(valued);
        assert!(!agent.settings().model.terminal_value);
    }

    #[test]
    fn a_plan_is_followed_for_replan_every_steps_before_the_next_search() {
        // An untrained model: which calls search does not depend on the weights.
        let mut planet = PlanetConfig::default();
        planet.search.replan_every = 3;
        let env = EnvConfig::default();
        let mut agent =
            PlanningAgent::new(&planet, &env, CostWeights::default(), false, Device::Cpu);
        let (obs, _) = ReachEnv::new(env, CostWeights::default()).reset(1);
        agent.reset(0, 1);
        let searched: Vec<bool> = (0..7)
            .map(|_| {
                agent.plan(0, &obs);
                agent.last_stats().imagined_steps > 0
            })
            .collect();
        // Searches at steps 0, 3 and 6; the two actions after each come from its plan.
        assert_eq!(searched, [true, false, false, true, false, false, true]);
        // New settings drop the queued actions: the next call searches.
        agent.plan(0, &obs);
        agent.set_settings(planet);
        agent.plan(0, &obs);
        assert!(agent.last_stats().imagined_steps > 0);
    }
}
