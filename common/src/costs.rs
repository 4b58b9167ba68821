//! The five human-prior costs (SPEC.md, "The costs"), each in [0, 1], and their weights.
//!
//! The same [`CostTerms::compute`] serves the simulator's reward during training and the
//! planner's imagined steps at decision time: it takes only what a decoded observation and a
//! candidate action hold.

use serde::{Deserialize, Serialize};

use crate::kinematics::{cross2, norm2, sub2};
use crate::loss::loss;
use crate::{Error, Result, N_JOINTS};

/// The names of the costs, in the paper's order.
pub const COST_NAMES: [&str; 5] = [
    "duration",
    "energy",
    "directness",
    "smoothness",
    "continuity",
];

/// The largest weight a cost may have. Each cost is in [0, 1] per step and the task reward
/// sums to 1 over a whole episode, so at w = 100 one step's costs can outweigh the whole task
/// 500 times over (the paper's largest weight is 0.5); beyond it nothing is learnable, and a
/// weight like 1e300 only makes every reward non-finite.
pub const MAX_COST_WEIGHT: f64 = 100.0;

/// Weight of each cost in `r = r_task - sum w * r_cost`. All 0 by default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct CostWeights {
    /// Weight of the duration cost L(t, 0, T).
    pub duration: f64,
    /// Weight of the energy cost L(|a_t|, 0, 1).
    pub energy: f64,
    /// Weight of the directness cost L(dist to direct path, 0, d_target).
    pub directness: f64,
    /// Weight of the smoothness cost L(|v_t - v_{t-1}|, 0, d_velocity).
    pub smoothness: f64,
    /// Weight of the continuity cost L(sum |qdot_t - qdot_{t-1}|, 0, N_joints d_joint), d_joint
    /// being `env.joint_velocity_tolerance`.
    pub continuity: f64,
}

impl CostWeights {
    /// The weights in [`COST_NAMES`] order.
    pub fn as_array(&self) -> [f64; 5] {
        [
            self.duration,
            self.energy,
            self.directness,
            self.smoothness,
            self.continuity,
        ]
    }

    fn slot(&mut self, name: &str) -> Option<&mut f64> {
        Some(match name {
            "duration" => &mut self.duration,
            "energy" => &mut self.energy,
            "directness" => &mut self.directness,
            "smoothness" => &mut self.smoothness,
            "continuity" => &mut self.continuity,
            _ => return None,
        })
    }

    /// Parse `energy=0.1,smoothness=0.5` (the `--costs` flag). Unnamed costs get 0; `none` or
    /// an empty string is the baseline.
    pub fn parse(spec: &str) -> Result<Self> {
        let mut weights = Self::default();
        let spec = spec.trim();
        if spec.is_empty() || spec == "none" {
            return Ok(weights);
        }
        let mut seen: Vec<&str> = Vec::new();
        for item in spec.split(',') {
            let (name, value) = item.split_once('=').ok_or_else(|| {
                Error::Costs(format!("{item:?}: expected NAME=WEIGHT, e.g. energy=0.1"))
            })?;
            let name = name.trim();
            if seen.contains(&name) {
                return Err(Error::Costs(format!(
                    "{name} is given twice; give each cost once"
                )));
            }
            seen.push(name);
            let value: f64 = value.trim().parse().map_err(|_| {
                Error::Costs(format!(
                    "{item:?}: weight {:?} is not a number",
                    value.trim()
                ))
            })?;
            let slot = weights.slot(name).ok_or_else(|| {
                Error::Costs(format!(
                    "unknown cost {name:?}; the costs are {}",
                    COST_NAMES.join(", ")
                ))
            })?;
            *slot = value;
        }
        weights.validate()?;
        Ok(weights)
    }

    /// Every weight finite, non-negative and at most [`MAX_COST_WEIGHT`].
    pub fn validate(&self) -> Result<()> {
        for (name, w) in COST_NAMES.iter().zip(self.as_array()) {
            if !(w.is_finite() && (0.0..=MAX_COST_WEIGHT).contains(&w)) {
                return Err(Error::Costs(format!(
                    "{name} = {w}: a weight must be finite, >= 0 and <= {MAX_COST_WEIGHT}"
                )));
            }
        }
        Ok(())
    }

