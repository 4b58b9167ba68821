//! Validation, once: a `validate` per config section whose errors name the field and the
//! accepted range, the cross-section checks, and [`Validated`], the type that says it was done.

use super::{
    BusConfig, Config, CrossqConfig, EnvConfig, EvalConfig, MetricsConfig, ModelConfig,
    ModelTrainConfig, PlanetConfig, SacConfig, SacVariant, ScriptedConfig, SearchConfig,
    TrainConfig, MAX_N_STEP,
};
use crate::{Error, Result};

/// A value that passed its validation. Roles and commands take a `Validated<Config>`, so a
/// config is checked once where it is loaded or resolved, never again downstream. It derefs
/// to the value; change one with [`Validated::into_inner`] and validate the result again.
#[derive(Debug, Clone, PartialEq)]
pub struct Validated<T>(T);

impl<T> Validated<T> {
    pub fn into_inner(self) -> T {
        self.0
    }
}

impl<T> std::ops::Deref for Validated<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl Config {
    /// Checks every section, then what spans sections; the first problem is the error.
    pub fn validated(self) -> Result<Validated<Self>> {
        self.env.validate()?;
        self.costs.validate()?;
        self.metrics.validate()?;
        self.scripted.validate()?;
        self.eval.validate()?;
        self.sac.validate()?;
        self.planet.validate()?;
        self.train.validate()?;
        self.bus.validate()?;
        let estimate = self.memory_estimate();
        let limit = u128::from(self.train.memory_limit_mb) << 20;
        if estimate.total() > limit {
            let mib = |bytes: u128| bytes >> 20;
            return Err(Error::Config(format!(
                "this config needs about {} MiB (replay {}, transitions inbox {}, networks {}, \
                 evaluation trajectories {}), over train.memory_limit_mb = {}: lower the sizes \
                 or raise the limit",
                mib(estimate.total()),
                mib(estimate.replay),
                mib(estimate.inbox),
                mib(estimate.networks),
                mib(estimate.evaluation),
                self.train.memory_limit_mb
            )));
        }
        Ok(Validated(self))
    }
}

impl EnvConfig {
    pub fn validate(&self) -> Result<()> {
        positive_all("env.link_lengths", &self.link_lengths)?;
        positive_all("env.link_masses", &self.link_masses)?;
        positive("env.link_radius", self.link_radius)?;
        non_negative_all("env.joint_damping", &self.joint_damping)?;
        positive_all("env.torque_limits", &self.torque_limits)?;
        positive_all("env.velocity_limits", &self.velocity_limits)?;
        positive("env.velocity_motor_gain", self.velocity_motor_gain)?;
        positive("env.control_period", self.control_period)?;
        non_negative("env.home_noise", self.home_noise)?;
        positive("env.target_tolerance", self.target_tolerance)?;
        positive("env.velocity_tolerance", self.velocity_tolerance)?;
        positive(
            "env.joint_velocity_tolerance",
            self.joint_velocity_tolerance,
        )?;
        at_least_one("env.substeps", self.substeps)?;
        at_least_one("env.solver_iterations", self.solver_iterations)?;
        at_least_one("env.episode_steps", self.episode_steps)?;
        self.validate_gravity()?;
        for (i, (limits, home)) in self.joint_limits.iter().zip(self.home_pose).enumerate() {
            finite(&format!("env.joint_limits[{i}]"), limits)?;
            if limits[0] >= limits[1] {
                return Err(Error::Config(format!(
                    "env.joint_limits[{i}] = {limits:?}: lower must be below upper"
                )));
            }
            if !(limits[0]..=limits[1]).contains(&home) {
                return Err(Error::Config(format!(
                    "env.home_pose[{i}] = {home} lies outside env.joint_limits[{i}] = {limits:?}"
                )));
            }
        }
        let [r_in, r_out] = self.target_radius_fraction;
        if !(r_in > 0.0 && r_in < r_out && r_out <= 1.0) {
            return Err(Error::Config(format!(
                "env.target_radius_fraction = {:?}: need 0 < inner < outer <= 1",
                self.target_radius_fraction
            )));
        }
        let [a0, a1] = self.target_angle_deg;
        if !(a0.is_finite() && a1.is_finite() && a0 < a1 && a1 - a0 <= 360.0) {
            return Err(Error::Config(format!(
                "env.target_angle_deg = {:?}: need finite start < end, at most 360 apart",
                self.target_angle_deg
            )));
        }
        Ok(())
    }
}

