//! PlaNet's model trainer as the learner role trains it ([`armprior_learner::role`]): the
//! same intake, update-to-data ratio, weight publishing, curve and checkpoints as SAC, with
//! the sequence replay and the world model in place of the uniform replay and the networks.

use std::path::Path;

use armprior_bus::{self as bus, TransitionBatch};
use armprior_common::config::Algo;
use armprior_common::Config;
use armprior_learner::algorithm::columns;
use armprior_learner::{Algorithm, Counters, Error, Result, Schedule, Stat};
use rand_chacha::ChaCha8Rng;

use crate::replay::SequenceReplay;
use crate::trainer::{ModelTrainer, TrainStats};

/// The run folder's copy of the trained model, which `armprior eval --policy RUN_DIR` plans
/// with (safetensors: readable from Python too).
pub const MODEL_FILE: &str = "model.safetensors";

pub struct PlanetLearner {
    trainer: ModelTrainer,
    replay: SequenceReplay,
}

impl Algorithm for PlanetLearner {
    fn create(config: &Config) -> Result<Self> {
        let device = armprior_learner::device::resolve(config.train.device)?;
        let trainer = ModelTrainer::new(&config.planet, &config.env, config.train.seed, device)
            .with_budget(Self::schedule(config).updates_by(config.train.steps));
        Ok(Self {
            trainer,
            replay: SequenceReplay::new(config.planet.train.replay_capacity),
        })
    }

    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self> {
        let device = armprior_learner::device::resolve(config.train.device)?;
        // A run resumed for more steps than it started with has the larger budget: its
        // learning rate decays toward the new end.
        let mut trainer = ModelTrainer::new(
            &config.planet,
            &config.env,
            config.train.seed ^ counters.updates,
            device,
        )
        .with_budget(Self::schedule(config).updates_by(config.train.steps));
        trainer.load(dir, counters.updates)?;
        let path = dir.join("sequences.bin");
        let replay = SequenceReplay::load(&path, config.planet.train.replay_capacity)
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
        Ok(Self { trainer, replay })
    }

    fn algo(&self) -> Algo {
        Algo::Planet
    }

    fn schedule(config: &Config) -> Schedule {
        let p = &config.planet.train;
        Schedule {
            learning_starts: p.learning_starts,
            update_to_data_ratio: p.update_to_data_ratio,
            weight_publish_period: p.weight_publish_period,
        }
    }

    /// The model learns dynamics and reward over whole episodes: both ends only close an
    /// episode in the sequence replay (the next transition starts a new one at t/T = 0).
    fn push_batch(&mut self, batch: &TransitionBatch, n: usize) {
        for t in batch.rows(n) {
            self.replay.push(t);
        }
    }

    fn buffer_len(&self) -> usize {
        self.replay.len()
    }

    fn update(&mut self, rng: &mut ChaCha8Rng) -> Vec<(Stat, f64)> {
        self.trainer.train_step(&self.replay, rng).statistics()
    }

    fn updates(&self) -> u64 {
        self.trainer.steps()
    }

    /// The model's losses, and the value head's where the model has one
    /// (`planet.model.terminal_value`).
    fn stats(&self) -> Vec<Stat> {
        let value = self.trainer.model().sizes.value;
        columns(
            TrainStats {
                value_loss: value.then_some(0.0),
                ..TrainStats::default()
            }
            .statistics(),
        )
    }

    fn weights_message(&self, learner: &str, env_steps: u64, last: bool) -> Result<(u64, Vec<u8>)> {
        let model = self.trainer.export(learner, env_steps, last);
        Ok((model.version, bus::encode(&model)))
    }

    fn save(&self, dir: &Path) -> Result<()> {
        self.trainer.save(dir)?;
        let path = dir.join("sequences.bin");
        self.replay
            .save(&path)
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))
    }

    fn export(&self, out: &Path) -> Result<()> {
        // Through a temporary file and a rename, so a reader never sees half a model.
        let tmp = out.join("model.tmp.safetensors");
        self.trainer.save_model(&tmp)?;
        std::fs::rename(&tmp, out.join(MODEL_FILE))
            .map_err(|e| Error::Checkpoint(format!("{}: {e}", out.display())))
    }
}
