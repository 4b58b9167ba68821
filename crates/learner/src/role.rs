//! The learner role: an [`Algorithm`] (SAC here, PlaNet's model trainer in the `planner`
//! crate) fed from the bus.
//!
//! It takes transition batches from every actor (`armprior/<run>/transitions/*`), refuses and
//! counts malformed ones, holds the algorithm's update-to-data ratio (`sac.` or
//! `planet.update_to_data_ratio`) per transition taken in (it takes in no more data while
//! updates are due), publishes the weights every `*.weight_publish_period` updates (and at
//! every `train.eval_period` steps, so evaluators score them there), acknowledges each actor's batches for flow control, publishes live
//! metrics, writes the learning curve (`metrics.csv`) and checkpoints the whole learner state
//! every `train.checkpoint_period` steps, at the end and when stopped.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_common::bus::{
    self, Keys, LearnerMetrics, Progress, RejectCounts, TransitionBatch, WeightsMessage,
    JSON_SCHEMA,
};
use armprior_common::config::Algo;
use armprior_common::transition::Transition;
use armprior_common::Config;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use zenoh::Wait as _;

use crate::{Batch, Error, ReplayBuffer, Result, Sac};

/// What the learner role trains: a replay, an update, weights to publish and a checkpoint.
pub trait Algorithm: Sized {
    /// A fresh learner from the run's config.
    fn create(config: &Config) -> Result<Self>;
    /// The learner saved in checkpoint folder `dir`, whose counters are `counters`.
    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self>;
    fn algo(&self) -> Algo;
    /// Stores one transition.
    fn push(&mut self, transition: &Transition);
    /// Transitions stored.
    fn buffer_len(&self) -> usize;
    /// Transitions before the first update.
    fn learning_starts(&self) -> u64;
    /// Updates per transition taken in past `learning_starts`.
    fn update_to_data_ratio(&self) -> f64;
    /// Weights go out every this many updates.
    fn weight_publish_period(&self) -> u64;
    /// One update; its statistics in [`Self::stat_names`] order.
    fn update(&mut self, rng: &mut ChaCha8Rng) -> Vec<f64>;
    /// Updates taken so far.
    fn updates(&self) -> u64;
    /// Names of the update statistics (learning-curve columns).
    fn stat_names(&self) -> &'static [&'static str];
    /// The weights message actors and evaluators take, encoded.
    fn weights_message(&self, env_steps: u64, last: bool) -> Result<Vec<u8>>;
    /// Writes the learner's whole state (networks, optimisers, replay) into `dir`.
    fn save(&self, dir: &Path) -> Result<()>;
    /// Writes what `armprior eval --policy RUN_DIR` reads into the run folder `out`.
    fn export(&self, out: &Path) -> Result<()>;
}

/// The columns of `metrics.csv` (one row per `train.log_period` steps), with the
/// algorithm's statistics in the middle.
pub fn curve_header(stat_names: &[&str]) -> String {
    format!(
        "env_steps,updates,seconds,episodes,train/episode_return,train/success_rate,{},\
buffer_size,updates_per_second,transitions_per_second,batches_rejected,eval/success_rate",
        stat_names.join(",")
    )
}

/// SAC as the learner role trains it: the networks and the uniform replay.
pub struct SacLearner {
    sac: Sac,
    replay: ReplayBuffer,
    batch: Batch,
    cfg: armprior_common::config::SacConfig,
}

/// SAC's update statistics, in order.
pub const SAC_STATS: [&str; 5] = [
    "losses/critic",
    "losses/actor",
    "losses/alpha",
    "alpha",
    "entropy",
];

impl Algorithm for SacLearner {
    fn create(config: &Config) -> Result<Self> {
        Ok(Self {
            sac: Sac::new(&config.sac, config.train.seed)?,
            replay: ReplayBuffer::new(config.sac.replay_capacity),
            batch: Batch::default(),
            cfg: config.sac.clone(),
        })
    }

    fn load(config: &Config, dir: &Path, counters: &Counters) -> Result<Self> {
        let mut sac = Sac::new(&config.sac, config.train.seed ^ counters.updates)?;
        sac.load(dir, counters.updates)?;
        let replay = ReplayBuffer::load(&dir.join("replay.bin"), config.sac.replay_capacity)
            .map_err(|e| Error::Checkpoint(e.to_string()))?;
        Ok(Self {
            sac,
            replay,
            batch: Batch::default(),
            cfg: config.sac.clone(),
        })
    }

