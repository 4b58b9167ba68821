//! The one typed configuration: every number the arm, the costs, the metrics and the reference
//! policies use, with its unit and default. Loaded from TOML, overridden from the command line,
//! then checked once by [`Config::validated`], whose [`Validated`] is what the roles take.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::costs::CostWeights;
use crate::{Error, Result, N_JOINTS};

mod memory;
mod planet;
pub mod saved;
mod validate;

pub use memory::MemoryEstimate;
pub use planet::{
    ModelConfig, ModelTrainConfig, ObjectiveConfig, PlanetConfig, PlannerKind, SearchConfig,
};
pub use saved::CONFIG_VERSION;
pub use validate::Validated;

/// The whole configuration. A TOML file may give any subset of sections and fields; the rest
/// keep their defaults. Unknown fields are errors, so a typo never passes silently.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The arm and the reaching task.
    pub env: EnvConfig,
    /// Weights of the human-prior costs in the reward (all 0 by default: the baseline).
    pub costs: CostWeights,
    /// Parameters of the movement metrics.
    pub metrics: MetricsConfig,
    /// Gains of the scripted reference controller.
    pub scripted: ScriptedConfig,
    /// The grid of test targets the evaluator scores on.
    pub eval: EvalConfig,
    /// Soft Actor-Critic hyperparameters.
    pub sac: SacConfig,
    /// PlaNet: the world model, its training, the planner's search and its objective.
    pub planet: PlanetConfig,
    /// The training run: budget, actors, evaluation and checkpoint periods.
    pub train: TrainConfig,
    /// How the roles use the Zenoh bus: batching, flow control, reporting.
    pub bus: BusConfig,
}

/// The plane the arm moves in, which says what gravity does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Plane {
    /// A horizontal plane: gravity acts along the joint axes and does no work, so holding a
    /// pose costs nothing. The default; the paper does not say which plane its arm moved in.
    #[default]
    Horizontal,
    /// A vertical plane, +y up: `env.gravity` pulls every link toward -y, so holding a pose
    /// costs torque and a quicker reach saves energy.
    Vertical,
}

impl std::str::FromStr for Plane {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "horizontal" => Ok(Self::Horizontal),
            "vertical" => Ok(Self::Vertical),
            other => Err(Error::Config(format!(
                "plane {other:?}: expected \"horizontal\" or \"vertical\""
            ))),
        }
    }
}

impl std::fmt::Display for Plane {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Horizontal => "horizontal",
            Self::Vertical => "vertical",
        })
    }
}

/// How actions drive the joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ControlMode {
    /// `a_i * torque_limits[i]` N m at joint i.
    #[default]
    Torque,
    /// `a_i * velocity_limits[i]` rad/s target for joint i's velocity motor.
    Velocity,
}

impl std::str::FromStr for ControlMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "torque" => Ok(Self::Torque),
            "velocity" => Ok(Self::Velocity),
            other => Err(Error::Config(format!(
                "control mode {other:?}: expected \"torque\" or \"velocity\""
            ))),
        }
    }
}

impl std::fmt::Display for ControlMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Torque => "torque",
            Self::Velocity => "velocity",
        })
    }
}

