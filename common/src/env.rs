//! The reaching task on the simulated arm, Gymnasium-style: `reset(seed) -> (obs, info)`,
//! `step(action) -> Step` with `terminated` kept apart from `truncated` and every reward term
//! in the info.
//!
//! ## Observation (21 values, in this order)
//! | index | quantity | unit |
//! |---|---|---|
//! | 0 | normalised time t / T | 1 |
//! | 1-3 | sin q_1, sin q_2, sin q_3 | 1 |
//! | 4-6 | cos q_1, cos q_2, cos q_3 | 1 |
//! | 7-9 | joint velocities qdot_1..3 | rad/s |
//! | 10-11 | x_ini, the hand position at t = 0 | m |
//! | 12-13 | x_t, the hand position | m |
//! | 14-15 | v_t, the hand velocity | m/s |
//! | 16-17 | x_target | m |
//! | 18-20 | the previous action a_{t-1} (zero at reset) | 1 |
//!
//! ## Action
//! Three values in [-1, 1] (clipped), scaled per joint to `env.torque_limits` (N m) in torque
//! mode or `env.velocity_limits` (rad/s) in velocity mode.
//!
//! ## Reward
//! r_t = r_task_t - sum_cost w_cost r_cost_t, with the telescoping task reward
//! r_task_t = (|x_{t-1} - x_target| - max(|x_t - x_target|, d)) / (|x_target - x_ini| - d),
//! which sums to exactly 1 over an episode that ends in success.
//! `terminated` means success (|x_t - x_target| <= d) and is the only end that stops
//! bootstrapping; `truncated` means T steps ran out.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::arm::ArmSim;
use crate::config::EnvConfig;
use crate::costs::{CostInputs, CostTerms, CostWeights};
use crate::kinematics::{hand_position, hand_velocity, norm2, sub2, Joints, Vec2};
use crate::{Error, Result, N_JOINTS};

/// Length of the observation vector.
pub const OBS_DIM: usize = 1 + 3 * N_JOINTS + 4 * 2 + N_JOINTS;
/// Length of the action vector.
pub const ACTION_DIM: usize = N_JOINTS;

/// Where each quantity sits in the observation vector (the table above).
pub mod layout {
    use std::ops::Range;
    pub const TIME_FRACTION: usize = 0;
    pub const JOINT_VELOCITIES: Range<usize> = 7..10;
    pub const X_INI: Range<usize> = 10..12;
    pub const X: Range<usize> = 12..14;
    pub const V: Range<usize> = 14..16;
    pub const TARGET: Range<usize> = 16..18;
}

/// The cost inputs of one step read from observation vectors, real or decoded by a world
/// model: `prev` before the step, `next` after it. The planner prices imagined steps with
/// this; x_ini and the target are passed apart (the planner knows them exactly) and the
/// elapsed time is `elapsed_steps` control periods.
pub fn cost_inputs_from_vectors(
    cfg: &EnvConfig,
    elapsed_steps: f64,
    action: [f64; N_JOINTS],
    prev: &[f32],
    next: &[f32],
    x_ini: Vec2,
    target: Vec2,
) -> CostInputs {
    let pair =
        |v: &[f32], r: std::ops::Range<usize>| [f64::from(v[r.start]), f64::from(v[r.start + 1])];
    let joints =
        |v: &[f32]| std::array::from_fn(|j| f64::from(v[layout::JOINT_VELOCITIES.start + j]));
    CostInputs {
        elapsed: elapsed_steps * cfg.control_period,
        horizon: cfg.episode_duration(),
        action: action.map(|a| a.clamp(-1.0, 1.0)),
        x_ini,
        x: pair(next, layout::X),
        target,
        v: pair(next, layout::V),
        v_prev: pair(prev, layout::V),
        qdot: joints(next),
        qdot_prev: joints(prev),
        target_tolerance: cfg.target_tolerance,
        velocity_tolerance: cfg.velocity_tolerance,
        joint_velocity_tolerance: cfg.joint_velocity_tolerance,
    }
}

