//! Policies that map an observation to an action, and the two reference policies:
//! `random` (uniform actions) and `scripted` (a minimum-jerk straight reach by inverse
//! kinematics, which learns nothing and checks the whole pipeline).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{ControlMode, EnvConfig, ScriptedConfig};
use crate::env::Observation;
use crate::kinematics::{
    dot, hand_jacobian, hand_jacobian_dot_qdot, mass_matrix, norm2, sub2, Joints, Vec2,
};

/// Anything that acts in the reaching environment.
pub trait Policy {
    /// The row label in scorecards.
    fn name(&self) -> String;
    /// Called at the start of every episode with that episode's seed.
    fn reset(&mut self, _seed: u64) {}
    /// The action for `obs`, each component in [-1, 1].
    fn act(&mut self, obs: &Observation) -> Joints;
}

/// Uniform actions in [-1, 1]^3, reproducible from the episode seed.
pub struct RandomPolicy {
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl Policy for RandomPolicy {
    fn name(&self) -> String {
        "random".to_owned()
    }

    fn reset(&mut self, seed: u64) {
        // A stream apart from the environment's, which uses the plain seed.
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ crate::seeds::RANDOM_POLICY);
    }

    fn act(&mut self, _obs: &Observation) -> Joints {
        std::array::from_fn(|_| self.rng.random_range(-1.0..=1.0))
    }
}

/// The scripted reference controller.
///
/// It plans the straight line from x_ini to the target with the minimum-jerk time law
/// s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 (a bell-shaped speed profile), lasting
/// max(min_duration, D / mean_speed), and tracks it with the hand Jacobian's damped
/// pseudo-inverse J+ = J^T (J J^T + lambda^2 I)^-1; the redundant third degree of freedom is
/// pulled toward the home pose in the Jacobian's null space.
/// - velocity mode: qdot = J+ (v_d + k_p (x_d - x)) + (I - J+ J) k_n (q_home - q);
/// - torque mode (computed torque): qddot = J+ (a_d + k_d (v_d - v) + k_p (x_d - x) - Jdot qdot)
///   + (I - J+ J) (k_n (q_home - q) - 2 sqrt(k_n) qdot), and tau = M(q) qddot + b qdot.
///
/// It knows the arm's geometry, masses and damping from the config, as a hand-tuned
/// controller would; it is stateless between steps, reading the time from the observation.
pub struct ScriptedPolicy {
    env: EnvConfig,
    gains: ScriptedConfig,
}

impl ScriptedPolicy {
    pub fn new(env: EnvConfig, gains: ScriptedConfig) -> Self {
        Self { env, gains }
    }

    /// Desired position, velocity and acceleration at time `t` on the minimum-jerk line.
    fn reference(&self, obs: &Observation, t: f64) -> (Vec2, Vec2, Vec2) {
        let delta = sub2(obs.target, obs.x_ini);
        let duration = (norm2(delta) / self.gains.mean_speed).max(self.gains.min_duration);
        let tau = (t / duration).clamp(0.0, 1.0);
        let s = tau.powi(3) * (10.0 - 15.0 * tau + 6.0 * tau * tau);
        let ds = 30.0 * tau * tau * (1.0 - tau).powi(2) / duration;
        let dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / (duration * duration);
        let along = |k: f64, base: Vec2| [base[0] + k * delta[0], base[1] + k * delta[1]];
        (
            along(s, obs.x_ini),
            along(ds, [0.0; 2]),
            along(dds, [0.0; 2]),
        )
    }

    /// Damped pseudo-inverse applied to a task vector, and the null-space projection of a
    /// joint vector.
    fn resolve(&self, q: &Joints, task: Vec2, joint: Joints) -> Joints {
        let jac = hand_jacobian(&self.env.link_lengths, q);
        let lambda2 = self.gains.pseudo_inverse_damping.powi(2);
        // A = J J^T + lambda^2 I (2x2), inverted by hand.
        let a = [
            [dot(&jac[0], &jac[0]) + lambda2, dot(&jac[0], &jac[1])],
            [dot(&jac[1], &jac[0]), dot(&jac[1], &jac[1]) + lambda2],
        ];
        let det = a[0][0] * a[1][1] - a[0][1] * a[1][0];
        let inv = [
            [a[1][1] / det, -a[0][1] / det],
            [-a[1][0] / det, a[0][0] / det],
        ];
        let pinv_times = |w: Vec2| -> Joints {
            let y = [
                inv[0][0] * w[0] + inv[0][1] * w[1],
                inv[1][0] * w[0] + inv[1][1] * w[1],
            ];
            std::array::from_fn(|j| jac[0][j] * y[0] + jac[1][j] * y[1])
        };
        let primary = pinv_times(task);
        // (I - J+ J) joint = joint - J+ (J joint).
        let back = pinv_times([dot(&jac[0], &joint), dot(&jac[1], &joint)]);
        std::array::from_fn(|j| primary[j] + joint[j] - back[j])
    }
}

impl Policy for ScriptedPolicy {
    fn name(&self) -> String {
        "scripted".to_owned()
    }

