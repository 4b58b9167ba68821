//! The learner role: any [`Algorithm`] fed from the bus.
//!
//! It takes transition batches from every actor (`armprior/<run>/transitions/*`) through
//! [`intake::ingest`], holds the algorithm's update-to-data ratio ([`Scheduler`]: it takes in
//! no more data while updates are owed), publishes the weights every
//! `*.weight_publish_period` updates and at every `train.eval_period` steps (so evaluators
//! score them there), acknowledges each actor's batches for flow control, publishes live
//! metrics, writes the learning curve ([`CurveWriter`]) and checkpoints the whole learner
//! every `train.checkpoint_period` steps, at the end, and when `stop` is set (SIGINT or
//! SIGTERM in the CLI). Finished, it stays on the bus until an evaluator has scored its
//! final weights ([`LearnerOptions::await_final_scorecard`], `bus.final_scorecard_wait`).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use armprior_bus::{
    self as bus, InboxLimits, Keys, LearnerMetrics, Progress, ScorecardMessage, Session,
    TransitionBatch, WeightsPublisher, JSON_SCHEMA,
};
use armprior_common::{Config, Validated};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::algorithm::Algorithm;
use crate::checkpoint::{self, io, Counters};
use crate::curve::CurveWriter;
use crate::intake::{self, Ingested, Streams};
use crate::schedule::Scheduler;
use crate::Result;

#[derive(Debug, Clone)]
pub struct LearnerOptions {
    /// The run folder: `metrics.csv`, `policy.json`, `checkpoint/`.
    pub out: PathBuf,
    /// Continue from `out/checkpoint` instead of starting afresh.
    pub resume: bool,
    /// Id of its metrics on the bus (its liveliness token is named by its session id).
    pub id: String,
    /// The key that signs the weights (`weights_signing_key` of the role's Zenoh config);
    /// unsigned without one.
    pub signer: Option<Arc<bus::Signer>>,
    /// Once finished, stay on the bus until an evaluator has scored the final weights, for
    /// up to `bus.final_scorecard_wait` (an evaluator of another process may come up only
    /// then). `armprior train` says no: its own evaluator subscribed before its learner
    /// began, and it joins that evaluator itself.
    pub await_final_scorecard: bool,
}

/// Counters between two rows of the learning curve.
struct Window {
    episodes: u64,
    successes: u64,
    returns: f64,
    stats: StatWindow,
    start_steps: u64,
    start_updates: u64,
    started: Instant,
}

/// The update statistics since the last curve row: each one's mean over the window's
/// updates, except a statistic named `*_max` (PlaNet's `grad_norm_max`), which is its
/// largest, so a spike between rows shows. Empty while no update was taken.
#[derive(Debug, Default, Clone)]
struct StatWindow {
    sums: Vec<f64>,
    maxes: Vec<f64>,
    updates: u64,
}

impl StatWindow {
    fn add(&mut self, stats: &[f64]) {
        if self.updates == 0 {
            self.sums = stats.to_vec();
            self.maxes = stats.to_vec();
        } else {
            for ((sum, max), &v) in self.sums.iter_mut().zip(&mut self.maxes).zip(stats) {
                *sum += v;
                *max = max.max(v);
            }
        }
        self.updates += 1;
    }

    /// The statistics as `names` says each is reported (none before the first update).
    fn values(&self, names: &[&str]) -> Vec<f64> {
        let n = self.updates.max(1) as f64;
        names
            .iter()
            .zip(self.sums.iter().zip(&self.maxes))
            .map(|(name, (sum, max))| {
                if name.ends_with("_max") {
                    *max
                } else {
                    sum / n
                }
            })
            .collect()
    }
}

impl Window {
    fn starting(counters: &Counters, updates: u64) -> Self {
        Self {
            episodes: 0,
            successes: 0,
            returns: 0.0,
            stats: StatWindow::default(),
            start_steps: counters.env_steps,
            start_updates: updates,
            started: Instant::now(),
        }
    }

    fn add(&mut self, batch: &Ingested) {
        self.episodes += batch.episodes;
        self.successes += batch.successes;
        self.returns += batch.returns;
    }
}