    /// `energy=0.1,smoothness=0.5`, or `none` for the baseline; parses back with [`Self::parse`].
    pub fn label(&self) -> String {
        let parts: Vec<String> = COST_NAMES
            .iter()
            .zip(self.as_array())
            .filter(|(_, w)| *w != 0.0)
            .map(|(name, w)| format!("{name}={w}"))
            .collect();
        if parts.is_empty() {
            "none".to_owned()
        } else {
            parts.join(",")
        }
    }
}

/// What one step's costs are computed from: the quantities of a (real or decoded) observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostInputs {
    /// Elapsed time since the episode began (s).
    pub elapsed: f64,
    /// Episode length T (s).
    pub horizon: f64,
    /// The action applied in this step, in [-1, 1]^3.
    pub action: [f64; N_JOINTS],
    /// Hand position at the start of the episode (m).
    pub x_ini: [f64; 2],
    /// Hand position after the step (m).
    pub x: [f64; 2],
    /// Target position (m).
    pub target: [f64; 2],
    /// Hand velocity after and before the step (m/s).
    pub v: [f64; 2],
    pub v_prev: [f64; 2],
    /// Joint velocities after and before the step (rad/s).
    pub qdot: [f64; N_JOINTS],
    pub qdot_prev: [f64; N_JOINTS],
    /// d_target (m), d_velocity (m/s) and d_joint (rad/s per joint) from the config.
    pub target_tolerance: f64,
    pub velocity_tolerance: f64,
    pub joint_velocity_tolerance: f64,
}

/// The five unweighted costs of one step, each in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CostTerms {
    pub duration: f64,
    pub energy: f64,
    pub directness: f64,
    pub smoothness: f64,
    pub continuity: f64,
}

/// Perpendicular distance of `x` from the straight line through `x_ini` and `target` (m).
/// `|(x - x_ini) x (target - x_ini)| / |target - x_ini|`; the distance to `x_ini` when the
/// line is degenerate.
pub fn distance_to_direct_path(x: [f64; 2], x_ini: [f64; 2], target: [f64; 2]) -> f64 {
    let d = sub2(target, x_ini);
    let length = norm2(d);
    let r = sub2(x, x_ini);
    if length < 1e-12 {
        norm2(r)
    } else {
        cross2(r, d).abs() / length
    }
}

impl CostTerms {
    /// The costs of SPEC.md for one step.
    pub fn compute(i: &CostInputs) -> Self {
        let action_norm = i.action.iter().map(|a| a * a).sum::<f64>().sqrt();
        let joint_change: f64 = i
            .qdot
            .iter()
            .zip(i.qdot_prev)
            .map(|(q, p)| (q - p).abs())
            .sum();
        Self {
            duration: loss(i.elapsed, 0.0, i.horizon),
            energy: loss(action_norm, 0.0, 1.0),
            directness: loss(
                distance_to_direct_path(i.x, i.x_ini, i.target),
                0.0,
                i.target_tolerance,
            ),
            smoothness: loss(norm2(sub2(i.v, i.v_prev)), 0.0, i.velocity_tolerance),
            continuity: loss(
                joint_change,
                0.0,
                N_JOINTS as f64 * i.joint_velocity_tolerance,
            ),
        }
    }

    /// The terms in [`COST_NAMES`] order.
    pub fn as_array(&self) -> [f64; 5] {
        [
            self.duration,
            self.energy,
            self.directness,
            self.smoothness,
            self.continuity,
        ]
    }