impl EnvConfig {
    /// A vertical arm must be able to hold every pose it can reach: the outstretched
    /// horizontal one (q = 0) needs the most torque at every joint.
    fn validate_gravity(&self) -> Result<()> {
        non_negative("env.gravity", self.gravity)?;
        let needed = self.holding_torques(&[0.0; crate::N_JOINTS]);
        for (i, (need, limit)) in needed.iter().zip(self.torque_limits).enumerate() {
            if *need > limit {
                return Err(Error::Config(format!(
                    "env.plane = \"vertical\": holding the arm outstretched needs {need:.2} N m \
                     at joint {i}, above env.torque_limits[{i}] = {limit}; raise \
                     env.torque_limits (the outstretched arm needs {needed:.2?} N m) or lower \
                     env.link_masses"
                )));
            }
        }
        Ok(())
    }
}

impl MetricsConfig {
    pub fn validate(&self) -> Result<()> {
        fraction("metrics.movement_threshold", self.movement_threshold)?;
        fraction(
            "metrics.sparc_amplitude_threshold",
            self.sparc_amplitude_threshold,
        )?;
        positive("metrics.sparc_cutoff_hz", self.sparc_cutoff_hz)?;
        if self.sparc_padding_level > 8 {
            return Err(Error::Config(format!(
                "metrics.sparc_padding_level = {}: need at most 8",
                self.sparc_padding_level
            )));
        }
        Ok(())
    }
}

impl ScriptedConfig {
    pub fn validate(&self) -> Result<()> {
        positive("scripted.mean_speed", self.mean_speed)?;
        positive("scripted.min_duration", self.min_duration)?;
        positive(
            "scripted.velocity_position_gain",
            self.velocity_position_gain,
        )?;
        positive("scripted.torque_stiffness", self.torque_stiffness)?;
        positive("scripted.torque_damping", self.torque_damping)?;
        non_negative("scripted.null_space_gain", self.null_space_gain)?;
        positive(
            "scripted.pseudo_inverse_damping",
            self.pseudo_inverse_damping,
        )
    }
}

impl EvalConfig {
    pub fn validate(&self) -> Result<()> {
        if self.targets.is_empty() {
            at_least_one("eval.rings", self.rings)?;
            at_least_one("eval.sectors", self.sectors)?;
        }
        for (i, t) in self.targets.iter().enumerate() {
            finite(&format!("eval.targets[{i}]"), t)?;
        }
        at_least_one("eval.workers", self.workers as u64)?;
        if self.workers > MAX_THREADS {
            return Err(Error::Config(format!(
                "eval.workers = {}: at most {MAX_THREADS}",
                self.workers
            )));
        }
        Ok(())
    }
}

impl SacConfig {
    pub fn validate(&self) -> Result<()> {
        at_least_one("sac.hidden", self.hidden as u64)?;
        at_least_one("sac.batch_size", self.batch_size as u64)?;
        positive("sac.actor_lr", self.actor_lr)?;
        positive("sac.critic_lr", self.critic_lr)?;
        positive("sac.alpha_lr", self.alpha_lr)?;
        positive("sac.initial_alpha", self.initial_alpha)?;
        positive("sac.reward_scale", self.reward_scale)?;
        positive("sac.update_to_data_ratio", self.update_to_data_ratio)?;
        if let Some(h) = self.target_entropy {
            finite("sac.target_entropy", &[h])?;
        }
        if !(self.gamma > 0.0 && self.gamma < 1.0) {
            return Err(Error::Config(format!(
                "sac.gamma = {}: need 0 < gamma < 1",
                self.gamma
            )));
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return Err(Error::Config(format!(
                "sac.tau = {}: need 0 < tau <= 1",
                self.tau
            )));
        }
        if self.replay_capacity < self.batch_size {
            return Err(Error::Config(format!(
                "sac.replay_capacity = {} is below sac.batch_size = {}",
                self.replay_capacity, self.batch_size
            )));
        }
        at_least_one("sac.weight_publish_period", self.weight_publish_period)?;
        if !(1..=MAX_N_STEP).contains(&self.n_step) {
            return Err(Error::Config(format!(
                "sac.n_step = {}: need 1 (the one-step target) <= n <= {MAX_N_STEP}",
                self.n_step
            )));
        }
        if !(0.0..1.0).contains(&self.cost_warmup) {
            return Err(Error::Config(format!(
                "sac.cost_warmup = {}: the share of the run's updates that ramps the costs in \
                 lies in [0, 1) (0: fixed weights from the start)",
                self.cost_warmup
            )));
        }
        let [lo, hi] = self.log_std_bounds;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(Error::Config(format!(
                "sac.log_std_bounds = {:?}: need finite lower < upper",
                self.log_std_bounds
            )));
        }
        betas("sac.adam_betas", self.adam_betas)?;
        if !(0.0..=1.0).contains(&self.policy_average) {
            return Err(Error::Config(format!(
                "sac.policy_average = {}: need 0 (off) <= rate <= 1",
                self.policy_average
            )));
        }
        if self.batch_size < 2 && self.variant == SacVariant::Crossq {
            return Err(Error::Config(format!(
                "sac.batch_size = {}: crossq's batch normalisation needs at least 2",
                self.batch_size
            )));
        }
        self.crossq.validate()
    }
}