/// Where the weights go: the weights key (sealed, signed where the learner has a key), and
/// every version sent into `ledger` (what this learner's own checks of scorecards use) and,
/// with the latest few, onto `learner/published` for watchers.
struct Publication {
    weights: WeightsPublisher,
    announce: bus::Publisher,
    signer: Option<Arc<bus::Signer>>,
    ledger: bus::Ledger,
    recent: bus::PublishedVersions,
}

impl Publication {
    fn publish<A: Algorithm>(&mut self, learner: &Learner<A>, me: &str, last: bool) -> Result<()> {
        let env_steps = learner.counters.env_steps;
        let (version, body) = learner.algorithm.weights_message(me, env_steps, last)?;
        self.weights
            .put(bus::trust::seal(self.signer.as_deref(), body))?;
        let sent = bus::PublishedVersion {
            version,
            env_steps,
            last,
        };
        self.ledger.record(&sent);
        self.recent.push(sent);
        Ok(self.announce.put(&self.recent)?)
    }
}

/// The algorithm, its counters and the clock of the run across resumes.
struct Learner<A> {
    algorithm: A,
    counters: Counters,
    seconds_before: f64,
    started: Instant,
}

impl<A: Algorithm> Learner<A> {
    fn seconds(&self) -> f64 {
        self.seconds_before + self.started.elapsed().as_secs_f64()
    }

    fn counters(&self) -> Counters {
        Counters {
            updates: self.algorithm.updates(),
            seconds: self.seconds(),
            ..self.counters
        }
    }

    /// One update of the algorithm; its statistics, unless they are not finite.
    fn update(&mut self, rng: &mut ChaCha8Rng) -> Result<Vec<f64>> {
        let stats = self.algorithm.update(rng);
        finite_stats(
            self.algorithm.stat_names(),
            &stats,
            self.algorithm.updates(),
        )?;
        Ok(stats)
    }

    fn save(&self, options: &LearnerOptions) -> Result<()> {
        let _span = tracing::info_span!("checkpoint", steps = self.counters.env_steps).entered();
        checkpoint::save(&self.algorithm, &self.counters(), &options.out)
    }

    fn metrics(
        &self,
        keys: &Keys,
        id: &str,
        window: &Window,
        extra: (u64, usize),
    ) -> LearnerMetrics {
        let dt = window.started.elapsed().as_secs_f64().max(1e-9);
        let episodes = window.episodes.max(1) as f64;
        let (inbox_dropped, actors) = extra;
        LearnerMetrics {
            schema: JSON_SCHEMA,
            run: keys.run().to_owned(),
            role: "learner".into(),
            id: id.to_owned(),
            seconds: self.seconds(),
            env_steps: self.counters.env_steps,
            updates: self.algorithm.updates(),
            updates_per_second: (self.algorithm.updates() - window.start_updates) as f64 / dt,
            transitions_per_second: (self.counters.env_steps - window.start_steps) as f64 / dt,
            batches_rejected: self.counters.rejected.total(),
            rejected: self.counters.rejected,
            batches_lost: self.counters.batches_lost,
            transitions_lost: self.counters.transitions_lost,
            inbox_dropped,
            buffer_size: self.algorithm.buffer_len() as u64,
            algo: self.algorithm.algo().name().to_owned(),
            losses: {
                let names = self.algorithm.stat_names();
                let values = window.stats.values(names);
                names
                    .iter()
                    .zip(values)
                    .map(|(name, v)| ((*name).to_owned(), v))
                    .collect()
            },
            episodes: window.episodes,
            episode_return: window.returns / episodes,
            success_rate: window.successes as f64 / episodes,
            actors: actors as u64,
        }
    }
}

