//! Soft Actor-Critic on libtorch, the paper's and CrossQ: the networks and one flat update
//! ([`update`]) over flat parameter buffers ([`flat`]), its uniform replay ([`replay`]), and
//! [`SacLearner`], SAC's place in the learner role (`armprior_learner::role`). A crate of its
//! own so that PlaNet (the `planner` crate), which shares the role and its helpers with SAC,
//! does not link SAC; both speak the role's one error type.

pub mod flat;
pub mod replay;
pub mod update;

use std::path::Path;

use armprior_bus::{self as bus, TransitionBatch, WeightsMessage};
use armprior_common::config::{Algo, EnvConfig, SacConfig};
use armprior_common::costs::CostWeights;
use armprior_common::Config;
use rand_chacha::ChaCha8Rng;

pub use replay::{Batch, CostScale, ReplayBuffer, Returns};
pub use update::{Sac, UpdateStats};

use armprior_learner::algorithm::{columns, Stat};
use armprior_learner::checkpoint::{write_atomically, Counters};
use armprior_learner::{Algorithm, Schedule};
pub use armprior_learner::{Error, Result};

/// SAC's update statistics, by name, each the mean of the updates since the curve row before.
/// `cost_scale` is the share of the run's cost weights inside the critic's targets: it climbs
/// from 0 to 1 while `sac.cost_warmup` ramps the costs in, and is 1 after the ramp and in a
/// run without costs (nothing is repriced then).
fn statistics(s: &UpdateStats, cost_scale: f64) -> Vec<(Stat, f64)> {
    vec![
        (Stat::mean("losses/critic"), s.critic_loss),
        (Stat::mean("losses/actor"), s.actor_loss),
        (Stat::mean("losses/alpha"), s.alpha_loss),
        (Stat::mean("alpha"), s.alpha),
        (Stat::mean("entropy"), s.entropy),
        (Stat::mean("cost_scale"), cost_scale),
    ]
}

/// SAC as the learner role trains it: the networks and the uniform replay.
pub struct SacLearner {
    sac: Sac,
    replay: ReplayBuffer,
    batch: Batch,
    cfg: SacConfig,
    /// The environment and cost weights the actors' rewards were charged with: the targets
    /// reprice them for the first `warmup_updates` updates, while `sac.cost_warmup` ramps the
    /// costs in.
    env: EnvConfig,
    weights: CostWeights,
    warmup_updates: u64,
}

/// `sac.cost_warmup` of the run's updates, train.steps x sac.update_to_data_ratio (a little
/// more than it makes, since none are made before `sac.learning_starts`); 0 without a cost,
/// which leaves nothing to reprice.
fn warmup_updates(config: &Config) -> u64 {
    if config.costs.as_array().iter().all(|&w| w == 0.0) {
        return 0;
    }
    let updates = config.train.steps as f64 * config.sac.update_to_data_ratio;
    let warmup = (config.sac.cost_warmup * updates).round() as u64;
    if warmup > 0 {
        tracing::info!(
            "the costs ramp into the learner's targets over its first {warmup} updates \
             (sac.cost_warmup = {})",
            config.sac.cost_warmup
        );
    }
    warmup
}

/// The costs' share inside the targets at update `done` of a ramp over `warmup` updates:
/// linear from 0, and 1 from the ramp's end on (at once where there is no ramp).
fn cost_scale(done: u64, warmup: u64) -> f64 {
    if done >= warmup {
        1.0
    } else {
        done as f64 / warmup as f64
    }
}

impl Algorithm for SacLearner {
    fn create(config: &Config) -> Result<Self> {
        Ok(Self {
            sac: Sac::new(
                &config.sac,
                config.train.seed,
                armprior_learner::device::resolve(config.train.device)?,
            )?,
            replay: ReplayBuffer::new(config.sac.replay_capacity),
            batch: Batch::default(),
            cfg: config.sac.clone(),
            env: config.env.clone(),
            weights: config.costs,
            warmup_updates: warmup_updates(config),
        })
    }

    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self> {
        let device = armprior_learner::device::resolve(config.train.device)?;
        let mut sac = Sac::new(&config.sac, config.train.seed ^ counters.updates, device)?;
        sac.load(dir, counters.updates)?;
        let path = dir.join("replay.bin");
        let replay = ReplayBuffer::load(&path, config.sac.replay_capacity)
            .map_err(|e| Error::Checkpoint(e.to_string()))?;
        // Every transition taken in went into the ring, so its fill and write position follow
        // from the step count; counters that disagree belong to another replay (or were
        // edited).
        let capacity = config.sac.replay_capacity as u64;
        let (len, next) = replay.ring();
        let expected = (
            counters.env_steps.min(capacity),
            counters.env_steps % capacity.max(1),
        );
        if (len as u64, next as u64) != expected {
            return Err(Error::Checkpoint(format!(
                "{}: holds {len} transitions (next slot {next}), but counters.json says \
                 env_steps = {}: the two do not belong together",
                path.display(),
                counters.env_steps
            )));
        }
        Ok(Self {
            sac,
            replay,
            batch: Batch::default(),
            cfg: config.sac.clone(),
            env: config.env.clone(),
            weights: config.costs,
            warmup_updates: warmup_updates(config),
        })
    }