impl CrossqConfig {
    pub fn validate(&self) -> Result<()> {
        at_least_one("sac.crossq.policy_delay", self.policy_delay)?;
        betas("sac.crossq.adam_betas", self.adam_betas)?;
        if !(self.momentum > 0.0 && self.momentum <= 1.0) {
            return Err(Error::Config(format!(
                "sac.crossq.momentum = {}: need 0 < momentum <= 1",
                self.momentum
            )));
        }
        positive("sac.crossq.eps", self.eps)?;
        if !(self.r_max.is_finite() && self.r_max >= 1.0) {
            return Err(Error::Config(format!(
                "sac.crossq.r_max = {}: need a finite value >= 1",
                self.r_max
            )));
        }
        non_negative("sac.crossq.d_max", self.d_max)?;
        Ok(())
    }
}

/// Adam's (beta1, beta2), each in [0, 1).
fn betas(name: &str, b: [f64; 2]) -> Result<()> {
    if b.iter().all(|v| (0.0..1.0).contains(v)) {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {b:?}: need 0 <= beta < 1 for both"
        )))
    }
}

impl PlanetConfig {
    pub fn validate(&self) -> Result<()> {
        self.model.validate()?;
        self.train.validate()?;
        self.search.validate()?;
        in_range(
            "planet.objective.discount",
            self.objective.discount,
            0.0,
            1.0,
        )
    }
}

impl ModelConfig {
    fn validate(&self) -> Result<()> {
        at_least_one("planet.model.deterministic", self.deterministic as u64)?;
        at_least_one("planet.model.stochastic", self.stochastic as u64)?;
        at_least_one("planet.model.hidden", self.hidden as u64)?;
        positive("planet.model.min_std", self.min_std)?;
        non_negative("planet.model.free_nats", self.free_nats)?;
        non_negative("planet.model.kl_scale", self.kl_scale)?;
        positive("planet.model.reward_scale", self.reward_scale)?;
        in_range("planet.model.value_lambda", self.value_lambda, 0.0, 1.0)
    }
}

impl ModelTrainConfig {
    fn validate(&self) -> Result<()> {
        at_least_one("planet.train.batch_size", self.batch_size as u64)?;
        at_least_one("planet.train.chunk_length", self.chunk_length as u64)?;
        positive("planet.train.lr", self.lr)?;
        in_range(
            "planet.train.lr_decay_fraction",
            self.lr_decay_fraction,
            0.0,
            1.0,
        )?;
        at_least_one("planet.train.threads", self.threads as u64)?;
        if self.threads > self.batch_size {
            return Err(Error::Config(format!(
                "planet.train.threads = {}: at most planet.train.batch_size = {} (each thread \
                 takes a share of the batch's sequences)",
                self.threads, self.batch_size
            )));
        }
        positive("planet.train.adam_eps", self.adam_eps)?;
        positive("planet.train.grad_clip", self.grad_clip)?;
        positive(
            "planet.train.update_to_data_ratio",
            self.update_to_data_ratio,
        )?;
        at_least_one("planet.train.replay_capacity", self.replay_capacity as u64)?;
        at_least_one(
            "planet.train.weight_publish_period",
            self.weight_publish_period,
        )?;
        non_negative("planet.train.exploration_noise", self.exploration_noise)
    }
}