/// The planar 3-DoF arm and the reaching task.
///
/// Defaults and why: the links (0.40, 0.35, 0.25 m; 1.0, 0.7, 0.3 kg) give a 1 m reach with
/// upper-arm, forearm and hand proportions. Joint damping (1.5, 0.75, 0.25 N m s/rad) with
/// torque limits (6, 3, 1) N m caps every joint at 4 rad/s under full torque and gives time
/// constants of 0.03-0.35 s: the arm coasts to a stop instead of swinging forever, which the
/// SPEC's probe found decisive for learnability (zero damping: at most 40% success for SAC).
/// Control at 25 Hz (0.04 s, two 0.02 s physics substeps of one solver iteration) keeps episodes short for RL while
/// leaving the 10 Hz SPARC band below the 12.5 Hz Nyquist frequency. T = 75 steps (3 s) is
/// time for the longest unhurried reach across the workspace (about 1.1 m) and no more.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Torque or velocity control. Default `torque`.
    pub control: ControlMode,
    /// The plane of motion: `horizontal` (gravity does no work) or `vertical` (+y up,
    /// gravity in the plane). Default `horizontal`. A vertical arm must hold its own weight:
    /// with the default links, the outstretched arm needs 8.5, 2.6 and 0.37 N m at its three
    /// joints, above the default shoulder limit of 6 N m, so a vertical config raises
    /// `torque_limits` or lowers `link_masses` (validation says by how much).
    pub plane: Plane,
    /// Gravitational acceleration in a vertical plane (m/s^2). Default `9.81`; unused in a
    /// horizontal one.
    pub gravity: f64,
    /// Link lengths, base to hand (m). Default `[0.40, 0.35, 0.25]`.
    pub link_lengths: [f64; N_JOINTS],
    /// Link masses (kg), each a uniform rod. Default `[1.0, 0.7, 0.3]`.
    pub link_masses: [f64; N_JOINTS],
    /// Radius of each link's capsule collider, used for self-collision (m). Default `0.03`.
    pub link_radius: f64,
    /// Viscous joint damping (N m s/rad). Default `[1.5, 0.75, 0.25]`.
    pub joint_damping: [f64; N_JOINTS],
    /// Joint angle limits, `[lower, upper]` per joint (rad). Default
    /// `[[-pi, pi], [-2.6, 2.6], [-2.6, 2.6]]`.
    pub joint_limits: [[f64; 2]; N_JOINTS],
    /// Torque at action 1 in torque mode, and the velocity motors' torque cap (N m).
    /// Default `[6.0, 3.0, 1.0]`.
    pub torque_limits: [f64; N_JOINTS],
    /// Joint velocity at action 1 in velocity mode (rad/s). Default `[2.5, 3.0, 4.0]`.
    pub velocity_limits: [f64; N_JOINTS],
    /// Damping gain of the velocity motors (1/s); must be far above `substeps / control_period`.
    /// Default `1e5`.
    pub velocity_motor_gain: f64,
    /// Home pose at reset (rad). Default `[0.35, 1.7, 0.6]`: the hand at about (0.0, 0.57) m,
    /// in front of the base, elbow bent.
    pub home_pose: [f64; N_JOINTS],
    /// Standard deviation of Gaussian noise added to the home pose at reset (rad). Default `0`.
    pub home_noise: f64,
    /// Control period: one action is held this long (s). Default `0.04`.
    pub control_period: f64,
    /// Physics steps per control period. Default `2`.
    pub substeps: u32,
    /// Constraint solver iterations per physics step. Default `1`: rapier 0.36 rebuilds the
    /// multibody mass matrix on every iteration, so each one costs a whole step's dynamics;
    /// measured here, 4 iterations ran 2.4x slower for a scripted scorecard whose means moved
    /// by under 4% (the mean distance to the direct path, 6.7 mm against 7.4 mm, by 10%).
    pub solver_iterations: u32,
    /// Episode length T in control steps. Default `75` (3 s).
    pub episode_steps: u32,
    /// Success tolerance d_target on the hand-target distance (m). Default `0.05`.
    pub target_tolerance: f64,
    /// Scale d_velocity of the smoothness cost (m/s). Default `0.2`: a change of the hand's
    /// velocity of 0.2 m/s in one 0.04 s step (5 m/s^2) costs 1.
    pub velocity_tolerance: f64,
    /// Scale of the continuity cost per joint (rad/s): the cost saturates at 1 once the joint
    /// velocities change by `N_joints` times this in one step. Default `0.5`. SPEC.md's
    /// formula uses d_velocity here too, one number in two units; at 0.2 rad/s the cost
    /// saturated on about half of a trained agent's steps, so it had no gradient toward a
    /// smaller change there, and continuity at 0.1 left joint variation where it was (docs/
    /// design.md, "Why the continuity cost has a joint scale of its own"). 0.5 rad/s is 0.2
    /// m/s of the hand at 0.4 m, about the mean lever arm of the three joints at the home
    /// pose; with it continuity=0.1 lowers joint variation from 1.51 to 1.18 (three seeds).
    /// `0.2` gives SPEC.md's cost.
    pub joint_velocity_tolerance: f64,
    /// Inner and outer radius of the target annulus as fractions of the full reach.
    /// Default `[0.25, 0.9]`.
    pub target_radius_fraction: [f64; 2],
    /// Angular range of the targets, counter-clockwise from +x (degrees). Default `[0, 180]`:
    /// the half-annulus in front of the base. Behind the base the straight line from the home
    /// position to a target crosses the unreachable hole round the base, and directness loses
    /// its meaning.
    pub target_angle_deg: [f64; 2],
}

impl Default for EnvConfig {
    fn default() -> Self {
        Self {
            control: ControlMode::Torque,
            plane: Plane::Horizontal,
            gravity: 9.81,
            link_lengths: [0.40, 0.35, 0.25],
            link_masses: [1.0, 0.7, 0.3],
            link_radius: 0.03,
            joint_damping: [1.5, 0.75, 0.25],
            joint_limits: [[-PI, PI], [-2.6, 2.6], [-2.6, 2.6]],
            torque_limits: [6.0, 3.0, 1.0],
            velocity_limits: [2.5, 3.0, 4.0],
            velocity_motor_gain: 1e5,
            home_pose: [0.35, 1.7, 0.6],
            home_noise: 0.0,
            control_period: 0.04,
            substeps: 2,
            solver_iterations: 1,
            episode_steps: 75,
            target_tolerance: 0.05,
            velocity_tolerance: 0.2,
            joint_velocity_tolerance: 0.5,
            target_radius_fraction: [0.25, 0.9],
            target_angle_deg: [0.0, 180.0],
        }
    }
}

impl EnvConfig {
    /// The joint torques (N m) that hold the arm still at joint angles `q` against gravity:
    /// zero in a horizontal plane. In a vertical one joint i carries every link from i on,
    /// each a uniform rod whose weight m_j g acts at its centre c_j, at the horizontal lever
    /// c_j,x - p_i,x from the joint p_i; a positive (counter-clockwise) torque holds a link
    /// that points along +x.
    pub fn holding_torques(&self, q: &[f64; N_JOINTS]) -> [f64; N_JOINTS] {
        if self.plane == Plane::Horizontal {
            return [0.0; N_JOINTS];
        }
        let points = crate::kinematics::joint_positions(&self.link_lengths, q);
        std::array::from_fn(|i| {
            (i..N_JOINTS)
                .map(|j| {
                    let centre_x = (points[j][0] + points[j + 1][0]) / 2.0;
                    self.gravity * self.link_masses[j] * (centre_x - points[i][0])
                })
                .sum()
        })
    }