/// The weighted cost penalty (sum_cost w_cost r_cost) the environment charged for the step
/// from `obs` to `next_obs` under `action`, read back from the transition's vectors alone (to
/// f32 rounding): every cost is Markov in the observation (SPEC.md), so a learner can reprice
/// the transitions it stores, e.g. with the weights scaled (`sac.cost_warmup`).
pub fn transition_cost(
    cfg: &EnvConfig,
    weights: &CostWeights,
    obs: &[f32],
    action: &[f32],
    next_obs: &[f32],
) -> f64 {
    let pair =
        |v: &[f32], r: std::ops::Range<usize>| [f64::from(v[r.start]), f64::from(v[r.start + 1])];
    // t / T back to the step count t, an integer the f32 fraction rounds to exactly.
    let elapsed_steps =
        (f64::from(next_obs[layout::TIME_FRACTION]) * f64::from(cfg.episode_steps)).round();
    let inputs = cost_inputs_from_vectors(
        cfg,
        elapsed_steps,
        std::array::from_fn(|j| f64::from(action[j])),
        obs,
        next_obs,
        pair(obs, layout::X_INI),
        pair(obs, layout::TARGET),
    );
    CostTerms::compute(&inputs).weighted_sum(weights)
}

/// One observation, with named fields; [`Observation::to_array`] gives the layout above.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Observation {
    /// t / T.
    pub time_fraction: f64,
    /// Joint angles (rad); the vector holds their sines and cosines.
    pub joint_angles: Joints,
    /// Joint velocities (rad/s).
    pub joint_velocities: Joints,
    /// Hand position at t = 0 (m).
    pub x_ini: Vec2,
    /// Hand position (m).
    pub x: Vec2,
    /// Hand velocity (m/s).
    pub v: Vec2,
    /// Target (m).
    pub target: Vec2,
    /// The action applied in the previous step.
    pub prev_action: Joints,
}

impl Observation {
    /// The observation vector in the documented order.
    pub fn to_array(&self) -> [f32; OBS_DIM] {
        let mut out = [0.0f32; OBS_DIM];
        let mut i = 0;
        let mut push = |x: f64| {
            out[i] = x as f32;
            i += 1;
        };
        push(self.time_fraction);
        self.joint_angles.iter().for_each(|q| push(q.sin()));
        self.joint_angles.iter().for_each(|q| push(q.cos()));
        self.joint_velocities.iter().for_each(|&w| push(w));
        for v in [self.x_ini, self.x, self.v, self.target] {
            push(v[0]);
            push(v[1]);
        }
        self.prev_action.iter().for_each(|&a| push(a));
        out
    }
}

/// What `reset` reports beside the observation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ResetInfo {
    /// |x_target - x_ini| (m).
    pub distance: f64,
}

/// Reward terms and status of one step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepInfo {
    /// r_task_t.
    pub task_reward: f64,
    /// Each cost's unweighted value in [0, 1].
    pub costs: CostTerms,
    /// sum_cost w_cost r_cost_t, subtracted from the task reward.
    pub cost_penalty: f64,
    /// |x_t - x_target| (m).
    pub distance: f64,
    /// Steps taken so far in this episode.
    pub elapsed_steps: u32,
}

/// The result of one `step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub obs: Observation,
    /// r_task - sum w r_cost.
    pub reward: f64,
    /// The hand reached the target: the episode ended in success.
    pub terminated: bool,
    /// T steps elapsed without success.
    pub truncated: bool,
    pub info: StepInfo,
}

/// The reaching environment. Deterministic: the same seed and actions give a bit-identical
/// trajectory, because the physics world is rebuilt from the config on every reset.
pub struct ReachEnv {
    cfg: EnvConfig,
    weights: CostWeights,
    sim: ArmSim,
    rng: ChaCha8Rng,
    obs: Observation,
    initial_distance: f64,
    steps: u32,
    done: bool,
}

impl ReachEnv {
    /// An environment with the given arm and cost weights; call `reset` before `step`.
    /// `cfg` is assumed validated ([`crate::Config::validate`]).
    pub fn new(cfg: EnvConfig, weights: CostWeights) -> Self {
        let sim = ArmSim::new(&cfg, &cfg.home_pose);
        let x = hand_position(&cfg.link_lengths, &cfg.home_pose);
        let obs = Observation {
            time_fraction: 0.0,
            joint_angles: cfg.home_pose,
            joint_velocities: [0.0; N_JOINTS],
            x_ini: x,
            x,
            v: [0.0; 2],
            target: x,
            prev_action: [0.0; N_JOINTS],
        };
        Self {
            cfg,
            weights,
            sim,
            rng: ChaCha8Rng::seed_from_u64(0),
            obs,
            initial_distance: 0.0,
            steps: 0,
            done: true,
        }
    }

    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    pub fn cost_weights(&self) -> &CostWeights {
        &self.weights
    }