impl SearchConfig {
    fn validate(&self) -> Result<()> {
        // Upper bounds keep a typo from asking for hours per action or an allocation that
        // fails: the paper's planner is 12 x 10 x 1000.
        for (name, n, most) in [
            ("planet.search.horizon", self.horizon, 1_000),
            ("planet.search.iterations", self.iterations, 100),
            ("planet.search.candidates", self.candidates, 100_000),
            ("planet.search.top_k", self.top_k, 100_000),
        ] {
            at_least_one(name, n as u64)?;
            if n > most {
                return Err(Error::Config(format!("{name} = {n}: at most {most}")));
            }
        }
        if self.candidates < self.top_k {
            return Err(Error::Config(format!(
                "planet.search.candidates = {} is below planet.search.top_k = {}",
                self.candidates, self.top_k
            )));
        }
        positive("planet.search.init_std", self.init_std)?;
        in_range("planet.search.noise_beta", self.noise_beta, 0.0, 5.0)?;
        in_range(
            "planet.search.population_decay",
            self.population_decay,
            1.0,
            100.0,
        )?;
        in_range(
            "planet.search.elite_fraction",
            self.elite_fraction,
            0.0,
            1.0,
        )?;
        if !(0.0..1.0).contains(&self.momentum) {
            return Err(Error::Config(format!(
                "planet.search.momentum = {}: need 0 <= momentum < 1",
                self.momentum
            )));
        }
        if !(1..=self.horizon).contains(&self.replan_every) {
            return Err(Error::Config(format!(
                "planet.search.replan_every = {}: need 1 <= replan_every <= \
                 planet.search.horizon = {}",
                self.replan_every, self.horizon
            )));
        }
        Ok(())
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<()> {
        at_least_one("train.steps", self.steps)?;
        at_least_one("train.actors", self.actors as u64)?;
        at_least_one("train.eval_period", self.eval_period)?;
        at_least_one("train.log_period", self.log_period)?;
        at_least_one("train.arms_per_actor", self.arms_per_actor as u64)?;
        at_least_one("train.checkpoint_period", self.checkpoint_period)?;
        at_least_one("train.memory_limit_mb", self.memory_limit_mb)?;
        // Each actor is a thread of this process; thousands would only contend (and a
        // failed thread spawn panics). More actors run as `armprior actor` processes.
        for (name, n) in [
            ("train.actors", self.actors),
            ("train.arms_per_actor", self.arms_per_actor),
        ] {
            if n > MAX_THREADS {
                return Err(Error::Config(format!(
                    "{name} = {n}: at most {MAX_THREADS} in one process; run more actors as \
                     `armprior actor` processes"
                )));
            }
        }
        if self.torch_threads < 1 {
            return Err(Error::Config(format!(
                "train.torch_threads = {}: need at least 1",
                self.torch_threads
            )));
        }
        Ok(())
    }
}

impl BusConfig {
    pub fn validate(&self) -> Result<()> {
        at_least_one("bus.batch_transitions", self.batch_transitions as u64)?;
        at_least_one("bus.max_in_flight", self.max_in_flight)?;
        at_least_one("bus.inbox_capacity", self.inbox_capacity as u64)?;
        at_least_one("bus.inbox_bytes", self.inbox_bytes as u64)?;
        positive("bus.progress_period", self.progress_period)?;
        positive("bus.metrics_period", self.metrics_period)?;
        non_negative("bus.final_scorecard_wait", self.final_scorecard_wait)?;
        if self.max_in_flight < self.batch_transitions as u64 {
            return Err(Error::Config(format!(
                "bus.max_in_flight = {} is below bus.batch_transitions = {}: an actor could never send",
                self.max_in_flight, self.batch_transitions
            )));
        }
        Ok(())
    }
}

/// The most actors (threads) and arms per actor one process runs.
const MAX_THREADS: usize = 256;

fn positive(name: &str, x: f64) -> Result<()> {
    if x.is_finite() && x > 0.0 {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {x}: need a finite value > 0"
        )))
    }
}

fn non_negative(name: &str, x: f64) -> Result<()> {
    if x.is_finite() && x >= 0.0 {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {x}: need a finite value >= 0"
        )))
    }
}

fn fraction(name: &str, x: f64) -> Result<()> {
    if x > 0.0 && x < 1.0 {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {x}: need a fraction in (0, 1)"
        )))
    }
}