    /// Full reach: the sum of the link lengths (m).
    pub fn reach(&self) -> f64 {
        self.link_lengths.iter().sum()
    }

    /// Inner and outer radius of the target annulus (m).
    pub fn target_radii(&self) -> [f64; 2] {
        let reach = self.reach();
        [
            self.target_radius_fraction[0] * reach,
            self.target_radius_fraction[1] * reach,
        ]
    }

    /// Episode length T (s).
    pub fn episode_duration(&self) -> f64 {
        f64::from(self.episode_steps) * self.control_period
    }
}

/// Parameters of the movement metrics (SPEC.md, "The metrics").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Movement onset and offset: the first and last sample whose speed reaches this fraction
    /// of the peak speed; velocity peaks are counted between them. Default `0.05`.
    pub movement_threshold: f64,
    /// SPARC cut-off frequency f_c (Hz). Default `10`.
    pub sparc_cutoff_hz: f64,
    /// SPARC amplitude threshold on the normalised spectrum. Default `0.05`.
    pub sparc_amplitude_threshold: f64,
    /// SPARC zero-padding level: nfft = 2^(ceil(log2 N) + level). Default `4`.
    pub sparc_padding_level: u32,
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            movement_threshold: 0.05,
            sparc_cutoff_hz: 10.0,
            sparc_amplitude_threshold: 0.05,
            sparc_padding_level: 4,
        }
    }
}

/// The scripted reference controller: a minimum-jerk straight line in task space, tracked by
/// resolved-rate inverse kinematics (velocity mode) or computed torque (torque mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScriptedConfig {
    /// Mean speed along the line; the movement lasts distance / mean_speed (m/s). Default `0.5`.
    pub mean_speed: f64,
    /// Shortest movement duration (s). Default `0.6`.
    pub min_duration: f64,
    /// Task-space position gain of the velocity-mode tracker (1/s). Default `8`.
    pub velocity_position_gain: f64,
    /// Task-space stiffness of the torque-mode tracker (1/s^2). Default `64` (8 rad/s, critically
    /// damped with the default damping gain).
    pub torque_stiffness: f64,
    /// Task-space damping of the torque-mode tracker (1/s). Default `16`.
    pub torque_damping: f64,
    /// Null-space pull toward the home pose (1/s in velocity mode, 1/s^2 in torque mode).
    /// Default `2`.
    pub null_space_gain: f64,
    /// Damping factor of the damped least-squares pseudo-inverse (m). Default `0.05`.
    pub pseudo_inverse_damping: f64,
}

impl Default for ScriptedConfig {
    fn default() -> Self {
        Self {
            mean_speed: 0.5,
            min_duration: 0.6,
            velocity_position_gain: 8.0,
            torque_stiffness: 64.0,
            torque_damping: 16.0,
            null_space_gain: 2.0,
            pseudo_inverse_damping: 0.05,
        }
    }
}

/// The default grid of test targets: `rings` radii at the centres of equal-width bands of the
/// target annulus, times `sectors` angles at the centres of equal sectors of the target angle
/// range. Default 4 x 8 = 32 targets; a grid target within d_target of the home position is
/// skipped.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    /// Number of radii. Default `4`.
    pub rings: u32,
    /// Number of angles. Default `8`.
    pub sectors: u32,
    /// Explicit targets `[[x, y], ...]` (m); when non-empty they replace the polar grid.
    pub targets: Vec<[f64; 2]>,
    /// Threads `armprior eval` splits the targets over, each with its own copy of the policy
    /// (the episodes are the same for any number). Default `2`, the cores of the machines
    /// this project is measured on; a sweep gives each trial its share of the cores.
    pub workers: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            rings: 4,
            sectors: 8,
            targets: Vec::new(),
            workers: 2,
        }
    }
}

/// The longest n-step return `sac.n_step` may ask for.
pub const MAX_N_STEP: usize = 16;

