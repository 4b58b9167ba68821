//! PlaNet's model trainer as the learner role trains it ([`armprior_learner::role`]): the
//! same intake, update-to-data ratio, weight publishing, curve and checkpoints as SAC, with
//! the sequence replay and the world model in place of the uniform replay and the networks.

use std::path::Path;

use armprior_common::bus;
use armprior_common::config::Algo;
use armprior_common::transition::Transition;
use armprior_common::{Config, PlanetConfig};
use armprior_learner::role::{Algorithm, Counters};
use armprior_learner::{Error, Result};
use rand_chacha::ChaCha8Rng;

use crate::replay::SequenceReplay;
use crate::trainer::ModelTrainer;

/// The model trainer's statistics, in order (see [`crate::TrainStats::named`]).
pub const PLANET_STATS: [&str; 5] = [
    "losses/observation",
    "losses/reward",
    "losses/kl",
    "kl",
    "grad_norm",
];

/// The run folder's copy of the trained model, which `armprior eval --policy RUN_DIR` plans
/// with (safetensors: readable from Python too).
pub const MODEL_FILE: &str = "model.safetensors";

pub struct PlanetLearner {
    cfg: PlanetConfig,
    trainer: ModelTrainer,
    replay: SequenceReplay,
}

fn planner_error(e: crate::Error) -> Error {
    match e {
        crate::Error::Torch(e) => Error::Torch(e),
        crate::Error::Learner(e) => e,
        crate::Error::Core(e) => Error::Core(e),
        other => Error::Checkpoint(other.to_string()),
    }
}

impl Algorithm for PlanetLearner {
    fn create(config: &Config) -> Result<Self> {
        Ok(Self {
            cfg: config.planet.clone(),
            trainer: ModelTrainer::new(&config.planet, config.train.seed),
            replay: SequenceReplay::new(config.planet.replay_capacity),
        })
    }

    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self> {
        let mut trainer = ModelTrainer::new(&config.planet, config.train.seed ^ counters.updates);
        trainer.load(dir, counters.updates).map_err(planner_error)?;
        let path = dir.join("sequences.bin");
        let replay = SequenceReplay::load(&path, config.planet.replay_capacity)
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
        Ok(Self {
            cfg: config.planet.clone(),
            trainer,
            replay,
        })
    }

    fn algo(&self) -> Algo {
        Algo::Planet
    }

    fn push(&mut self, transition: &Transition) {
        self.replay.push(transition);
    }

    fn buffer_len(&self) -> usize {
        self.replay.len()
    }

    fn learning_starts(&self) -> u64 {
        self.cfg.learning_starts
    }

    fn update_to_data_ratio(&self) -> f64 {
        self.cfg.update_to_data_ratio
    }

    fn weight_publish_period(&self) -> u64 {
        self.cfg.weight_publish_period
    }

    fn update(&mut self, rng: &mut ChaCha8Rng) -> Vec<f64> {
        let stats = self.trainer.train_step(&self.replay, rng);
        stats.named().into_iter().map(|(_, v)| v).collect()
    }

    fn updates(&self) -> u64 {
        self.trainer.steps()
    }

    fn stat_names(&self) -> &'static [&'static str] {
        &PLANET_STATS
    }

    fn weights_message(&self, env_steps: u64, last: bool) -> Result<Vec<u8>> {
        Ok(bus::encode(&self.trainer.export(env_steps, last)))
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.trainer.save(dir).map_err(planner_error)?;
        let path = dir.join("sequences.bin");
        self.replay
            .save(&path)
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))
    }

    fn export(&self, out: &Path) -> Result<()> {
        // Through a temporary file and a rename, so a reader never sees half a model.
        let tmp = out.join("model.tmp.safetensors");
        self.trainer.save_model(&tmp).map_err(planner_error)?;
        std::fs::rename(&tmp, out.join(MODEL_FILE))
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", out.display())))
    }
}