    fn algo(&self) -> Algo {
        Algo::Sac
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
        self.replay
            .sample_into(self.cfg.batch_size, rng, &mut self.batch);
        let s = self.sac.update(&self.batch);
        vec![
            s.critic_loss,
            s.actor_loss,
            s.alpha_loss,
            s.alpha,
            s.entropy,
        ]
    }

    fn updates(&self) -> u64 {
        self.sac.updates()
    }

    fn stat_names(&self) -> &'static [&'static str] {
        &SAC_STATS
    }

    fn weights_message(&self, env_steps: u64, last: bool) -> Result<Vec<u8>> {
        Ok(bus::encode(&WeightsMessage {
            env_steps,
            last,
            policy: self.sac.policy_weights()?,
        }))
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

/// Writes `path` through a temporary file and a rename, so a reader never sees half of it.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes)
        .map_err(|e| Error::Checkpoint(format!("{}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))
}

#[derive(Debug, Clone)]
pub struct LearnerOptions {
    /// The run folder: `metrics.csv`, `policy.json`, `checkpoint/`.
    pub out: PathBuf,
    /// Continue from `out/checkpoint` instead of starting afresh.
    pub resume: bool,
    /// Id on the bus.
    pub id: String,
}

/// The learner's counters, saved with every checkpoint.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub env_steps: u64,
    pub updates: u64,
    pub seconds: f64,
    pub episodes: u64,
    pub successes: u64,
    /// Transition messages refused, by kind (their total is `batches_rejected` in the
    /// metrics); kept with the checkpoint so a resumed run's counts continue.
    #[serde(default)]
    pub rejected: RejectCounts,
    pub batches_lost: u64,
}

/// Counters between two rows of the learning curve.
#[derive(Default)]
struct Window {
    episodes: u64,
    successes: u64,
    returns: f64,
    /// The last update's statistics.
    stats: Vec<f64>,
    start_steps: u64,
    start_updates: u64,
}

/// Work that fell due at a step count, done once the updates owed are taken.
#[derive(Default)]
struct Due {
    eval: bool,
    row: bool,
    checkpoint: bool,
}

/// A checkpoint's files, in `dir`.
pub fn checkpoint_dir(out: &Path) -> PathBuf {
    out.join("checkpoint")
}

/// The counters of the checkpoint in run folder `out`, if it has one.
pub fn read_counters(out: &Path) -> Result<Counters> {
    let path = checkpoint_dir(out).join("counters.json");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| Error::Checkpoint(format!("{}: {e}", path.display())))
}

struct State<A> {
    algorithm: A,
    counters: Counters,
}

impl<A: Algorithm> State<A> {
    fn save(&self, out: &Path, started: Instant, seconds_before: f64) -> Result<()> {
        // Written beside the old checkpoint and swapped in by renames, so a kill at any
        // moment leaves one whole checkpoint (`checkpoint`, or `checkpoint.old` mid-swap).
        let dir = checkpoint_dir(out);
        let tmp = out.join("checkpoint.tmp");
        let old = out.join("checkpoint.old");
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        self.algorithm.save(&tmp)?;
        let mut counters = self.counters;
        counters.updates = self.algorithm.updates();
        counters.seconds = seconds_before + started.elapsed().as_secs_f64();
        let json = serde_json::to_string_pretty(&counters).expect("counters serialise");
        std::fs::write(tmp.join("counters.json"), json + "\n").map_err(io(&tmp))?;
        self.algorithm.export(out)?;
        let _ = std::fs::remove_dir_all(&old);
        if dir.exists() {
            std::fs::rename(&dir, &old).map_err(io(&dir))?;
        }
        std::fs::rename(&tmp, &dir).map_err(io(&dir))?;
        let _ = std::fs::remove_dir_all(&old);
        Ok(())
    }

    fn load(config: &Config, out: &Path) -> Result<Self> {
        let mut dir = checkpoint_dir(out);
        if !dir.is_dir() && out.join("checkpoint.old").is_dir() {
            dir = out.join("checkpoint.old");
            std::fs::rename(&dir, checkpoint_dir(out)).map_err(io(&dir))?;
            dir = checkpoint_dir(out);
        }
        let counters = read_counters(out)?;
        let algorithm = A::load(config, &dir, &counters)?;
        Ok(Self {
            algorithm,
            counters,
        })
    }
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |e| Error::Checkpoint(format!("{}: {e}", path.display()))
}

fn zerr(what: &'static str) -> impl Fn(zenoh::Error) -> Error {
    move |e| Error::Bus(format!("{what}: {e}"))
}

/// Runs the learner until `train.steps` transitions are in (or `stop` is set), calling
/// `on_log` with every metrics row. Returns the final counters.
pub fn run<A: Algorithm>(
    session: &zenoh::Session,
    keys: &Keys,
    config: &Config,
    options: &LearnerOptions,
    stop: &AtomicBool,
    mut on_log: impl FnMut(&LearnerMetrics, Option<f64>),
) -> Result<Counters> {
    let t = &config.train;
    let b = &config.bus;
    std::fs::create_dir_all(&options.out).map_err(io(&options.out))?;
    let mut state: State<A> = if options.resume {
        State::load(config, &options.out)?
    } else {
        State {
            algorithm: A::create(config)?,
            counters: Counters::default(),
        }
    };
    let algo = state.algorithm.algo();
    let seconds_before = state.counters.seconds;
    let header = curve_header(state.algorithm.stat_names());
    let mut curve = open_curve(
        &options.out,
        &header,
        options.resume,
        state.counters.env_steps,
    )?;
    let mut rng =
        ChaCha8Rng::seed_from_u64(t.seed ^ 0x5ac ^ state.counters.env_steps.rotate_left(17));

    let (_transitions_sub, inbox) =
        bus::subscribe(session, &keys.all_transitions(), b.inbox_capacity)?;
    let (_cards_sub, cards) = bus::subscribe(session, &keys.all_scorecards(), 64)?;
    let weights_pub = bus::weights_publisher(session, keys, algo)?;
    let progress_pub = session
        .declare_publisher(keys.progress())
        .wait()
        .map_err(zerr("declaring the progress publisher"))?;
    let metrics_key = keys.metrics("learner", &options.id);
    let _alive = session
        .liveliness()
        .declare_token(keys.alive("learner", &options.id))
        .wait()
        .map_err(zerr("declaring the liveliness token"))?;

    let publish_weights = |state: &State<A>, last: bool| -> Result<()> {
        let message = state
            .algorithm
            .weights_message(state.counters.env_steps, last)?;
        weights_pub
            .put(message)
            .wait()
            .map_err(zerr("publishing weights"))
    };

    let started = Instant::now();
    let mut acked: BTreeMap<String, u64> = BTreeMap::new();
    let mut updates_due = 0.0f64;
    let mut window = Window {
        start_steps: state.counters.env_steps,
        start_updates: state.algorithm.updates(),
        ..Window::default()
    };
    let mut window_time = Instant::now();
    let mut last_progress = Instant::now();
    let mut last_eval: Option<f64> = None;
    let mut latest = LearnerMetrics::default();
    let progress_period = Duration::from_secs_f64(b.progress_period);
    let mut due = Due::default();

    loop {
        if stop.load(Ordering::Relaxed) {
            tracing::info!("learner stopped: checkpointing");
            break;
        }
        let steps = state.counters.env_steps;
        if steps >= t.steps && updates_due < 1.0 {
            break;
        }
        if updates_due >= 1.0 {
            window.stats = state.algorithm.update(&mut rng);
            updates_due -= 1.0;
            if state.algorithm.updates() % state.algorithm.weight_publish_period() == 0 {
                publish_weights(&state, false)?;
            }
        } else if let Some((key, bytes)) = inbox.recv_timeout(progress_period) {
            let before = state.counters.env_steps;
            let intake = ingest(
                &bytes,
                &mut |t| state.algorithm.push(t),
                &mut state.counters,
                &mut acked,
                t.steps,
            );
            match intake {
                Ok(batch) => {
                    window.episodes += batch.episodes;
                    window.successes += batch.successes;
                    window.returns += batch.returns;
                    let learning_from = before.max(state.algorithm.learning_starts());
                    let counted = state.counters.env_steps.saturating_sub(learning_from);
                    updates_due +=
                        state.algorithm.update_to_data_ratio() * counted.min(batch.taken) as f64;
                }
                Err(reject) => {
                    state.counters.rejected.count(&reject);
                    tracing::warn!(%key, "refused a transitions message: {reject}");
                }
            }
            let after = state.counters.env_steps;
            let crossed = |period: u64| after / period != before / period || after >= t.steps;
            due.eval |= crossed(t.eval_period) && after < t.steps;
            due.row |= crossed(t.log_period);
            due.checkpoint |= crossed(t.checkpoint_period) && after < t.steps;
        }
        // What falls due at a step count waits for the updates that data owes, so rows,
        // evaluations and checkpoints all see the exact update-to-data ratio.
        if updates_due < 1.0 {
            if std::mem::take(&mut due.eval) && state.algorithm.updates() > 0 {
                publish_weights(&state, false)?;
            }
            if std::mem::take(&mut due.row) {
                while let Some((_, card)) = cards.try_recv() {
                    if let Some(rate) = scorecard_success(&card) {
                        last_eval = Some(rate);
                    }
                }
                latest = metrics_row(
                    keys,
                    &options.id,
                    &state,
                    &window,
                    window_time.elapsed(),
                    seconds_before + started.elapsed().as_secs_f64(),
                    inbox.dropped(),
                    acked.len(),
                );
                let row = csv_row(&latest, state.algorithm.stat_names(), last_eval);
                writeln!(curve, "{row}").map_err(io(&options.out))?;
                curve.flush().map_err(io(&options.out))?;
                on_log(&latest, last_eval);
                window = Window {
                    start_steps: state.counters.env_steps,
                    start_updates: state.algorithm.updates(),
                    ..Window::default()
                };
                window_time = Instant::now();
            }
            if std::mem::take(&mut due.checkpoint) {
                state.save(&options.out, started, seconds_before)?;
            }
        }
        if last_progress.elapsed() >= progress_period {
            last_progress = Instant::now();
            let progress = Progress {
                env_steps: state.counters.env_steps,
                updates: state.algorithm.updates(),
                acked: acked.iter().map(|(k, v)| (k.clone(), *v)).collect(),
                done: false,
            };
            progress_pub
                .put(bus::encode(&progress))
                .wait()
                .map_err(zerr("publishing progress"))?;
        }
        if latest.seconds + b.metrics_period <= seconds_before + started.elapsed().as_secs_f64() {
            latest.seconds = seconds_before + started.elapsed().as_secs_f64();
            latest.batches_rejected = state.counters.rejected.total();
            latest.rejected = state.counters.rejected;
            latest.updates = state.algorithm.updates();
            latest.env_steps = state.counters.env_steps;
            let _ = session.put(&metrics_key, bus::to_json(&latest)).wait();
        }
    }

    state.save(&options.out, started, seconds_before)?;
    let finished = state.counters.env_steps >= t.steps;
    if finished {
        publish_weights(&state, true)?;
        let progress = Progress {
            env_steps: state.counters.env_steps,
            updates: state.algorithm.updates(),
            acked: Vec::new(),
            done: true,
        };
        progress_pub
            .put(bus::encode(&progress))
            .wait()
            .map_err(zerr("publishing progress"))?;
    }
    latest.seconds = seconds_before + started.elapsed().as_secs_f64();
    latest.rejected = state.counters.rejected;
    latest.batches_rejected = state.counters.rejected.total();
    let _ = session.put(&metrics_key, bus::to_json(&latest)).wait();
    let mut counters = state.counters;
    counters.updates = state.algorithm.updates();
    counters.seconds = latest.seconds;
    Ok(counters)
}

/// What one batch brought in.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Ingested {
    /// Transitions stored (a batch past the step budget is cut).
    pub taken: u64,
    pub episodes: u64,
    pub successes: u64,
    pub returns: f64,
}