/// Soft Actor-Critic (Haarnoja et al. 2018, with automatic entropy tuning), as SPEC.md fixes
/// it: actor and twin critics are 2-layer MLPs with ReLU, a tanh-squashed Gaussian policy;
/// `variant` chooses Polyak-averaged target critics (the paper's) or CrossQ's normalised
/// critics without targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Which SAC: `sac`, the paper's (target critics), or `crossq` (batch-renormalised
    /// critics, no targets; its own numbers in `[sac.crossq]`). Default `crossq`: on three
    /// seeds it reached 95% grid success in fewer steps than the paper's SAC and held it to the
    /// end of the budget (README, "Which SAC"); `--sac-variant sac` trains the paper's.
    pub variant: SacVariant,
    /// Hidden units of each of the two layers of every network. Default `128`.
    pub hidden: usize,
    /// Minibatch size. Default `256`.
    pub batch_size: usize,
    /// Adam learning rate of the actor. Default `3e-4`.
    pub actor_lr: f64,
    /// Adam learning rate of the critics. Default `3e-4`.
    pub critic_lr: f64,
    /// Adam learning rate of log(alpha). Default `3e-4`.
    pub alpha_lr: f64,
    /// Initial entropy temperature alpha. Default `0.02`: an episode's task reward sums to 1
    /// over tens of steps (about 0.03 a step), so alpha = 1 would swamp it with entropy bonus
    /// for a long time; at 0.1 the bonus (up to 0.3 a step) still outweighed the task for the
    /// first 8k updates while alpha fell at its learning rate.
    pub initial_alpha: f64,
    /// Target entropy; `None` means -|A| = -3. Default `None`.
    pub target_entropy: Option<f64>,
    /// Discount factor. Default `0.98`: a 50-step horizon for 75-step episodes. With 0.99 the
    /// torque baseline's grid success swung between 47% and 91% from one 10k-step
    /// evaluation to the next past 70k steps; with 0.98 it held 94-97% (README).
    pub gamma: f64,
    /// Factor on the reward inside the learner's Bellman target (Haarnoja et al., 2018).
    /// The task reward sums to 1 over an episode; the scale sets how it weighs against the
    /// entropy bonus while alpha adapts. Default `1.0`.
    pub reward_scale: f64,
    /// Polyak averaging rate of the target critics. Default `0.005`.
    pub tau: f64,
    /// Replay capacity in transitions. Default `300000`.
    pub replay_capacity: usize,
    /// Transitions collected with uniform random actions before learning starts.
    /// Default `2000` (27 episodes of at most 75 steps).
    pub learning_starts: u64,
    /// Gradient updates per received transition. Default `1.0`.
    pub update_to_data_ratio: f64,
    /// The actors' policy weights are refreshed every this many updates. Default `50`.
    pub weight_publish_period: u64,
    /// Bounds of the policy's log standard deviation. Default `[-5, 2]`.
    pub log_std_bounds: [f64; 2],
    /// Steps of reward in each Bellman target: r_t + gamma r_{t+1} + ... + gamma^(n-1)
    /// r_{t+n-1} + gamma^n (min Q - alpha log pi) at s_{t+n}, shorter where the episode ends
    /// first (success, the time limit) or where the replay holds no successor. The entropy
    /// bonus enters only at the bootstrap, and the rewards between are the behaviour
    /// policy's, uncorrected (as in D4PG and Rainbow). Default `1`, the paper's one-step
    /// target; at most [`MAX_N_STEP`].
    pub n_step: usize,
    /// Bootstrap from the last state of an episode cut at T steps. Default `false`, a
    /// deliberate departure from SPEC.md ("only termination stops bootstrapping"): the
    /// observation holds t/T, so the time limit is part of the state and the value after it
    /// is exactly zero (Pardo et al., 2018, "Time Limits in Reinforcement Learning"). When
    /// bootstrapped, the state at t/T = 1, which is never trained on as a state, feeds the
    /// critic its own extrapolation: Q rose to 2-3 against a largest possible return of 1 and
    /// the baseline reached 16-31% grid success in 100k steps, against 56-94% with `false`
    /// (README, "Training results").
    pub bootstrap_truncated: bool,
    /// Rate of a Polyak average of the actor's parameters, taken after every actor update;
    /// when above 0, that average is what actors and evaluators are sent and `policy.json`
    /// holds, so a single update's jitter does not reach the evaluated policy. `0` sends the
    /// actor itself, as the paper's SAC does. Default `0`.
    pub policy_average: f64,
    /// The share of the run's updates (train.steps x sac.update_to_data_ratio) over which the
    /// costs' weight in the learner's Bellman targets ramps linearly from 0 to the run's
    /// `[costs]` weights; from then on the targets are the reward the environment gave. The
    /// learner reprices each sampled transition from its observations
    /// (`env::transition_cost`), so the replay holds one reward and the ramp only scales what
    /// is read from it; actors, evaluators and the logged returns see the full weights
    /// throughout. Learn to reach first, then to reach well: with the full directness cost
    /// from the start (0.1 a step off the line, three times a step's task reward) the agents
    /// learned to creep toward half the targets and ended at 50-100% grid success; ramped over
    /// the first 40%, at 97-100% (README, "The costs at w = 0.1"). Default `0.4`; `0` keeps the
    /// weights fixed from the first update, as the paper trained.
    pub cost_warmup: f64,
    /// Adam's (beta1, beta2) for the actor, the critics and the temperature of the `sac`
    /// variant. Default `[0.9, 0.999]` (PyTorch's, which the paper's SAC used).
    pub adam_betas: [f64; 2],
    /// The `crossq` variant's own settings.
    pub crossq: CrossqConfig,
}

/// Which SAC the learner trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SacVariant {
    /// Soft Actor-Critic as the paper trained it (Haarnoja et al., 2018): twin critics with
    /// Polyak-averaged targets, actor and temperature updated every step.
    Sac,
    /// CrossQ (Bhatt et al., ICLR 2024): no target critics; batch renormalisation before every
    /// critic layer, current and next state-actions through the critics in one joint pass,
    /// the actor and temperature updated every `policy_delay` critic updates.
    #[default]
    Crossq,
}

