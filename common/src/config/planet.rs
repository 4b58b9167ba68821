//! PlaNet's configuration, `[planet]`, in four sections: the world model (`[planet.model]`),
//! its training (`[planet.train]`), the planner's search (`[planet.search]`) and how a plan is
//! scored (`[planet.objective]`). Until config version 3 the 36 fields stood flat in
//! `[planet]`; a config that names them so is read with each moved to its section
//! ([`super::saved::MOVES`]).

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// PlaNet (Hafner et al., 2019) on state observations, as SPEC.md sizes it: a recurrent
/// state-space model (deterministic GRU state, stochastic Gaussian state, 2-layer MLPs) trained
/// on the task reward only, and CEM planning over it with the costs added at decision time.
/// Defaults are the paper's unless said otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PlanetConfig {
    /// The world model and its loss.
    pub model: ModelConfig,
    /// The model's training and the data collection that feeds it.
    pub train: ModelTrainConfig,
    /// The planner's search.
    pub search: SearchConfig,
    /// How a plan is scored.
    pub objective: ObjectiveConfig,
}

/// `[planet.model]`: the recurrent state-space model and what its loss weighs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Size of the deterministic (GRU) state. Default `200`.
    pub deterministic: usize,
    /// Size of the stochastic state. Default `30`.
    pub stochastic: usize,
    /// Hidden units of every 2-layer MLP (encoder, prior, posterior, decoders). Default `200`.
    pub hidden: usize,
    /// Lower bound of the stochastic state's standard deviation. Default `0.1`.
    pub min_std: f64,
    /// Free nats: the KL term of a step counts only above this. Default `3.0`.
    pub free_nats: f64,
    /// Weight of the KL term. Default `1.0`.
    pub kl_scale: f64,
    /// The reward decoder learns `reward_scale * r_task` and the planner divides it back out.
    /// Default `10.0` (not in the paper): a step's task reward is about 0.03 (an episode's
    /// sums to 1), so unscaled its squared error would be ~1e-4 beside the observation's ~1
    /// and the model would learn it last.
    pub reward_scale: f64,
    /// A learned value of the task's discounted return, V(h, z), added at the end of every
    /// plan that has not reached the target in imagination: a plan scores
    /// sum_k discount^k r_k + discount^horizon V(h_H, z_H). The value head (a 2-layer MLP
    /// on the model's features, its gradient kept out of the model) is trained with the model
    /// on the replay's real rewards, by lambda-returns over each chunk (`value_lambda`), a
    /// frame at the target or at the time limit counting nothing after it. It lets a short
    /// horizon see past a detour: without it a plan is scored only on the progress it makes in
    /// `horizon` steps, and an arm folded against a joint limit short of the target finds no
    /// plan that makes any. Default `false`: trained and evaluated on three seeds it planned
    /// worse, its value too noisy to rank 8-step plans by (7.8 velocity peaks against 3.9 on
    /// the same models; docs/results.md, "Where the long reaches come from"). The value head
    /// is part of the model: a model trained without it cannot plan with it.
    pub terminal_value: bool,
    /// The lambda of the value head's lambda-returns, in [0, 1]: 0 is one-step TD, 1 the
    /// chunk's discounted rewards to its end (bootstrapped there). Default `0.95`.
    pub value_lambda: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            deterministic: 200,
            stochastic: 30,
            hidden: 200,
            min_std: 0.1,
            free_nats: 3.0,
            kl_scale: 1.0,
            reward_scale: 10.0,
            terminal_value: false,
            value_lambda: 0.95,
        }
    }
}