    fn algo(&self) -> Algo {
        Algo::Sac
    }

    fn schedule(config: &Config) -> Schedule {
        let s = &config.sac;
        Schedule {
            learning_starts: s.learning_starts,
            update_to_data_ratio: s.update_to_data_ratio,
            weight_publish_period: s.weight_publish_period,
        }
    }

    fn push_batch(&mut self, batch: &TransitionBatch, n: usize) {
        self.replay
            .push_batch(batch, n, self.cfg.bootstrap_truncated);
    }

    fn buffer_len(&self) -> usize {
        self.replay.len()
    }

    fn update(&mut self, rng: &mut ChaCha8Rng) -> Vec<(Stat, f64)> {
        let returns = Returns {
            n: self.cfg.n_step,
            gamma: self.cfg.gamma,
        };
        let scale = cost_scale(self.sac.updates(), self.warmup_updates);
        let costs = (scale < 1.0).then_some(CostScale {
            env: &self.env,
            weights: &self.weights,
            scale,
        });
        self.replay
            .sample_into(self.cfg.batch_size, returns, costs, rng, &mut self.batch);
        statistics(&self.sac.update(&self.batch), scale)
    }

    fn updates(&self) -> u64 {
        self.sac.updates()
    }

    fn stats(&self) -> Vec<Stat> {
        columns(statistics(&UpdateStats::default(), 1.0))
    }

    fn weights_message(&self, learner: &str, env_steps: u64, last: bool) -> Result<(u64, Vec<u8>)> {
        let policy = self.sac.policy_weights()?;
        let version = policy.version;
        let message = WeightsMessage {
            learner: learner.to_owned(),
            env_steps,
            last,
            policy,
        };
        Ok((version, bus::encode(&message)))
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.sac.save(dir)?;
        self.replay
            .save(&dir.join("replay.bin"))
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", dir.display())))
    }

    fn export(&self, out: &Path) -> Result<()> {
        let weights = self.sac.policy_weights()?;
        let policy = serde_json::to_string(&weights).expect("weights serialise");
        write_atomically(&out.join("policy.json"), policy.as_bytes())
    }
}

/// libtorch's random generator is global to the process and a crate's unit tests run on
/// parallel threads: a test that seeds it, or draws from it (a fresh network's
/// initialisation, SAC's action noise), holds this lock for its whole length, so a seeded
/// test gets its own draws and no other test's draws land between its seed and its use.
#[cfg(test)]
pub(crate) fn torch_rng_lock() -> std::sync::MutexGuard<'static, ()> {
    static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());
    TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The ramp is a share of the run's updates, so `--steps` and the quick presets scale it:
    /// 0.4 of 50k steps at one update a step is the 20000 updates measured in the README.
    #[test]
    fn the_cost_warmup_is_its_share_of_steps_times_the_update_to_data_ratio() {
        let mut config = Config {
            costs: CostWeights::parse("directness=0.1").unwrap(),
            ..Config::default()
        };
        config.train.steps = 50_000;
        config.sac.cost_warmup = 0.4;
        assert_eq!(warmup_updates(&config), 20_000);
        config.sac.update_to_data_ratio = 2.0;
        assert_eq!(warmup_updates(&config), 40_000);
        // The baseline has nothing to ramp.
        config.costs = CostWeights::default();
        assert_eq!(warmup_updates(&config), 0);
        config.costs = CostWeights::parse("directness=0.1").unwrap();
        config.sac.cost_warmup = 0.0;
        assert_eq!(warmup_updates(&config), 0);
    }

    /// The logged `cost_scale` is the ramp's own arithmetic: a quarter of the way through a
    /// 20000-update ramp the targets hold 5000 / 20000 = 0.25 of each weight, none at its
    /// start, all of it from its last update on and in a run without a ramp.
    #[test]
    fn the_logged_cost_scale_climbs_linearly_to_one_and_stays_there() {
        assert_eq!(cost_scale(0, 20_000), 0.0);
        assert_eq!(cost_scale(5_000, 20_000), 0.25);
        assert_eq!(cost_scale(19_999, 20_000), 19_999.0 / 20_000.0);
        assert_eq!(cost_scale(20_000, 20_000), 1.0);
        assert_eq!(cost_scale(50_000, 20_000), 1.0);
        assert_eq!(cost_scale(0, 0), 1.0);
    }
}