/// Decodes, validates and stores one transitions message: the learner's whole intake path,
/// public so the bus benchmark times exactly it. `acked` maps each actor to one past its last
/// sequence number; gaps count as lost batches.
pub fn ingest(
    bytes: &[u8],
    store: &mut dyn FnMut(&Transition),
    counters: &mut Counters,
    acked: &mut BTreeMap<String, u64>,
    budget: u64,
) -> std::result::Result<Ingested, bus::Reject> {
    let batch: TransitionBatch = bus::decode(bytes)?;
    batch.validate()?;
    if let Some(&next) = acked.get(&batch.actor) {
        counters.batches_lost += batch.seq.saturating_sub(next);
    }
    acked.insert(batch.actor.clone(), batch.seq + 1);
    let room = budget.saturating_sub(counters.env_steps) as usize;
    let taken = batch.len().min(room);
    for i in 0..taken {
        store(&batch.get(i));
    }
    counters.env_steps += taken as u64;
    let ingested = Ingested {
        taken: taken as u64,
        episodes: batch.episodes.len() as u64,
        successes: batch.episodes.iter().filter(|e| e.success).count() as u64,
        returns: batch.episodes.iter().map(|e| e.episode_return).sum(),
    };
    counters.episodes += ingested.episodes;
    counters.successes += ingested.successes;
    Ok(ingested)
}