/// `[planet.train]`: how the model is trained: its batches, its optimiser, its replay and the
/// data collection that feeds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelTrainConfig {
    /// Sequences per training batch. Default `50`.
    pub batch_size: usize,
    /// Steps per training sequence; shorter episodes are padded and masked. Default `25`
    /// (the paper: 50).
    pub chunk_length: usize,
    /// Adam learning rate. Default `1e-3`.
    pub lr: f64,
    /// The last this fraction of the run's training steps (`train.steps` past
    /// `learning_starts`, times `update_to_data_ratio`) decays the learning rate linearly
    /// toward zero, so the exported model is made by small steps. In [0, 1]. Default `0.2`
    /// (the paper: `0`, a constant rate): at a constant rate two of 20 runs ended inside a
    /// passing break of the model (22% and 12%); with the decay none of eight broke, and they
    /// ended at 91-100%, as often at 95% as at the constant rate (docs/results.md, "The
    /// learning rate decayed at the end"). A run resumed for more steps decays toward its
    /// new end, from a rate that is whole again where that end is far enough.
    pub lr_decay_fraction: f64,
    /// Threads a model training step splits its batch over: each computes the loss and the
    /// gradient of its share of the sequences on its own copy of the model, and the
    /// gradients are summed, so the step is the one-thread step up to the order of the float
    /// sums. The frame-by-frame recursion is a long chain of small ops that one intra-op
    /// pool cannot spread (`train.torch_threads = 2` does not help), and this can: two
    /// threads train 1.47x as many steps a second as one on 2 cores here (docs/benchmarks.md),
    /// and a default run alone takes a fifth less time (752 s against 962 s; docs/results.md,
    /// "Three thousand more steps"). Keep `train.torch_threads` at 1 beside it: two of each
    /// run at 0.61x of two threads alone. On a GPU give 1. At least 1 and at most
    /// `batch_size`. Default `2` (the paper: one).
    pub threads: usize,
    /// Adam epsilon. Default `1e-4`.
    pub adam_eps: f64,
    /// Gradients are rescaled to at most this global norm. Default `1000`.
    pub grad_clip: f64,
    /// Transitions collected with uniform random actions before training starts (the paper
    /// seeds with 5 random episodes). Default `2000` (27 episodes of at most 75 steps).
    pub learning_starts: u64,
    /// Model training steps per received transition. Default `0.5` (the paper: 0.1, 100 steps
    /// per 1000 environment steps).
    pub update_to_data_ratio: f64,
    /// Transitions the sequence replay keeps (oldest episodes go first). Default `500000`.
    pub replay_capacity: usize,
    /// Model weights are published every this many training steps. Default `50`.
    pub weight_publish_period: u64,
    /// Standard deviation of the Gaussian noise added to the planned action while collecting
    /// data (not while evaluating). Default `0.5` (the paper: 0.3): with plans that end at the
    /// target the collected reaches are direct, and more noise keeps the model's data broad
    /// (one seed each at 15k steps: 69% and 12% with 0.3, 94-97% with 0.5).
    pub exploration_noise: f64,
}

impl Default for ModelTrainConfig {
    fn default() -> Self {
        Self {
            batch_size: 50,
            chunk_length: 25,
            lr: 1e-3,
            lr_decay_fraction: 0.2,
            threads: 2,
            adam_eps: 1e-4,
            grad_clip: 1000.0,
            learning_starts: 2_000,
            update_to_data_ratio: 0.5,
            replay_capacity: 500_000,
            weight_publish_period: 50,
            exploration_noise: 0.5,
        }
    }
}