impl std::str::FromStr for SacVariant {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sac" => Ok(Self::Sac),
            "crossq" => Ok(Self::Crossq),
            other => Err(Error::Config(format!(
                "sac.variant {other:?}: expected \"sac\" (the paper's) or \"crossq\""
            ))),
        }
    }
}

impl std::fmt::Display for SacVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Sac => "sac",
            Self::Crossq => "crossq",
        })
    }
}

/// CrossQ's settings (`sac.variant = "crossq"`); defaults are the CrossQ paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CrossqConfig {
    /// Critic updates per actor and temperature update. Default `3`.
    pub policy_delay: u64,
    /// Adam's (beta1, beta2) for every network and the temperature. Default `[0.5, 0.999]`.
    pub adam_betas: [f64; 2],
    /// Rate at which the running statistics follow the batch's. Default `0.01`.
    pub momentum: f64,
    /// Added to the variance before its square root. Default `0.001`.
    pub eps: f64,
    /// Critic updates of plain batch normalisation before renormalisation starts.
    /// Default `100000`.
    pub warmup_updates: u64,
    /// Renormalisation's clamp on the ratio of batch to running standard deviation, r in
    /// [1/r_max, r_max]. Default `3`.
    pub r_max: f64,
    /// Its clamp on the shift of the mean in running standard deviations, d in [-d_max,
    /// d_max]. Default `5`.
    pub d_max: f64,
}

impl Default for CrossqConfig {
    fn default() -> Self {
        Self {
            policy_delay: 3,
            adam_betas: [0.5, 0.999],
            momentum: 0.01,
            eps: 0.001,
            warmup_updates: 100_000,
            r_max: 3.0,
            d_max: 5.0,
        }
    }
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            hidden: 128,
            batch_size: 256,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            initial_alpha: 0.02,
            target_entropy: None,
            gamma: 0.98,
            reward_scale: 1.0,
            tau: 0.005,
            replay_capacity: 300_000,
            learning_starts: 2_000,
            update_to_data_ratio: 1.0,
            weight_publish_period: 50,
            n_step: 1,
            log_std_bounds: [-5.0, 2.0],
            bootstrap_truncated: false,
            policy_average: 0.0,
            cost_warmup: 0.4,
            adam_betas: [0.9, 0.999],
            crossq: CrossqConfig::default(),
            variant: SacVariant::Crossq,
        }
    }
}

/// The learning algorithm of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    /// Soft Actor-Critic: the costs enter the reward during training.
    #[default]
    Sac,
    /// PlaNet: a world model trained on the task reward, CEM planning with the costs added at
    /// decision time.
    Planet,
}

impl Algo {
    pub fn name(self) -> &'static str {
        match self {
            Self::Sac => "sac",
            Self::Planet => "planet",
        }
    }
}

impl std::str::FromStr for Algo {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "sac" => Ok(Self::Sac),
            "planet" => Ok(Self::Planet),
            other => Err(Error::Config(format!(
                "algorithm {other:?}: expected \"sac\" or \"planet\""
            ))),
        }
    }
}

impl std::fmt::Display for Algo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Where libtorch computes (see [`TrainConfig::device`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    Cpu,
    Cuda,
    #[default]
    Auto,
}

impl std::str::FromStr for DeviceChoice {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            "auto" => Ok(Self::Auto),
            other => Err(Error::Config(format!(
                "device {other:?}: expected \"cpu\", \"cuda\" or \"auto\""
            ))),
        }
    }
}

impl std::fmt::Display for DeviceChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Cpu => "cpu",
            Self::Cuda => "cuda",
            Self::Auto => "auto",
        })
    }
}

/// A training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// `sac` or `planet`. Default `sac`.
    pub algo: Algo,
    /// Environment steps to collect, over all actors. Default `60000` (about 4 minutes here
    /// on one libtorch thread with the default CrossQ).
    pub steps: u64,
    /// Arms simulated in parallel (each its own environment). Default `4`.
    pub actors: usize,
    /// Seed of the run: networks, replay sampling, the actors' episodes. Default `0`.
    pub seed: u64,
    /// Evaluate the deterministic policy on the grid every this many environment steps.
    /// Default `5000`.
    pub eval_period: u64,
    /// Write a learning-curve row to metrics.csv every this many environment steps.
    /// Default `1000`.
    pub log_period: u64,
    /// Intra-op threads of libtorch. Default `1`: on two shared cores one thread was fastest.
    pub torch_threads: i32,
    /// Where libtorch runs the SAC learner, PlaNet's model trainer and its planner: `cpu`,
    /// `cuda` (the first GPU; an error when libtorch cannot use one) or `auto` (the GPU when
    /// libtorch can use one, else the CPU). Default `auto`. The CUDA libraries libtorch
    /// loads come with `./scripts/setup.sh --cuda`; without them `auto` is the CPU.
    pub device: DeviceChoice,
    /// Arms each actor process simulates side by side. Default `1`.
    pub arms_per_actor: usize,
    /// The learner checkpoints (networks, optimisers, counters, replay) every this many
    /// environment steps, and at the end. Default `20000`.
    pub checkpoint_period: u64,
    /// The most memory (MiB) a config may ask for, as [`Config::memory_estimate`] counts it
    /// (replay, inbox, networks with their optimiser state, planning and evaluation
    /// buffers); a config over it is refused before anything is allocated. Default `16384`
    /// (16 GiB, two thirds of this project's 24 GiB machines; the defaults need about 85 MB).
    pub memory_limit_mb: u64,
}