/// Runs the learner until `train.steps` transitions are in (or `stop` is set: it then
/// checkpoints and returns), calling `on_log` with every curve row. Returns the final
/// counters.
pub fn run<A: Algorithm>(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &LearnerOptions,
    stop: &AtomicBool,
    mut on_log: impl FnMut(&LearnerMetrics, Option<f64>),
) -> Result<Counters> {
    let t = &config.train;
    let b = &config.bus;
    std::fs::create_dir_all(&options.out).map_err(io(&options.out))?;
    let (algorithm, counters) = if options.resume {
        checkpoint::load::<A>(config, &options.out)?
    } else {
        (A::create(config)?, Counters::default())
    };
    let mut learner = Learner {
        algorithm,
        counters,
        seconds_before: counters.seconds,
        started: Instant::now(),
    };
    let algo = learner.algorithm.algo();
    let mut curve = CurveWriter::open(
        &options.out,
        learner.algorithm.stat_names(),
        options.resume,
        counters.env_steps,
    )?;
    let mut rng = ChaCha8Rng::seed_from_u64(t.seed ^ 0x5ac ^ counters.env_steps.rotate_left(17));
    let mut scheduler = Scheduler::new(A::schedule(config), t);
    let checks = intake::Checks::new(config);
    let mut refusals = bus::RefusalLog::new("a transitions message");
    let mut card_refusals = bus::RefusalLog::new("a scorecard");

    let limits = InboxLimits {
        messages: b.inbox_capacity,
        bytes: b.inbox_bytes,
        message_bytes: TransitionBatch::max_encoded_len(b.batch_transitions, t.arms_per_actor),
    };
    let inbox = bus::subscribe(session, &keys.all_transitions(), limits)?;
    let cards = bus::subscribe(session, &keys.all_scorecards(), 64)?;
    let weights = WeightsPublisher::new(session, keys, algo)?;
    let progress = bus::publisher(session, &keys.progress(), false)?;
    let metrics_key = keys.metrics("learner", &options.id);
    // Receivers believe weights and progress only from this session while its token lives.
    let me = bus::session_id(session);
    let _alive = bus::alive(session, keys, "learner", &me)?;
    // Actors going away (a kill -9 included), and what each last said it had stepped.
    let actors = bus::watch_role(session, keys, "actor")?;
    let actor_metrics = bus::subscribe(session, &keys.metrics("actor", "*"), 256)?;
    let mut reported: BTreeMap<String, u64> = BTreeMap::new();
    let mut publication = Publication {
        weights,
        announce: bus::publisher(session, &keys.published(), true)?,
        signer: options.signer.clone(),
        ledger: bus::Ledger::default(),
        recent: bus::PublishedVersions {
            learner: me.clone(),
            versions: Vec::new(),
        },
    };
    let acknowledge = |streams: &Streams, learner: &Learner<A>, done: bool| {
        progress.put(&Progress {
            learner: me.clone(),
            env_steps: learner.counters.env_steps,
            updates: learner.algorithm.updates(),
            acked: streams.iter().map(|(k, s)| (k.clone(), s.next)).collect(),
            done,
        })
    };

    let mut streams = Streams::new();
    let mut window = Window::starting(&learner.counters, learner.algorithm.updates());
    let mut last_progress = Instant::now();
    let mut last_metrics = Instant::now();
    let mut last_eval: Option<f64> = None;
    let mut latest = learner.metrics(keys, &options.id, &window, (0, 0));
    let progress_period = Duration::from_secs_f64(b.progress_period);
    let metrics_period = Duration::from_secs_f64(b.metrics_period);
    let mut span = tracing::info_span!("updates", from_step = counters.env_steps).entered();

    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if stopping {
            // The updates the data in hand owes (at most a batch's worth) go into this
            // checkpoint: a resumed run owes nothing for steps it took in before the stop.
            // Their statistics go into the stop's curve row, as every update's go into its row.
            while scheduler.update_owed() {
                let stats = learner.update(&mut rng)?;
                window.stats.add(&stats);
                scheduler.updated(learner.algorithm.updates());
            }
            tracing::info!(
                steps = learner.counters.env_steps,
                "learner stopped: checkpointing"
            );
        } else if scheduler.finished(learner.counters.env_steps) {
            break;
        } else if scheduler.update_owed() {
            let stats = learner.update(&mut rng)?;
            window.stats.add(&stats);
            if scheduler.updated(learner.algorithm.updates()) {
                publication.publish(&learner, &me, false)?;
            }
        } else if let Some((key, bytes)) = inbox.recv_timeout(progress_period) {
            let before = learner.counters.env_steps;
            let algorithm = &mut learner.algorithm;
            let intake = intake::ingest(
                &bytes,
                &key,
                &checks,
                &mut |batch, n| algorithm.push_batch(batch, n),
                &mut learner.counters,
                &mut streams,
                t.steps,
            );
            match intake {
                Ok(batch) => window.add(&batch),
                Err(reject) => {
                    learner.counters.rejected.count(&reject);
                    refusals.refused(&key, &reject);
                }
            }
            scheduler.took_in(before, learner.counters.env_steps);
        }
        let due = scheduler.take_due();
        if due.eval && !stopping && learner.algorithm.updates() > 0 {
            publication.publish(&learner, &me, false)?;
        }
        // A stop ends the curve at the steps its checkpoint holds, due or not. Rows wait for
        // the updates owed, so a stop that came between the budget's last batch and its last
        // update used to lose the budget's row, and the resumed run, already at its budget,
        // wrote none: a sweep's trial resumed from there ended its curve at 2820 of 3000
        // steps (seen once in tests/sweep.rs).
        let stop_row = stopping && curve.last_step().unwrap_or(0) < learner.counters.env_steps;
        if due.row || stop_row {
            while let Some((key, card)) = cards.try_recv() {
                match scorecard_of_published(&key, &card, keys, &publication.ledger) {
                    Ok(card) => last_eval = Some(card.success_rate),
                    Err(why) => {
                        card_refusals.refused(&key, &why);
                    }
                }
            }
            latest = learner.metrics(keys, &options.id, &window, (inbox.dropped(), streams.len()));
            curve.write(&latest, last_eval)?;
            on_log(&latest, last_eval);
            window = Window::starting(&learner.counters, learner.algorithm.updates());
            drop(span);
            span = tracing::info_span!("updates", from_step = learner.counters.env_steps).entered();
        }
        if stopping {
            break;
        }
        if due.checkpoint {
            learner.save(options)?;
        }
        if last_progress.elapsed() >= progress_period {
            last_progress = Instant::now();
            acknowledge(&streams, &learner, false)?;
        }
        while let Some((_, bytes)) = actor_metrics.try_recv() {
            if let Ok(m) = serde_json::from_slice::<bus::ActorMetrics>(&bytes) {
                if streams.contains_key(&m.id) {
                    reported.insert(m.id, m.env_steps);
                }
            }
        }
        while let Some((id, up)) = actors.try_recv() {
            if up {
                continue;
            }
            // What it had stepped by its last metrics but never sent is lost with it.
            if let Some(stream) = streams.remove(&id) {
                let lost = reported
                    .remove(&id)
                    .unwrap_or(0)
                    .saturating_sub(stream.accounted);
                learner.counters.transitions_lost += lost;
                tracing::warn!(actor = %id, transitions_lost = lost, "an actor left the run");
            }
        }
        if last_metrics.elapsed() >= metrics_period {
            last_metrics = Instant::now();
            refresh(&mut latest, &learner, inbox.dropped());
            bus::put_json(session, &metrics_key, &latest);
        }
    }
    drop(span);

    learner.save(options)?;
    if learner.counters.env_steps >= t.steps {
        publication.publish(&learner, &me, true)?;
        acknowledge(&Streams::new(), &learner, true)?;
        if options.await_final_scorecard {
            let wait = Duration::from_secs_f64(b.final_scorecard_wait);
            await_final_scorecard(&cards, keys, &publication.ledger, stop, wait);
        }
    }
    refresh(&mut latest, &learner, inbox.dropped());
    bus::put_json(session, &metrics_key, &latest);
    Ok(learner.counters())
}

