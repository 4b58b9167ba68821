//! What a transition of this task can hold, worked out from the config, so a learner refuses
//! anything else before it reaches a replay (a reward of 1e30 once turned every loss to NaN).
//!
//! - Reward: the task reward of one step is (d_{t-1} - max(d_t, d_target)) / (D_0 - d_target);
//!   both distances are at most 2 x reach (hand and target both lie within reach of the base)
//!   and D_0 >= 2 d_target (targets start at least that far away), so
//!   |r_task| <= 2 reach / d_target; each cost is in [0, 1], so the costs take at most
//!   sum w. The bound is the sum of the two.
//! - Observation (`env::layout`): t/T in [0, 1]; sines and cosines in [-1, 1]; x_ini, x_t and
//!   the target within reach of the base; the previous action in [-1, 1]; velocities finite.
//!
//! Every bound has a relative slack of 1e-3 for float rounding.

use crate::config::EnvConfig;
use crate::costs::CostWeights;
use crate::env::{layout, OBS_DIM};

const SLACK: f64 = 1e-3;

/// The largest values a transition of one run can hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionBounds {
    /// |reward| at most this.
    pub reward: f32,
    /// |x_ini|, |x_t| and |target| at most this (m).
    pub reach: f32,
}

impl TransitionBounds {
    pub fn new(env: &EnvConfig, costs: &CostWeights) -> Self {
        let task = 2.0 * env.reach() / env.target_tolerance;
        let cost: f64 = costs.as_array().iter().sum();
        Self {
            reward: ((task + cost) * (1.0 + SLACK)) as f32,
            reach: (env.reach() * (1.0 + SLACK)) as f32,
        }
    }

    /// `Err` with what is out of range.
    pub fn check_reward(&self, reward: f32) -> Result<(), String> {
        if reward.abs() <= self.reward {
            Ok(())
        } else {
            Err(format!(
                "reward {reward} beyond the task's bound of {}",
                self.reward
            ))
        }
    }

    /// `Err` naming the first observation component out of its range.
    pub fn check_observation(&self, obs: &[f32]) -> Result<(), String> {
        if obs.len() != OBS_DIM || obs.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "an observation of {} values, not all finite",
                obs.len()
            ));
        }
        let unit = 1.0 + SLACK as f32;
        let t = obs[layout::TIME_FRACTION];
        if !(-(SLACK as f32)..=unit).contains(&t) {
            return Err(format!("t/T = {t} outside [0, 1]"));
        }
        let bounded = |range: std::ops::Range<usize>, what: &str| match range
            .clone()
            .find(|&i| obs[i].abs() > unit)
        {
            Some(i) => Err(format!("{what} [{i}] = {} outside [-1, 1]", obs[i])),
            None => Ok(()),
        };
        bounded(1..layout::JOINT_VELOCITIES.start, "sin/cos")?;
        bounded(layout::TARGET.end..OBS_DIM, "previous action")?;
        for (range, what) in [
            (layout::X_INI, "x_ini"),
            (layout::X, "x_t"),
            (layout::TARGET, "target"),
        ] {
            let [x, y] = [obs[range.start], obs[range.start + 1]];
            if x.hypot(y) > self.reach {
                return Err(format!(
                    "{what} = ({x}, {y}) beyond the arm's reach of {} m",
                    self.reach
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::ReachEnv;
    use crate::policy::{Policy, RandomPolicy};

    #[test]
    fn the_default_bounds_follow_from_reach_and_tolerance() {
        let b = TransitionBounds::new(&EnvConfig::default(), &CostWeights::default());
        // 2 x 1.0 m / 0.05 m = 40, with 0.1% slack.
        assert!((b.reward - 40.04).abs() < 1e-4, "{b:?}");
        let with_costs = CostWeights::parse("energy=0.5,smoothness=2").unwrap();
        let b = TransitionBounds::new(&EnvConfig::default(), &with_costs);
        assert!((b.reward - 42.5425).abs() < 1e-3, "{b:?}");
    }

    #[test]
    fn real_transitions_pass_and_forged_ones_do_not() {
        let env_cfg = EnvConfig::default();
        let costs = CostWeights::parse("energy=1,directness=1").unwrap();
        let bounds = TransitionBounds::new(&env_cfg, &costs);
        let mut env = ReachEnv::new(env_cfg, costs);
        let mut policy = RandomPolicy::new(3);
        for episode in 0..20 {
            let (mut obs, _) = env.reset(episode);
            loop {
                let step = env.step(&policy.act(&obs)).unwrap();
                bounds.check_observation(&step.obs.to_array()).unwrap();
                bounds.check_reward(step.reward as f32).unwrap();
                obs = step.obs;
                if step.terminated || step.truncated {
                    break;
                }
            }
        }
        assert!(bounds.check_reward(1e30).is_err());
        let mut forged = obs_of(&mut ReachEnv::new(
            EnvConfig::default(),
            CostWeights::default(),
        ));
        forged[layout::X.start] = 10.0;
        let err = bounds.check_observation(&forged).unwrap_err();
        assert!(err.contains("x_t"), "{err}");
        let mut forged = obs_of(&mut ReachEnv::new(
            EnvConfig::default(),
            CostWeights::default(),
        ));
        forged[OBS_DIM - 1] = 3.0;
        assert!(bounds
            .check_observation(&forged)
            .unwrap_err()
            .contains("previous action"));
    }

    fn obs_of(env: &mut ReachEnv) -> [f32; OBS_DIM] {
        env.reset(0).0.to_array()
    }
}