/// How roles use the bus. Defaults keep the learner's update-to-data ratio exact with a
/// policy lag of a few hundred updates, at a message rate Zenoh does not notice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BusConfig {
    /// Transitions per message an actor sends (it also sends at every episode end).
    /// Default `32`.
    pub batch_transitions: usize,
    /// Transitions an actor may have sent that the learner has not acknowledged; beyond it
    /// the actor waits (flow control). Default `256`.
    pub max_in_flight: u64,
    /// Messages a receiver holds between its Zenoh callback and its loop; beyond it, new
    /// samples are dropped and counted. Default `4096`.
    pub inbox_capacity: usize,
    /// Payload bytes the learner's transitions inbox holds; beyond it new samples are
    /// dropped and counted, so a flood of large puts cannot grow the learner's memory.
    /// Default `67108864` (64 MiB: 2.6 times the 4096 largest batches of the defaults).
    pub inbox_bytes: usize,
    /// Seconds between the learner's acknowledgements. Default `0.02`.
    pub progress_period: f64,
    /// Seconds between two live-metrics messages of a role. Default `1.0`.
    pub metrics_period: f64,
    /// Seconds a learner that has finished its budget stays on the bus, holding its final
    /// weights in the late-joiner cache, until an evaluator's scorecard of them arrives: an
    /// evaluator that comes up (or back) after the learner finished still scores the run's
    /// final policy. The learner leaves as soon as that scorecard arrives, on a stop, or
    /// after this long with a warning. Default `300`; `0` leaves at once.
    pub final_scorecard_wait: f64,
}

impl Default for BusConfig {
    fn default() -> Self {
        Self {
            batch_transitions: 32,
            max_in_flight: 256,
            inbox_capacity: 4096,
            inbox_bytes: 64 << 20,
            progress_period: 0.02,
            metrics_period: 1.0,
            final_scorecard_wait: 300.0,
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            algo: Algo::Sac,
            steps: 60_000,
            actors: 4,
            seed: 0,
            eval_period: 5_000,
            log_period: 1_000,
            torch_threads: 1,
            device: DeviceChoice::Auto,
            arms_per_actor: 1,
            checkpoint_period: 20_000,
            memory_limit_mb: 16_384,
        }
    }
}

impl TrainConfig {
    /// The defaults of a run of `algo`. SAC's are [`TrainConfig::default`]; PlaNet's budget is
    /// its own, because each of its environment steps is planned and each is followed by half
    /// a model training step: 18000 steps (about 13 minutes alone on 2 cores here with the
    /// training step on two threads; at 15000, five of eight runs ended at 95% or more, at
    /// 18000 three of three at 100%: docs/results.md, "Three thousand more steps"), one actor
    /// (the model trainer, not collection, sets the pace), an evaluation every 3000 and a
    /// checkpoint every 6000.
    pub fn defaults_for(algo: Algo) -> Self {
        match algo {
            Algo::Sac => Self::default(),
            Algo::Planet => Self {
                algo,
                steps: 18_000,
                actors: 1,
                eval_period: 3_000,
                checkpoint_period: 6_000,
                ..Self::default()
            },
        }
    }
}

/// The `[train]` fields whose default depends on the algorithm ([`TrainConfig::defaults_for`]).
const ALGO_DEFAULTS: [&str; 4] = ["steps", "actors", "eval_period", "checkpoint_period"];

impl Config {
    /// The defaults of a run of `algo` (only `[train]`'s budget differs).
    pub fn defaults_for(algo: Algo) -> Self {
        Self {
            train: TrainConfig::defaults_for(algo),
            ..Self::default()
        }
    }

    /// Parse a TOML document and validate it.
    pub fn from_toml(text: &str) -> Result<Validated<Self>> {
        Self::parse(text, None)?.validated()
    }