/// Stays on the bus until an evaluator's scorecard of the final weights arrives, a stop is
/// asked for, or `wait` has passed (`bus.final_scorecard_wait`). The final weights live in
/// the weights publisher's late-joiner cache only while this learner's session does: an
/// evaluator that comes up (or back) after the learner finished would otherwise never see
/// them, and the run would have no final scorecard. Only a scorecard of the final version
/// this learner published ends the wait: any other `last` card (a forged one, from an
/// evaluator's credentials) is refused and logged.
fn await_final_scorecard(
    cards: &bus::Inbox,
    keys: &Keys,
    published: &bus::Ledger,
    stop: &AtomicBool,
    wait: Duration,
) {
    if wait.is_zero() {
        return;
    }
    // A warning, so that it shows at the CLI's default level: the process does not exit
    // yet, and this says why.
    tracing::warn!(
        "finished: waiting for an evaluator to score the final weights (at most \
         bus.final_scorecard_wait = {} s)",
        wait.as_secs_f64()
    );
    let mut refusals = bus::RefusalLog::new("a scorecard");
    let deadline = Instant::now() + wait;
    while !stop.load(Ordering::Relaxed) {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            tracing::warn!(
                seconds = wait.as_secs_f64(),
                "no evaluator scored the final weights within bus.final_scorecard_wait; \
                 leaving without the final scorecard"
            );
            return;
        }
        let Some((key, bytes)) = cards.recv_timeout(left.min(Duration::from_millis(100))) else {
            continue;
        };
        match scorecard_of_published(&key, &bytes, keys, published) {
            Ok(card) if card.last => {
                tracing::info!(
                    success = card.success_rate,
                    "the final weights are scored: leaving"
                );
                return;
            }
            Ok(_) => {}
            Err(why) => {
                refusals.refused(&key, &why);
            }
        }
    }
}