/// `[planet.search]`: the planner's search over action sequences at every decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SearchConfig {
    /// The planner: `icem` (the default, Pinneri et al., CoRL 2020: coloured sampling noise,
    /// a warm start from the previous step's plan, elites kept across iterations, a population
    /// that shrinks per iteration, and the best sequence found so far taken) or `cem` (plain
    /// CEM as the paper planned: white noise from N(0, init_std) every step, the final mean's
    /// first action taken; it reads only horizon, iterations, candidates, top_k and
    /// init_std). `--planner paper` sets the paper's CEM: 10 iterations of 1000, top 100,
    /// init_std 1.
    pub planner: PlannerKind,
    /// Imagined steps per candidate action sequence. Default `8` (the paper's: 12). On a
    /// trained model the shorter horizon planned reaches as successful with fewer velocity
    /// peaks: the model's imagination drifts over longer rollouts (docs/results.md, "PlaNet
    /// with iCEM", and the horizon study there).
    pub horizon: usize,
    /// Refinement iterations per action. Default `3` (the paper's CEM: 10).
    pub iterations: usize,
    /// Candidate action sequences of the first iteration (iCEM: each later iteration draws
    /// `population_decay` times fewer, at least `2 top_k`). Default `32` (the paper's CEM:
    /// 1000).
    pub candidates: usize,
    /// The elite: the best candidates the sampling distribution is refitted to. Default `4`
    /// (the paper's CEM: 100).
    pub top_k: usize,
    /// Standard deviation of the sampling distribution at the start of every action's
    /// planning, in units of the action range [-1, 1]. Default `0.5` (the paper's CEM: 1).
    pub init_std: f64,
    /// iCEM: exponent beta of the sampling noise's power spectrum 1/f^beta along the horizon:
    /// 0 is white noise, larger values draw smoother sequences. Default `3.0` (the iCEM
    /// paper's 2 to 3.5), in [0, 5].
    pub noise_beta: f64,
    /// iCEM: each iteration draws this many times fewer candidates than the one before.
    /// Default `1.25`, at least 1.
    pub population_decay: f64,
    /// iCEM: the fraction of the elite carried into the next iteration, and (shifted one step
    /// in time) into the next action's first iteration. Default `0.3`, in [0, 1].
    pub elite_fraction: f64,
    /// iCEM: the sampling distribution moves this fraction of the way less toward the elite's
    /// mean and standard deviation each iteration (0: all the way). Default `0.1`, in [0, 1).
    pub momentum: f64,
    /// iCEM: start each action's mean from the previous action's, shifted one step in time
    /// (the new last step at 0). Default `true`.
    pub warm_start: bool,
    /// iCEM: take the first action of the best sequence scored in any iteration, not of the
    /// final mean. Default `true`.
    pub keep_best: bool,
    /// Control steps each plan is followed before the planner searches again: the first
    /// `replan_every` actions of the chosen sequence are taken one after another (the belief
    /// still filters every observation), then the warm start is shifted by as many steps.
    /// Default `1` (the paper: replan every step), in [1, horizon]. `2` halves the searches
    /// per action; trained and evaluated on three seeds it neither lowered the velocity
    /// peaks nor cost success (docs/results.md, "Following each plan for two steps").
    pub replan_every: usize,
}

impl Default for SearchConfig {
    fn default() -> Self {
        Self {
            planner: PlannerKind::Icem,
            horizon: 8,
            iterations: 3,
            candidates: 32,
            top_k: 4,
            init_std: 0.5,
            noise_beta: 3.0,
            population_decay: 1.25,
            elite_fraction: 0.3,
            momentum: 0.1,
            warm_start: true,
            keep_best: true,
            replan_every: 1,
        }
    }
}

/// `[planet.objective]`: how an imagined plan is scored, beside the costs
/// (`[costs]`) added at decision time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectiveConfig {
    /// Imagined step k's reward and costs count discount^k in a plan's score. Default `0.97`
    /// (the paper: 1): among plans that reach the target within the horizon, the sooner
    /// one scores higher.
    pub discount: f64,
    /// An imagined rollout ends, as the real episode does, at the first step whose decoded
    /// hand is within `env.target_tolerance` of the target: later steps add neither reward
    /// nor cost. Default `true` (the paper: `false`). Without it the telescoping task reward
    /// of a plan depends only on where the hand is at the horizon's end, so every path that
    /// ends there scores the same and the one taken is noise; it also makes decision-time
    /// costs of time (duration) differ between plans. The observation decoder then runs for
    /// every plan (about a fifth more planning time).
    pub imagined_termination: bool,
}

impl Default for ObjectiveConfig {
    fn default() -> Self {
        Self {
            discount: 0.97,
            imagined_termination: true,
        }
    }
}