/// `lo <= x <= hi`, finite.
fn in_range(name: &str, x: f64, lo: f64, hi: f64) -> Result<()> {
    if x.is_finite() && (lo..=hi).contains(&x) {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {x}: need {lo} <= {name} <= {hi}"
        )))
    }
}

fn positive_all(name: &str, xs: &[f64]) -> Result<()> {
    xs.iter()
        .enumerate()
        .try_for_each(|(i, &x)| positive(&format!("{name}[{i}]"), x))
}

fn non_negative_all(name: &str, xs: &[f64]) -> Result<()> {
    xs.iter()
        .enumerate()
        .try_for_each(|(i, &x)| non_negative(&format!("{name}[{i}]"), x))
}

fn finite(name: &str, xs: &[f64]) -> Result<()> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::Config(format!(
            "{name} = {xs:?}: need finite values"
        )))
    }
}

fn at_least_one(name: &str, n: impl Into<u64>) -> Result<()> {
    let n: u64 = n.into();
    if n >= 1 {
        Ok(())
    } else {
        Err(Error::Config(format!("{name} = 0: need at least 1")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_section_names_its_own_field() {
        let bus = BusConfig {
            max_in_flight: 8,
            batch_transitions: 32,
            ..BusConfig::default()
        };
        let err = bus.validate().unwrap_err().to_string();
        assert!(err.contains("bus.max_in_flight = 8"), "{err}");
        let metrics = MetricsConfig {
            movement_threshold: 1.5,
            ..MetricsConfig::default()
        };
        let err = metrics.validate().unwrap_err().to_string();
        assert!(err.contains("metrics.movement_threshold = 1.5"), "{err}");
        let mut planet = PlanetConfig::default();
        (planet.search.candidates, planet.search.top_k) = (5, 10);
        let err = planet.validate().unwrap_err().to_string();
        assert!(err.contains("planet.search.candidates = 5"), "{err}");
    }

    #[test]
    fn the_planner_settings_are_refused_out_of_range_naming_the_field() {
        let refused = |toml: &str, what: &str| {
            let err = Config::from_toml(toml).unwrap_err().to_string();
            assert!(err.contains(what), "{toml}: {err}");
        };
        refused("[planet]\nplanner = \"mppi\"\n", "unknown variant `mppi`");
        // A field named flat, as before its section, is checked under its name today.
        refused("[planet]\nhorizon = 0\n", "planet.search.horizon = 0");
        refused(
            "[planet.train]\nlr_decay_fraction = 1.5\n",
            "planet.train.lr_decay_fraction = 1.5",
        );
        refused(
            "[planet.train]\nlr_decay_fraction = nan\n",
            "planet.train.lr_decay_fraction = NaN",
        );
        refused("[planet.train]\nthreads = 0\n", "planet.train.threads = 0");
        refused(
            "[planet.train]\nbatch_size = 4\nthreads = 5\n",
            "planet.train.threads = 5: at most planet.train.batch_size = 4",
        );
        refused(
            "[planet.search]\nnoise_beta = -0.5\n",
            "planet.search.noise_beta = -0.5",
        );
        refused(
            "[planet.search]\nnoise_beta = nan\n",
            "planet.search.noise_beta = NaN",
        );
        refused(
            "[planet.search]\npopulation_decay = 0.9\n",
            "planet.search.population_decay = 0.9",
        );
        refused(
            "[planet.search]\nelite_fraction = 1.5\n",
            "planet.search.elite_fraction = 1.5",
        );
        refused(
            "[planet.search]\nmomentum = 1.0\n",
            "planet.search.momentum = 1",
        );
        refused(
            "[planet.search]\ninit_std = 0.0\n",
            "planet.search.init_std = 0",
        );
        refused(
            "[planet.search]\nhorizon = 0\n",
            "planet.search.horizon = 0",
        );
        refused(
            "[planet.search]\nreplan_every = 0\n",
            "planet.search.replan_every = 0",
        );
        refused(
            "[planet.model]\nvalue_lambda = 1.5\n",
            "planet.model.value_lambda = 1.5: need 0 <= planet.model.value_lambda <= 1",
        );
        refused(
            "[planet.search]\nhorizon = 8\nreplan_every = 9\n",
            "planet.search.replan_every = 9: need 1 <= replan_every <= planet.search.horizon = 8",
        );
        refused(
            "[planet.search]\nhorizon = 5000\n",
            "planet.search.horizon = 5000: at most 1000",
        );
        refused(
            "[planet.search]\ncandidates = 1000000\ntop_k = 10\n",
            "planet.search.candidates = 1000000: at most 100000",
        );
        refused("[planet.search]\nwarm_start = 1\n", "invalid type");
        refused("[eval]\nworkers = 0\n", "eval.workers = 0");
        refused("[train]\ndevice = \"tpu\"\n", "unknown variant `tpu`");
        // The paper's preset and the iCEM defaults both pass.
        let mut paper = Config::default();
        paper.planet.use_paper_planner();
        paper.validated().unwrap();
    }

    #[test]
    fn the_sac_variant_switches_are_refused_out_of_range_naming_the_field() {
        let refused = |toml: &str, what: &str| {
            let err = Config::from_toml(toml).unwrap_err().to_string();
            assert!(err.contains(what), "{toml}: {err}");
        };
        refused(
            "[sac]\nvariant = \"crossqq\"\n",
            "unknown variant `crossqq`",
        );
        refused("[sac]\npolicy_average = 1.5\n", "sac.policy_average = 1.5");
        refused("[sac]\ncost_warmup = 1.0\n", "sac.cost_warmup = 1");
        refused("[sac]\ncost_warmup = -0.1\n", "sac.cost_warmup = -0.1");
        refused("[sac]\ncost_warmup = nan\n", "sac.cost_warmup = NaN");
        refused("[sac]\nn_step = 0\n", "sac.n_step = 0");
        refused("[sac]\nn_step = 17\n", "sac.n_step = 17: need 1");
        refused(
            "[sac]\nadam_betas = [0.9, 1.0]\n",
            "sac.adam_betas = [0.9, 1.0]",
        );
        refused(
            "[sac.crossq]\npolicy_delay = 0\n",
            "sac.crossq.policy_delay = 0",
        );
        refused("[sac.crossq]\nmomentum = 0.0\n", "sac.crossq.momentum = 0");
        refused("[sac.crossq]\nr_max = 0.5\n", "sac.crossq.r_max = 0.5");
        refused("[sac.crossq]\nd_max = -1.0\n", "sac.crossq.d_max = -1");
        refused("[sac.crossq]\neps = nan\n", "sac.crossq.eps = NaN");
        refused("[sac.crossq]\nwarmup = 5\n", "unknown field `warmup`");
        refused(
            "[sac]\nvariant = \"crossq\"\nbatch_size = 1\n",
            "crossq's batch normalisation needs at least 2",
        );
        let ok = Config::from_toml("[sac]\nvariant = \"crossq\"\npolicy_average = 0.01\n").unwrap();
        assert_eq!(ok.sac.variant, super::SacVariant::Crossq);
        let err = "paper"
            .parse::<super::SacVariant>()
            .unwrap_err()
            .to_string();
        assert!(err.contains("sac.variant \"paper\""), "{err}");
    }

    #[test]
    fn configs_that_crashed_or_hung_are_refused_naming_the_field() {
        let refused = |edit: &dyn Fn(&mut Config), what: &str| {
            let mut c = Config::default();
            edit(&mut c);
            let err = c.validated().unwrap_err().to_string();
            assert!(err.contains(what), "{what}: {err}");
        };
        refused(&|c| c.sac.replay_capacity = 100_000_000_000, "replay");
        refused(
            &|c| c.bus.inbox_capacity = 100_000_000_000,
            "transitions inbox",
        );
        refused(&|c| c.sac.hidden = 1_000_000_000, "networks");
        refused(
            &|c| c.env.episode_steps = 4_000_000_000,
            "evaluation trajectories",
        );
        refused(
            &|c| {
                c.eval.rings = 100_000;
                c.eval.sectors = 100_000;
            },
            "evaluation trajectories",
        );
        refused(&|c| c.train.actors = 100_000, "train.actors = 100000");
        refused(
            &|c| c.costs.energy = 1e300,
            "a weight must be finite, >= 0 and <= 100",
        );
        // The limit is the config's own: a small one refuses the defaults.
        refused(
            &|c| c.train.memory_limit_mb = 10,
            "over train.memory_limit_mb = 10",
        );
    }

    #[test]
    fn a_validated_config_changes_only_through_validation_again() {
        let config = Config::default().validated().unwrap();
        let mut changed = config.into_inner();
        changed.train.steps = 0;
        let err = changed.validated().unwrap_err().to_string();
        assert!(err.contains("train.steps = 0"), "{err}");
    }
}