/// A scorecard on `key`, believed only for this run and for a version this learner
/// published (`published`); else why not.
fn scorecard_of_published(
    key: &str,
    bytes: &[u8],
    keys: &Keys,
    published: &bus::Ledger,
) -> std::result::Result<ScorecardMessage, String> {
    let card = ScorecardMessage::from_json(bytes).ok_or("not a scorecard")?;
    if card.run != keys.run() || key != keys.scorecard(card.policy_version) {
        return Err(format!(
            "a scorecard of run {:?}, version {} on {key}",
            card.run, card.policy_version
        ));
    }
    match published.judge(&card) {
        bus::Verdict::Published => Ok(card),
        bus::Verdict::NotPublished(why) => Err(why),
        bus::Verdict::NotYet | bus::Verdict::BeforeJoining => Err(format!(
            "policy version {} at {} steps is not one this learner published",
            card.policy_version, card.env_steps
        )),
    }
}

/// An update whose statistics are not finite has broken the networks: the learner stops
/// with this error before it publishes or checkpoints them, so the last checkpoint (and the
/// weights the actors hold) stay the last good ones.
fn finite_stats(names: &[&str], stats: &[f64], updates: u64) -> Result<()> {
    match names.iter().zip(stats).find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some((name, v)) => Err(crate::Error::Diverged(format!(
            "{name} = {v} at update {updates}; the last checkpoint is the last good state"
        ))),
    }
}

/// The live counters in the last curve row's metrics, between rows.
fn refresh<A: Algorithm>(latest: &mut LearnerMetrics, learner: &Learner<A>, dropped: u64) {
    latest.inbox_dropped = dropped;
    latest.seconds = learner.seconds();
    latest.batches_rejected = learner.counters.rejected.total();
    latest.rejected = learner.counters.rejected;
    latest.batches_lost = learner.counters.batches_lost;
    latest.transitions_lost = learner.counters.transitions_lost;
    latest.updates = learner.algorithm.updates();
    latest.env_steps = learner.counters.env_steps;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_curve_row_shows_the_mean_of_the_updates_since_the_last_and_the_largest_of_a_max_statistic()
    {
        let names = ["losses/observation", "grad_norm", "grad_norm_max"];
        let mut window = StatWindow::default();
        assert!(window.values(&names).is_empty(), "no update, no values");
        for stats in [[0.2, 3.0, 3.0], [0.4, 11.0, 11.0], [0.3, 1.0, 1.0]] {
            window.add(&stats);
        }
        // Means (0.2 + 0.4 + 0.3) / 3 and (3 + 11 + 1) / 3; the largest norm, 11.
        let values = window.values(&names);
        assert!((values[0] - 0.3).abs() < 1e-12, "{values:?}");
        assert!((values[1] - 5.0).abs() < 1e-12, "{values:?}");
        assert_eq!(values[2], 11.0);
    }

    #[test]
    fn a_non_finite_statistic_stops_the_learner_naming_it() {
        let names = ["losses/critic", "alpha"];
        assert!(finite_stats(&names, &[0.5, 0.1], 7).is_ok());
        let err = finite_stats(&names, &[f64::NAN, 0.1], 7)
            .unwrap_err()
            .to_string();
        assert!(err.contains("losses/critic = NaN at update 7"), "{err}");
        let err = finite_stats(&names, &[0.5, f64::INFINITY], 8)
            .unwrap_err()
            .to_string();
        assert!(err.contains("alpha = inf"), "{err}");
    }
}