    /// Parses a TOML document, not yet validated. A document with `config_version` is a config
    /// armprior saved and is read as [`Config::parse_saved`] reads it. Any other is
    /// hand-written: what it leaves out takes today's defaults, and the `[train]` fields whose
    /// default depends on the algorithm take those of `algo` (a command line's `--algo`) or
    /// else of the document's own `train.algo`.
    pub fn parse(text: &str, algo: Option<Algo>) -> Result<Self> {
        let mut table: toml::Table =
            toml::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
        if table.contains_key(saved::VERSION_KEY) {
            return Self::from_saved(table);
        }
        // A hand-written file may name PlaNet's fields as they were before their sections.
        saved::move_fields(&mut table, 0)?;
        let mut config: Self = toml::Value::Table(table.clone())
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(e.to_string()))?;
        let algo = algo.unwrap_or(config.train.algo);
        let given = table.get("train").and_then(toml::Value::as_table);
        let defaults = TrainConfig::defaults_for(algo);
        for name in ALGO_DEFAULTS {
            if given.is_some_and(|t| t.contains_key(name)) {
                continue;
            }
            let t = &mut config.train;
            match name {
                "steps" => t.steps = defaults.steps,
                "actors" => t.actors = defaults.actors,
                "eval_period" => t.eval_period = defaults.eval_period,
                _ => t.checkpoint_period = defaults.checkpoint_period,
            }
        }
        Ok(config)
    }

    /// Parses a config armprior saved (a run folder's `config.toml`, a trial's, a sweep's
    /// base), not yet validated: one without `config_version` is from a build before
    /// versioning. Fields its build did not have take the values it ran with; any other
    /// missing field is an error naming it ([`saved`]).
    pub fn parse_saved(text: &str) -> Result<Self> {
        let table: toml::Table = toml::from_str(text).map_err(|e| Error::Config(e.to_string()))?;
        Self::from_saved(table)
    }

    /// [`Config::parse_saved`] of a document already parsed into a table (a sweep spec's
    /// `base`; its own `config_version` stays with the table, else it is version 0).
    pub fn from_saved(mut table: toml::Table) -> Result<Self> {
        let version = saved::take_version(&mut table)?;
        saved::migrate(&mut table, version, &Self::whole_table())?;
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(e.to_string()))
    }

    /// Every field of a config, as a table (the list a saved config must hold).
    fn whole_table() -> toml::Table {
        match toml::Value::try_from(Self::default()) {
            Ok(toml::Value::Table(t)) => t,
            _ => unreachable!("a Config serialises to a TOML table"),
        }
    }

    /// This config with the fields a partial TOML document gives replaced (a preset over a
    /// setting, say); fields it leaves out keep this config's values, unlike
    /// [`Config::parse`], whose fields left out take the defaults. Not yet validated.
    pub fn overlay(&self, partial: &str) -> Result<Self> {
        let mut given: toml::Table =
            toml::from_str(partial).map_err(|e| Error::Config(e.to_string()))?;
        if given.contains_key(saved::VERSION_KEY) {
            return Err(Error::Config(format!(
                "an overlay is a partial config; it has no {}",
                saved::VERSION_KEY
            )));
        }
        let toml::Value::Table(mut table) =
            toml::Value::try_from(self).map_err(|e| Error::Config(e.to_string()))?
        else {
            unreachable!("a Config serialises to a TOML table");
        };
        saved::move_fields(&mut given, 0)?;
        merge(&mut table, given);
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| Error::Config(e.to_string()))
    }

    /// [`Config::parse_saved`] of a file armprior wrote (a run folder's `config.toml`).
    pub fn read_saved(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse_saved(&text).map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }

    /// Read, parse and validate a TOML file.
    pub fn load(path: &std::path::Path) -> Result<Validated<Self>> {
        Self::read(path)?
            .validated()
            .map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }

    /// Read and parse a TOML file, not yet validated: for callers that override fields
    /// first and then validate once.
    pub fn read(path: &std::path::Path) -> Result<Self> {
        Self::read_for(path, None)
    }

    /// [`Config::read`] with the algorithm-dependent defaults of `algo` ([`Config::parse`]).
    pub fn read_for(path: &std::path::Path, algo: Option<Algo>) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, algo).map_err(|e| Error::Config(format!("{}: {e}", path.display())))
    }

    /// The fully resolved configuration as TOML, for the run folder: every field, after
    /// `config_version`, so that it is read back with the meaning it has now ([`saved`]).
    pub fn to_toml(&self) -> String {
        format!(
            "{} = {CONFIG_VERSION}\n{}",
            saved::VERSION_KEY,
            toml::to_string_pretty(self).expect("a Config always serialises to TOML")
        )
    }
}