    /// Replace the cost weights; takes effect from the next step.
    pub fn set_cost_weights(&mut self, weights: CostWeights) {
        self.weights = weights;
    }

    /// Whether `target` is a fair target from `x_ini`: at least 2 d_target away. SPEC.md asks
    /// for at least d_target; twice that keeps the task reward's denominator
    /// |x_target - x_ini| - d_target at least d_target, so no single step's reward explodes.
    pub fn target_is_valid(&self, x_ini: Vec2, target: Vec2) -> bool {
        target.iter().all(|c| c.is_finite())
            && norm2(sub2(target, x_ini)) >= 2.0 * self.cfg.target_tolerance
    }

    /// Start an episode with a target drawn area-uniformly from the target annulus.
    pub fn reset(&mut self, seed: u64) -> (Observation, ResetInfo) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let q0 = self.draw_start_pose();
        let x_ini = hand_position(&self.cfg.link_lengths, &q0);
        let [r_in, r_out] = self.cfg.target_radii();
        let [a0, a1] = self.cfg.target_angle_deg.map(f64::to_radians);
        let target = loop {
            let r = self.rng.random_range(r_in * r_in..=r_out * r_out).sqrt();
            let angle = self.rng.random_range(a0..=a1);
            let target = [r * angle.cos(), r * angle.sin()];
            if self.target_is_valid(x_ini, target) {
                break target;
            }
        };
        self.start(q0, target)
    }

    /// Start an episode toward a given target (the evaluator's grid). The seed drives the
    /// home-pose noise, if any.
    pub fn reset_to(&mut self, seed: u64, target: Vec2) -> Result<(Observation, ResetInfo)> {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let q0 = self.draw_start_pose();
        let x_ini = hand_position(&self.cfg.link_lengths, &q0);
        if !self.target_is_valid(x_ini, target) {
            return Err(Error::Config(format!(
                "target {target:?} is within 2 d_target = {} m of the start {x_ini:?}",
                2.0 * self.cfg.target_tolerance
            )));
        }
        Ok(self.start(q0, target))
    }

    fn draw_start_pose(&mut self) -> Joints {
        let mut q = self.cfg.home_pose;
        if self.cfg.home_noise > 0.0 {
            for (i, qi) in q.iter_mut().enumerate() {
                let [lo, hi] = self.cfg.joint_limits[i];
                *qi = (*qi + self.cfg.home_noise * standard_normal(&mut self.rng)).clamp(lo, hi);
            }
        }
        q
    }

    fn start(&mut self, q0: Joints, target: Vec2) -> (Observation, ResetInfo) {
        self.sim = ArmSim::new(&self.cfg, &q0);
        let x = hand_position(&self.cfg.link_lengths, &q0);
        self.obs = Observation {
            time_fraction: 0.0,
            joint_angles: q0,
            joint_velocities: [0.0; N_JOINTS],
            x_ini: x,
            x,
            v: [0.0; 2],
            target,
            prev_action: [0.0; N_JOINTS],
        };
        self.initial_distance = norm2(sub2(target, x));
        self.steps = 0;
        self.done = false;
        (
            self.obs,
            ResetInfo {
                distance: self.initial_distance,
            },
        )
    }

    /// Apply `action` for one control period.
    pub fn step(&mut self, action: &Joints) -> Result<Step> {
        if self.done {
            return Err(Error::EpisodeOver);
        }
        if action.iter().any(|a| !a.is_finite()) {
            return Err(Error::NonFiniteAction(*action));
        }
        let action = action.map(|a| a.clamp(-1.0, 1.0));
        self.sim.step(&action);
        let (q, qdot) = self.sim.joint_state();
        self.steps += 1;

        let prev = self.obs;
        let lengths = &self.cfg.link_lengths;
        let x = hand_position(lengths, &q);
        let v = hand_velocity(lengths, &q, &qdot);
        let d = self.cfg.target_tolerance;
        let distance = norm2(sub2(x, prev.target));
        let prev_distance = norm2(sub2(prev.x, prev.target));
        let task_reward = (prev_distance - distance.max(d)) / (self.initial_distance - d);

        let dt = self.cfg.control_period;
        let costs = CostTerms::compute(&CostInputs {
            elapsed: f64::from(self.steps) * dt,
            horizon: self.cfg.episode_duration(),
            action,
            x_ini: prev.x_ini,
            x,
            target: prev.target,
            v,
            v_prev: prev.v,
            qdot,
            qdot_prev: prev.joint_velocities,
            target_tolerance: d,
            velocity_tolerance: self.cfg.velocity_tolerance,
            joint_velocity_tolerance: self.cfg.joint_velocity_tolerance,
        });
        let cost_penalty = costs.weighted_sum(&self.weights);

        let terminated = distance <= d;
        let truncated = !terminated && self.steps >= self.cfg.episode_steps;
        self.done = terminated || truncated;
        self.obs = Observation {
            time_fraction: f64::from(self.steps) / f64::from(self.cfg.episode_steps),
            joint_angles: q,
            joint_velocities: qdot,
            x_ini: prev.x_ini,
            x,
            v,
            target: prev.target,
            prev_action: action,
        };
        Ok(Step {
            obs: self.obs,
            reward: task_reward - cost_penalty,
            terminated,
            truncated,
            info: StepInfo {
                task_reward,
                costs,
                cost_penalty,
                distance,
                elapsed_steps: self.steps,
            },
        })
    }

    /// The current observation.
    pub fn observation(&self) -> &Observation {
        &self.obs
    }
}