    fn act(&mut self, obs: &Observation) -> Joints {
        let q = obs.joint_angles;
        let qdot = obs.joint_velocities;
        let t = obs.time_fraction * self.env.episode_duration();
        let home = self.env.home_pose;
        let g = &self.gains;
        let command = match self.env.control {
            ControlMode::Velocity => {
                // Aim at where the line will be at the end of this control period.
                let (x_d, v_d, _) = self.reference(obs, t + self.env.control_period);
                let task = [
                    v_d[0] + g.velocity_position_gain * (x_d[0] - obs.x[0]),
                    v_d[1] + g.velocity_position_gain * (x_d[1] - obs.x[1]),
                ];
                let posture = std::array::from_fn(|j| g.null_space_gain * (home[j] - q[j]));
                let qdot_cmd = self.resolve(&q, task, posture);
                std::array::from_fn(|j| qdot_cmd[j] / self.env.velocity_limits[j])
            }
            ControlMode::Torque => {
                let (x_d, v_d, a_d) = self.reference(obs, t);
                let bias = hand_jacobian_dot_qdot(&self.env.link_lengths, &q, &qdot);
                let task = std::array::from_fn(|r| {
                    a_d[r]
                        + g.torque_damping * (v_d[r] - obs.v[r])
                        + g.torque_stiffness * (x_d[r] - obs.x[r])
                        - bias[r]
                });
                let null_damping = 2.0 * g.null_space_gain.sqrt();
                let posture = std::array::from_fn(|j| {
                    g.null_space_gain * (home[j] - q[j]) - null_damping * qdot[j]
                });
                let qddot = self.resolve(&q, task, posture);
                let m = mass_matrix(&self.env.link_lengths, &self.env.link_masses, &q);
                // In a vertical plane the arm's weight is held as well (zero in a horizontal
                // one).
                let hold = self.env.holding_torques(&q);
                let torque: Joints = std::array::from_fn(|j| {
                    dot(&m[j], &qddot) + self.env.joint_damping[j] * qdot[j] + hold[j]
                });
                std::array::from_fn(|j| torque[j] / self.env.torque_limits[j])
            }
        };
        command.map(|c| {
            if c.is_finite() {
                c.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costs::CostWeights;
    use crate::env::ReachEnv;

    fn episode(cfg: &EnvConfig, policy: &mut dyn Policy, seed: u64) -> (bool, f64) {
        let mut env = ReachEnv::new(cfg.clone(), CostWeights::default());
        let (mut obs, _) = env.reset(seed);
        policy.reset(seed);
        let mut total = 0.0;
        loop {
            let s = env.step(&policy.act(&obs)).unwrap();
            total += s.info.task_reward;
            obs = s.obs;
            if s.terminated || s.truncated {
                return (s.terminated, total);
            }
        }
    }

    #[test]
    fn telescoping_task_reward_sums_to_one_on_success() {
        for control in [ControlMode::Torque, ControlMode::Velocity] {
            let cfg = EnvConfig {
                control,
                ..EnvConfig::default()
            };
            let mut policy = ScriptedPolicy::new(cfg.clone(), ScriptedConfig::default());
            let (success, total) = episode(&cfg, &mut policy, 11);
            assert!(success, "{control}: the scripted reach failed");
            // sum_t (d_{t-1} - max(d_t, d)) = d_0 - d on success, over d_0 - d: exactly 1.
            assert!((total - 1.0).abs() < 1e-9, "{control}: sum = {total}");
        }
    }

    #[test]
    fn the_scripted_reach_holds_the_arms_weight_in_a_vertical_plane() {
        for control in [ControlMode::Torque, ControlMode::Velocity] {
            let cfg = EnvConfig {
                control,
                plane: crate::config::Plane::Vertical,
                torque_limits: [12.0, 5.0, 1.5],
                ..EnvConfig::default()
            };
            cfg.validate().unwrap();
            let mut policy = ScriptedPolicy::new(cfg.clone(), ScriptedConfig::default());
            for seed in 0..8 {
                let (success, _) = episode(&cfg, &mut policy, seed);
                assert!(success, "{control}, seed {seed}: the scripted reach failed");
            }
        }
    }

    #[test]
    fn random_actions_are_in_range_and_reproducible() {
        let obs = *ReachEnv::new(EnvConfig::default(), CostWeights::default()).observation();
        let mut a = RandomPolicy::new(0);
        let mut b = RandomPolicy::new(99);
        a.reset(5);
        b.reset(5);
        for _ in 0..100 {
            let (x, y) = (a.act(&obs), b.act(&obs));
            assert_eq!(x, y);
            assert!(x.iter().all(|v| (-1.0..=1.0).contains(v)));
        }
    }

    #[test]
    fn minimum_jerk_reference_starts_and_ends_at_rest() {
        let cfg = EnvConfig::default();
        let policy = ScriptedPolicy::new(cfg.clone(), ScriptedConfig::default());
        let mut obs = *ReachEnv::new(cfg, CostWeights::default()).observation();
        obs.target = [obs.x_ini[0] + 0.5, obs.x_ini[1]];
        // D = 0.5 m at 0.5 m/s: a 1 s movement, half-way at 0.5 s with peak speed
        // 1.875 * 0.5 = 0.9375 m/s.
        let (x0, v0, _) = policy.reference(&obs, 0.0);
        let (xm, vm, am) = policy.reference(&obs, 0.5);
        let (x1, v1, _) = policy.reference(&obs, 1.0);
        assert_eq!(x0, obs.x_ini);
        assert_eq!(v0, [0.0, 0.0]);
        assert!((xm[0] - (obs.x_ini[0] + 0.25)).abs() < 1e-12);
        assert!((vm[0] - 0.9375).abs() < 1e-12 && am[0].abs() < 1e-12);
        assert!((x1[0] - obs.target[0]).abs() < 1e-12 && v1[0].abs() < 1e-12);
    }
}