/// `given`'s fields into `table`, section by section.
fn merge(table: &mut toml::Table, given: toml::Table) {
    for (key, value) in given {
        match (table.get_mut(&key), value) {
            (Some(toml::Value::Table(inner)), toml::Value::Table(sub)) => merge(inner, sub),
            (_, value) => {
                table.insert(key, value);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holding_torques_carry_each_links_weight_at_its_lever() {
        let vertical = EnvConfig {
            plane: Plane::Vertical,
            ..EnvConfig::default()
        };
        // Outstretched along +x: the centres at 0.2, 0.575 and 0.875 m from the shoulder,
        // 0.175 and 0.475 m from the elbow, 0.125 m from the wrist.
        let tau = vertical.holding_torques(&[0.0; 3]);
        let expected = [
            9.81 * (1.0 * 0.2 + 0.7 * 0.575 + 0.3 * 0.875),
            9.81 * (0.7 * 0.175 + 0.3 * 0.475),
            9.81 * 0.3 * 0.125,
        ];
        for j in 0..3 {
            assert!((tau[j] - expected[j]).abs() < 1e-12, "{tau:?}");
        }
        assert!((tau[0] - 8.48565).abs() < 1e-9);
        // Pointing straight up, no link has a lever; pointing along -x, the torques turn.
        let up = vertical.holding_torques(&[std::f64::consts::FRAC_PI_2, 0.0, 0.0]);
        assert!(up.iter().all(|t| t.abs() < 1e-12), "{up:?}");
        let back = vertical.holding_torques(&[PI, 0.0, 0.0]);
        assert!((back[0] + expected[0]).abs() < 1e-9, "{back:?}");
        // A horizontal plane holds for free.
        assert_eq!(EnvConfig::default().holding_torques(&[0.0; 3]), [0.0; 3]);
    }

    #[test]
    fn a_vertical_arm_too_weak_to_hold_itself_is_refused_saying_what_it_needs() {
        let weak = EnvConfig {
            plane: Plane::Vertical,
            ..EnvConfig::default()
        };
        let err = weak.validate().unwrap_err().to_string();
        assert!(
            err.contains("needs 8.49 N m at joint 0, above env.torque_limits[0] = 6"),
            "{err}"
        );
        let strong = EnvConfig {
            torque_limits: [12.0, 5.0, 1.5],
            ..weak
        };
        strong.validate().unwrap();
        // The horizontal default needs nothing, and a negative gravity is refused.
        EnvConfig::default().validate().unwrap();
        let err = EnvConfig {
            gravity: -1.0,
            ..EnvConfig::default()
        }
        .validate()
        .unwrap_err()
        .to_string();
        assert!(err.contains("env.gravity = -1"), "{err}");
        assert_eq!("vertical".parse::<Plane>().unwrap(), Plane::Vertical);
        assert!("sideways".parse::<Plane>().is_err());
    }

    #[test]
    fn defaults_validate() {
        Config::default().validated().unwrap();
    }

    #[test]
    fn a_planet_run_takes_planet_budget_defaults_unless_the_file_sets_them() {
        // By the document's algo, and by a command line's --algo over a SAC document.
        let c = Config::parse("[train]\nalgo = \"planet\"\nactors = 3\n", None).unwrap();
        assert_eq!((c.train.steps, c.train.actors), (18_000, 3));
        assert_eq!(
            (c.train.eval_period, c.train.checkpoint_period),
            (3_000, 6_000)
        );
        let c = Config::parse("[train]\nsteps = 900\n", Some(Algo::Planet)).unwrap();
        assert_eq!((c.train.steps, c.train.actors), (900, 1));
        // SAC keeps its own; a fully written run folder's config is read back as written.
        let sac = Config::parse("", None).unwrap();
        assert_eq!(sac.train, TrainConfig::default());
        let planet = Config::defaults_for(Algo::Planet);
        assert_eq!(Config::parse(&planet.to_toml(), None).unwrap(), planet);
    }

    #[test]
    fn partial_toml_keeps_other_defaults() {
        let c = Config::from_toml("[env]\ncontrol = \"velocity\"\nepisode_steps = 50\n").unwrap();
        assert_eq!(c.env.control, ControlMode::Velocity);
        assert_eq!(c.env.episode_steps, 50);
        assert_eq!(c.env.link_lengths, EnvConfig::default().link_lengths);
    }

    #[test]
    fn unknown_field_is_named_in_the_error() {
        let err = Config::from_toml("[env]\nlink_lenghts = [1.0, 1.0, 1.0]\n").unwrap_err();
        assert!(err.to_string().contains("link_lenghts"), "{err}");
    }

    #[test]
    fn negative_mass_is_rejected_with_its_field() {
        let err = Config::from_toml("[env]\nlink_masses = [1.0, -0.7, 0.3]\n").unwrap_err();
        assert!(err.to_string().contains("env.link_masses[1]"), "{err}");
    }

    #[test]
    fn a_joint_velocity_scale_that_is_not_positive_is_rejected_with_its_field() {
        for bad in ["0.0", "-0.5", "nan"] {
            let err = Config::from_toml(&format!("[env]\njoint_velocity_tolerance = {bad}\n"))
                .unwrap_err();
            assert!(
                err.to_string().contains("env.joint_velocity_tolerance"),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn a_final_scorecard_wait_that_is_negative_or_not_finite_is_rejected_with_its_field() {
        for bad in ["-1.0", "nan", "inf"] {
            let err =
                Config::from_toml(&format!("[bus]\nfinal_scorecard_wait = {bad}\n")).unwrap_err();
            assert!(
                err.to_string().contains("bus.final_scorecard_wait"),
                "{bad}: {err}"
            );
        }
        // 0 is allowed: leave at once.
        Config::from_toml("[bus]\nfinal_scorecard_wait = 0.0\n").unwrap();
    }

    #[test]
    fn home_pose_outside_limits_is_rejected() {
        let err = Config::from_toml("[env]\nhome_pose = [0.0, 3.0, 0.0]\n").unwrap_err();
        assert!(err.to_string().contains("env.home_pose[1]"), "{err}");
    }

    #[test]
    fn sac_and_train_sections_are_checked() {
        let err = Config::from_toml("[sac]\ngamma = 1.0\n").unwrap_err();
        assert!(err.to_string().contains("sac.gamma = 1"), "{err}");
        let err =
            Config::from_toml("[sac]\nbatch_size = 512\nreplay_capacity = 100\n").unwrap_err();
        assert!(err.to_string().contains("below sac.batch_size"), "{err}");
        let err = Config::from_toml("[train]\nactors = 0\n").unwrap_err();
        assert!(err.to_string().contains("train.actors = 0"), "{err}");
    }

    #[test]
    fn resolved_config_round_trips_through_toml() {
        let c = Config::default();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap().into_inner(), c);
    }
}