    /// sum_cost w_cost * r_cost.
    pub fn weighted_sum(&self, weights: &CostWeights) -> f64 {
        self.as_array()
            .iter()
            .zip(weights.as_array())
            .map(|(c, w)| c * w)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-built step: half-way through a 2 s episode, action (0.6, 0, 0.8) of norm 1, the
    /// hand 0.01 m off the line from (0, 0) to (1, 0), velocity change (0.03, 0.04) m/s of norm
    /// 0.05, joint velocity changes 0.1 + 0.2 + 0.3 = 0.6 rad/s.
    fn step() -> CostInputs {
        CostInputs {
            elapsed: 1.0,
            horizon: 2.0,
            action: [0.6, 0.0, 0.8],
            x_ini: [0.0, 0.0],
            x: [0.5, 0.01],
            target: [1.0, 0.0],
            v: [0.13, 0.04],
            v_prev: [0.1, 0.0],
            qdot: [1.1, -0.2, 0.0],
            qdot_prev: [1.0, 0.0, 0.3],
            target_tolerance: 0.05,
            velocity_tolerance: 0.1,
            joint_velocity_tolerance: 0.1,
        }
    }

    #[test]
    fn each_cost_on_a_hand_built_step() {
        let c = CostTerms::compute(&step());
        // duration: (1 / 2)^2 = 0.25
        assert!((c.duration - 0.25).abs() < 1e-12, "{c:?}");
        // energy: |a| = 1 = b, so (1 / 1)^2 = 1
        assert!((c.energy - 1.0).abs() < 1e-12, "{c:?}");
        // directness: (0.01 / 0.05)^2 = 0.04
        assert!((c.directness - 0.04).abs() < 1e-12, "{c:?}");
        // smoothness: (0.05 / 0.1)^2 = 0.25
        assert!((c.smoothness - 0.25).abs() < 1e-12, "{c:?}");
        // continuity: (0.6 / (3 * 0.1))^2 = 2^2 > 1, so it saturates at 1
        assert_eq!(c.continuity, 1.0, "{c:?}");
    }

    #[test]
    fn continuity_uses_its_own_joint_scale_not_the_hands() {
        // The same step with d_joint = 0.4 rad/s: (0.6 / (3 * 0.4))^2 = 0.25, inside the
        // quadratic range; the smoothness cost still uses d_velocity = 0.1 (0.25, as above).
        let c = CostTerms::compute(&CostInputs {
            joint_velocity_tolerance: 0.4,
            ..step()
        });
        assert!((c.continuity - 0.25).abs() < 1e-12, "{c:?}");
        assert!((c.smoothness - 0.25).abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn weighted_sum_uses_only_active_costs() {
        let c = CostTerms::compute(&step());
        let w = CostWeights::parse("duration=0.1,directness=0.5").unwrap();
        // 0.1 * 0.25 + 0.5 * 0.04 = 0.045
        assert!((c.weighted_sum(&w) - 0.045).abs() < 1e-12);
    }

    #[test]
    fn cost_specs_refuse_repeats_and_weights_past_the_bound() {
        let err = CostWeights::parse("energy=0.1,energy=0.2").unwrap_err();
        assert!(err.to_string().contains("energy is given twice"), "{err}");
        let err = CostWeights::parse("energy=1e300").unwrap_err();
        assert!(err.to_string().contains("<= 100"), "{err}");
        assert!(CostWeights::parse("energy=100").is_ok());
    }

    #[test]
    fn cost_spec_parses_and_labels_round_trip() {
        let w = CostWeights::parse("energy=0.1, smoothness=0.5").unwrap();
        assert_eq!(w.energy, 0.1);
        assert_eq!(w.smoothness, 0.5);
        assert_eq!(w.duration, 0.0);
        assert_eq!(CostWeights::parse(&w.label()).unwrap(), w);
        assert_eq!(CostWeights::parse("none").unwrap(), CostWeights::default());
    }

    #[test]
    fn bad_cost_specs_say_what_is_wrong() {
        let unknown = CostWeights::parse("enrgy=0.1").unwrap_err().to_string();
        assert!(unknown.contains("unknown cost \"enrgy\""), "{unknown}");
        let nan = CostWeights::parse("energy=NaN").unwrap_err().to_string();
        assert!(nan.contains("finite"), "{nan}");
        let shape = CostWeights::parse("energy").unwrap_err().to_string();
        assert!(shape.contains("NAME=WEIGHT"), "{shape}");
        let negative = CostWeights::parse("energy=-1").unwrap_err().to_string();
        assert!(negative.contains(">= 0"), "{negative}");
    }

    #[test]
    fn distance_to_direct_path_is_perpendicular() {
        // (1, 1) lies on the diagonal y = x; (1, 0) is 1/sqrt(2) from it.
        let d = distance_to_direct_path([1.0, 1.0], [0.0, 0.0], [2.0, 2.0]);
        assert!((d - 0.0).abs() < 1e-12);
        let d = distance_to_direct_path([1.0, 0.0], [0.0, 0.0], [2.0, 2.0]);
        assert!((d - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-12);
    }
}