/// Which planner PlaNet plans with (see [`SearchConfig::planner`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// The improved cross-entropy method (Pinneri et al., 2020).
    #[default]
    Icem,
    /// The plain cross-entropy method, as the paper planned.
    Cem,
}

impl SearchConfig {
    /// Candidates drawn fresh in iteration `i` of a planner's search: iCEM's population,
    /// candidates / population_decay^i, never below 2 top_k (nor above candidates); CEM
    /// draws all of them every iteration.
    pub fn population(&self, i: usize) -> usize {
        match self.planner {
            PlannerKind::Cem => self.candidates,
            PlannerKind::Icem => {
                let shrunk = self.candidates as f64 / self.population_decay.powi(i as i32);
                (shrunk.round() as usize).max((2 * self.top_k).min(self.candidates))
            }
        }
    }

    /// Elite sequences iCEM carries into its next iteration and the next action (the
    /// `elite_fraction` of the top_k); CEM carries none.
    pub fn carried(&self) -> usize {
        match self.planner {
            PlannerKind::Cem => 0,
            PlannerKind::Icem => (self.elite_fraction * self.top_k as f64).round() as usize,
        }
    }
}

impl PlanetConfig {
    /// The planner in one line, for tables, reports and logs: `iCEM 3 x 32 (top 4, std 0.5,
    /// beta 3, decay 1.25, keep 0.3, momentum 0.1), horizon 8, discount 0.97, ends at the
    /// target`, or `CEM 10 x 1000 (top 100, std 1), horizon 12`.
    pub fn planner_label(&self) -> String {
        let s = &self.search;
        match s.planner {
            PlannerKind::Cem => format!(
                "CEM {} x {} (top {}, std {}), horizon {}{}",
                s.iterations,
                s.candidates,
                s.top_k,
                s.init_std,
                s.horizon,
                self.objective_label()
            ),
            PlannerKind::Icem => format!(
                "iCEM {} x {} (top {}, std {}, beta {}, decay {}, keep {}, momentum {}{}{}), \
                 horizon {}{}",
                s.iterations,
                s.candidates,
                s.top_k,
                s.init_std,
                s.noise_beta,
                s.population_decay,
                s.elite_fraction,
                s.momentum,
                if s.warm_start { "" } else { ", no warm start" },
                if s.keep_best { "" } else { ", mean taken" },
                s.horizon,
                self.objective_label()
            ),
        }
    }

    /// How plans are scored and followed, where it differs from the paper's plain sum to the
    /// horizon, replanned every step.
    fn objective_label(&self) -> String {
        let mut parts = Vec::new();
        if self.objective.discount != 1.0 {
            parts.push(format!("discount {}", self.objective.discount));
        }
        if self.objective.imagined_termination {
            parts.push("ends at the target".to_owned());
        }
        if self.search.replan_every > 1 {
            parts.push(format!("replans every {} steps", self.search.replan_every));
        }
        if self.model.terminal_value {
            parts.push("terminal value".to_owned());
        }
        if parts.is_empty() {
            String::new()
        } else {
            format!(", {}", parts.join(", "))
        }
    }

    /// The paper's planner: CEM, 10 iterations of 1000 candidates refitted to the best 100,
    /// from N(0, 1), over 12 steps, the plain sum to the horizon replanned every step, no
    /// learned value (what `--planner paper` sets).
    pub fn use_paper_planner(&mut self) {
        self.search = SearchConfig {
            planner: PlannerKind::Cem,
            horizon: 12,
            iterations: 10,
            candidates: 1000,
            top_k: 100,
            init_std: 1.0,
            replan_every: 1,
            ..self.search.clone()
        };
        self.objective = ObjectiveConfig {
            discount: 1.0,
            imagined_termination: false,
        };
        self.model.terminal_value = false;
    }
}

impl std::str::FromStr for PlannerKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "icem" => Ok(Self::Icem),
            "cem" => Ok(Self::Cem),
            other => Err(Error::Config(format!(
                "planner {other:?}: expected \"icem\" or \"cem\""
            ))),
        }
    }
}