/// The grid success rate of a scorecard message (JSON with a `success_rate` field).
fn scorecard_success(bytes: &[u8]) -> Option<f64> {
    let value: serde_json::Value = serde_json::from_slice(bytes).ok()?;
    value
        .get("success_rate")?
        .as_f64()
        .filter(|r| r.is_finite())
}

#[allow(clippy::too_many_arguments)]
fn metrics_row<A: Algorithm>(
    keys: &Keys,
    id: &str,
    state: &State<A>,
    window: &Window,
    window_time: Duration,
    seconds: f64,
    inbox_dropped: u64,
    actors: usize,
) -> LearnerMetrics {
    let dt = window_time.as_secs_f64().max(1e-9);
    let episodes = window.episodes.max(1) as f64;
    LearnerMetrics {
        schema: JSON_SCHEMA,
        run: keys.run().to_owned(),
        role: "learner".into(),
        id: id.to_owned(),
        seconds,
        env_steps: state.counters.env_steps,
        updates: state.algorithm.updates(),
        updates_per_second: (state.algorithm.updates() - window.start_updates) as f64 / dt,
        transitions_per_second: (state.counters.env_steps - window.start_steps) as f64 / dt,
        batches_rejected: state.counters.rejected.total(),
        rejected: state.counters.rejected,
        batches_lost: state.counters.batches_lost,
        inbox_dropped,
        buffer_size: state.algorithm.buffer_len() as u64,
        algo: state.algorithm.algo().name().to_owned(),
        losses: state
            .algorithm
            .stat_names()
            .iter()
            .zip(&window.stats)
            .map(|(name, v)| ((*name).to_owned(), *v))
            .collect(),
        episodes: window.episodes,
        episode_return: window.returns / episodes,
        success_rate: window.successes as f64 / episodes,
        actors: actors as u64,
    }
}