/// A standard normal draw by Box-Muller (kept here so the core needs no extra crate).
pub fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1], so the log is finite
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ControlMode;

    fn run(env: &mut ReachEnv, seed: u64, actions: impl Fn(u32) -> Joints) -> Vec<Step> {
        env.reset(seed);
        let mut out = Vec::new();
        for t in 0.. {
            let s = env.step(&actions(t)).unwrap();
            out.push(s);
            if s.terminated || s.truncated {
                break;
            }
        }
        out
    }

    /// The planner prices imagined steps from observation vectors; on real vectors that must
    /// give what the environment computed from its physics state (to f32 rounding).
    #[test]
    fn costs_from_observation_vectors_match_the_environment() {
        let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
        let (mut obs, _) = env.reset(5);
        let cfg = EnvConfig::default();
        for t in 0..20u32 {
            let action = [0.8 - 0.1 * f64::from(t), 0.5, -0.7];
            let step = env.step(&action).unwrap();
            let inputs = cost_inputs_from_vectors(
                &cfg,
                f64::from(t + 1),
                action,
                &obs.to_array(),
                &step.obs.to_array(),
                obs.x_ini,
                obs.target,
            );
            let from_vectors = CostTerms::compute(&inputs).as_array();
            for (a, b) in from_vectors.iter().zip(step.info.costs.as_array()) {
                assert!(
                    (a - b).abs() < 1e-5,
                    "step {t}: {from_vectors:?} vs {:?}",
                    step.info.costs
                );
            }
            obs = step.obs;
        }
    }

    /// A learner reprices stored transitions with this: it must give back, from the
    /// transition alone, the penalty the environment charged, with every cost at once and
    /// actions outside [-1, 1] (clipped by both).
    #[test]
    fn transition_cost_gives_back_the_penalty_the_environment_charged() {
        let weights = CostWeights::parse(
            "duration=0.3,energy=0.2,directness=0.5,smoothness=0.1,continuity=0.4",
        )
        .unwrap();
        let cfg = EnvConfig::default();
        let mut env = ReachEnv::new(cfg.clone(), weights);
        let (mut obs, _) = env.reset(7);
        for t in 0..30u32 {
            let action = [1.4 - 0.1 * f64::from(t), -0.3, 0.6];
            let step = env.step(&action).unwrap();
            let action32 = action.map(|a| a as f32);
            let charged = transition_cost(
                &cfg,
                &weights,
                &obs.to_array(),
                &action32,
                &step.obs.to_array(),
            );
            assert!(
                (charged - step.info.cost_penalty).abs() < 1e-5,
                "step {t}: {charged} vs {}",
                step.info.cost_penalty
            );
            // The reward is the task's less this penalty, so r + penalty is the task reward.
            assert!((step.reward + charged - step.info.task_reward).abs() < 1e-5);
            if step.terminated || step.truncated {
                break;
            }
            obs = step.obs;
        }
        assert!(env.steps > 5, "the episode ended at once");
    }

    #[test]
    fn observation_layout_matches_the_table() {
        let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
        let (obs, _) = env.reset(3);
        let a = obs.to_array();
        assert_eq!(a.len(), 21);
        assert_eq!(a[0], 0.0);
        assert_eq!(a[1], (0.35f64).sin() as f32);
        assert_eq!(a[4], (0.35f64).cos() as f32);
        assert_eq!(&a[10..12], &[obs.x_ini[0] as f32, obs.x_ini[1] as f32]);
        assert_eq!(&a[16..18], &[obs.target[0] as f32, obs.target[1] as f32]);
        assert_eq!(&a[18..21], &[0.0; 3]);
    }

    #[test]
    fn targets_lie_in_the_front_half_annulus() {
        let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
        for seed in 0..200 {
            let (obs, info) = env.reset(seed);
            let r = norm2(obs.target);
            // 25% and 90% of the 1.0 m reach.
            assert!((0.25..=0.9).contains(&r), "r = {r}");
            assert!(obs.target[1] >= 0.0);
            assert!(info.distance >= 0.1);
        }
    }

    #[test]
    fn same_seed_and_actions_give_a_bit_identical_trajectory() {
        for control in [ControlMode::Torque, ControlMode::Velocity] {
            let cfg = EnvConfig {
                control,
                ..EnvConfig::default()
            };
            let wiggle = |t: u32| {
                let s = f64::from(t) * 0.3;
                [s.sin(), (1.7 * s).cos(), -(0.5 * s).sin()]
            };
            let a = run(
                &mut ReachEnv::new(cfg.clone(), CostWeights::default()),
                9,
                wiggle,
            );
            let mut env = ReachEnv::new(cfg, CostWeights::default());
            run(&mut env, 1, |_| [0.3, 0.3, 0.3]); // a different episode in between
            let b = run(&mut env, 9, wiggle);
            assert_eq!(a.len(), b.len());
            for (sa, sb) in a.iter().zip(&b) {
                assert_eq!(
                    sa.obs.to_array().map(f32::to_bits),
                    sb.obs.to_array().map(f32::to_bits)
                );
                assert_eq!(sa.reward.to_bits(), sb.reward.to_bits());
            }
        }
    }

    #[test]
    fn home_noise_moves_the_start_reproducibly() {
        let cfg = EnvConfig {
            home_noise: 0.05,
            ..EnvConfig::default()
        };
        // The hand at the home pose: the x_ini of every noise-free episode.
        let home = hand_position(&cfg.link_lengths, &cfg.home_pose);
        let mut env = ReachEnv::new(cfg, CostWeights::default());
        let (a, _) = env.reset(1);
        let (b, _) = env.reset(2);
        let (a_again, _) = env.reset(1);
        assert_eq!(a.x_ini, a_again.x_ini);
        assert_ne!(a.x_ini, b.x_ini);
        assert_ne!(a.x_ini, home);
        // The observation's joint angles are the noisy start pose, and x_ini its hand.
        let lengths = EnvConfig::default().link_lengths;
        assert_eq!(hand_position(&lengths, &a.joint_angles), a.x_ini);
    }

    #[test]
    fn episode_truncates_at_t_and_refuses_further_steps() {
        let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
        let steps = run(&mut env, 4, |_| [0.0; 3]);
        assert_eq!(steps.len(), 75);
        let last = steps.last().unwrap();
        assert!(last.truncated && !last.terminated);
        assert!(matches!(env.step(&[0.0; 3]), Err(Error::EpisodeOver)));
    }

    #[test]
    fn non_finite_action_is_an_error_not_a_panic() {
        let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
        env.reset(0);
        assert!(matches!(
            env.step(&[f64::NAN, 0.0, 0.0]),
            Err(Error::NonFiniteAction(_))
        ));
    }

    #[test]
    fn reward_is_task_minus_weighted_costs() {
        let w = CostWeights::parse("energy=0.1,smoothness=0.5").unwrap();
        let mut env = ReachEnv::new(EnvConfig::default(), w);
        let steps = run(&mut env, 2, |_| [0.5, -0.5, 0.5]);
        for s in &steps {
            let c = s.info.costs;
            let want = s.info.task_reward - 0.1 * c.energy - 0.5 * c.smoothness;
            assert!((s.reward - want).abs() < 1e-12);
            // |a| = sqrt(3 * 0.25) = 0.866, so energy = 0.75 on every step.
            assert!((c.energy - 0.75).abs() < 1e-12);
        }
    }
}