fn csv_row(m: &LearnerMetrics, stat_names: &[&str], eval: Option<f64>) -> String {
    let stats: Vec<String> = stat_names
        .iter()
        .map(|name| {
            m.losses
                .get(*name)
                .map_or(String::new(), |v| format!("{v:.6}"))
        })
        .collect();
    format!(
        "{},{},{:.2},{},{:.4},{:.4},{},{},{:.1},{:.1},{},{}",
        m.env_steps,
        m.updates,
        m.seconds,
        m.episodes,
        m.episode_return,
        m.success_rate,
        stats.join(","),
        m.buffer_size,
        m.updates_per_second,
        m.transitions_per_second,
        m.batches_rejected,
        eval.map_or(String::new(), |e| format!("{e:.4}")),
    )
}

/// `metrics.csv`, fresh or (on resume) cut back to the checkpoint's step count so the curve
/// continues without repeated rows.
fn open_curve(out: &Path, header: &str, resume: bool, env_steps: u64) -> Result<std::fs::File> {
    let path = out.join("metrics.csv");
    let mut text = String::from(header);
    text.push('\n');
    if resume {
        if let Ok(old) = std::fs::read_to_string(&path) {
            for line in old.lines().skip(1) {
                let steps = line.split(',').next().and_then(|s| s.parse::<u64>().ok());
                if steps.is_some_and(|s| s <= env_steps) {
                    text.push_str(line);
                    text.push('\n');
                }
            }
        }
    }
    std::fs::write(&path, text).map_err(io(out))?;
    std::fs::OpenOptions::new()
        .append(true)
        .open(&path)
        .map_err(io(out))
}
