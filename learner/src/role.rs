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

use crate::algorithm::{Algorithm, Stat, Summary};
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

/// The update statistics since the last curve row, each summarised as its [`Stat`] says
/// (the mean of the window's updates, or their largest). Empty while no update was taken.
#[derive(Debug, Default, Clone)]
struct StatWindow {
    /// Each statistic with the sum and the largest of its values in the window.
    slots: Vec<(Stat, f64, f64)>,
    updates: u64,
}

impl StatWindow {
    fn add(&mut self, stats: &[(Stat, f64)]) {
        for &(stat, v) in stats {
            match self.slots.iter_mut().find(|(s, ..)| *s == stat) {
                Some((_, sum, max)) => {
                    *sum += v;
                    *max = max.max(v);
                }
                None => self.slots.push((stat, v, v)),
            }
        }
        self.updates += 1;
    }

    /// Each statistic by name as its summary says (none before the first update).
    fn values(&self) -> Vec<(&'static str, f64)> {
        let n = self.updates.max(1) as f64;
        self.slots
            .iter()
            .map(|&(stat, sum, max)| {
                let value = match stat.summary {
                    Summary::Mean => sum / n,
                    Summary::Max => max,
                };
                (stat.name, value)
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
    /// A new learner, or (resuming) the one `options.out`'s checkpoint holds.
    fn open(config: &Validated<Config>, options: &LearnerOptions) -> Result<Self> {
        let (algorithm, counters) = if options.resume {
            checkpoint::load::<A>(config, &options.out)?
        } else {
            (A::create(config)?, Counters::default())
        };
        Ok(Self {
            algorithm,
            counters,
            seconds_before: counters.seconds,
            started: Instant::now(),
        })
    }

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
    fn update(&mut self, rng: &mut ChaCha8Rng) -> Result<Vec<(Stat, f64)>> {
        let stats = self.algorithm.update(rng);
        finite_stats(&stats, self.algorithm.updates())?;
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
            losses: window
                .stats
                .values()
                .into_iter()
                .map(|(name, v)| (name.to_owned(), v))
                .collect(),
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
///
/// Each pass of the loop does one piece of work ([`next_work`]: an update owed, or a batch
/// taken in), then what fell due at the step count (weights for the evaluator, a curve row,
/// a checkpoint), then the bus's housekeeping ([`Role::housekeeping`]).
pub fn run<A: Algorithm>(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &LearnerOptions,
    stop: &AtomicBool,
    mut on_log: impl FnMut(&LearnerMetrics, Option<f64>),
) -> Result<Counters> {
    std::fs::create_dir_all(&options.out).map_err(io(&options.out))?;
    // The learner exists before the role subscribes to anything: a resumed one loads its
    // checkpoint (replay and all) first.
    let learner = Learner::<A>::open(config, options)?;
    let inbox = bus::subscribe(session, &keys.all_transitions(), transition_limits(config))?;
    let cards = bus::subscribe(session, &keys.all_scorecards(), 64)?;
    let actor_metrics = bus::subscribe(session, &keys.metrics("actor", "*"), 256)?;
    // Receivers believe weights and progress only from this session while its token lives.
    let me = bus::session_id(session);
    let _alive = bus::alive(session, keys, "learner", &me)?;
    let ears = Ears {
        transitions: &inbox,
        cards: &cards,
        // Actors going away (a kill -9 included), and what each last said it had stepped.
        actors: bus::watch_role(session, keys, "actor")?,
        actor_metrics: &actor_metrics,
        reported: BTreeMap::new(),
        refusals: bus::RefusalLog::new("a transitions message"),
        card_refusals: bus::RefusalLog::new("a scorecard"),
    };
    let mut role = Role::open(session, keys, config, options, learner, me, ears)?;
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        let env_steps = role.learner.counters.env_steps;
        match next_work(stopping, &role.scheduler, env_steps) {
            Work::Finish => break,
            Work::Stop => role.take_owed_updates()?,
            Work::Update => role.update()?,
            Work::Receive => role.receive(config),
        }
        let due = role.scheduler.take_due();
        if due.eval && !stopping {
            role.publish_for_evaluation()?;
        }
        let env_steps = role.learner.counters.env_steps;
        if row_now(due.row, stopping, role.curve.last_step(), env_steps) {
            role.write_row(&mut on_log)?;
        }
        if stopping {
            break;
        }
        if due.checkpoint {
            role.learner.save(options)?;
        }
        role.housekeeping()?;
    }
    role.finish(config, stop)
}

/// The limits of the transitions inbox: `bus.inbox_capacity` messages, `bus.inbox_bytes` in
/// all, and no message larger than the largest batch an actor of this run can send.
fn transition_limits(config: &Config) -> InboxLimits {
    let (t, b) = (&config.train, &config.bus);
    InboxLimits {
        messages: b.inbox_capacity,
        bytes: b.inbox_bytes,
        message_bytes: TransitionBatch::max_encoded_len(b.batch_transitions, t.arms_per_actor),
    }
}

/// One pass's piece of work, in this order of precedence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Work {
    /// A stop was asked for: take the updates the data in hand owes, then write the stop's
    /// row and leave.
    Stop,
    /// The budget is in and every update it owes is taken.
    Finish,
    /// An update is owed before anything else is taken in.
    Update,
    /// Wait (at most `bus.progress_period`) for the next batch of transitions.
    Receive,
}

fn next_work(stopping: bool, scheduler: &Scheduler, env_steps: u64) -> Work {
    if stopping {
        Work::Stop
    } else if scheduler.finished(env_steps) {
        Work::Finish
    } else if scheduler.update_owed() {
        Work::Update
    } else {
        Work::Receive
    }
}

/// Whether this pass writes a curve row: when one fell due, and at a stop whose steps the
/// curve does not end at yet, so a stop ends the curve at the steps its checkpoint holds.
/// Rows wait for the updates owed, so a stop that came between the budget's last batch and
/// its last update used to lose the budget's row, and the resumed run, already at its
/// budget, wrote none: a sweep's trial resumed from there ended its curve at 2820 of 3000
/// steps (seen once in tests/sweep.rs).
fn row_now(due: bool, stopping: bool, curve_ends_at: Option<u64>, env_steps: u64) -> bool {
    due || (stopping && curve_ends_at.unwrap_or(0) < env_steps)
}

/// What the role hears: transitions, scorecards, and the actors coming and going.
struct Ears<'a> {
    transitions: &'a bus::Inbox,
    cards: &'a bus::Inbox,
    actors: bus::Roster,
    actor_metrics: &'a bus::Inbox,
    /// The steps each actor taking part last said (in its metrics) it had taken.
    reported: BTreeMap<String, u64>,
    refusals: bus::RefusalLog,
    card_refusals: bus::RefusalLog,
}

/// The learner role between passes of its loop: the learner, its schedule and curve, what it
/// hears and what it says.
struct Role<'a, A> {
    session: &'a Session,
    keys: &'a Keys,
    options: &'a LearnerOptions,
    learner: Learner<A>,
    scheduler: Scheduler,
    rng: ChaCha8Rng,
    curve: CurveWriter,
    checks: intake::Checks,
    streams: Streams,
    window: Window,
    /// The last curve row's metrics, refreshed between rows for the live metrics.
    latest: LearnerMetrics,
    /// The success rate of the latest scorecard believed.
    last_eval: Option<f64>,
    ears: Ears<'a>,
    publication: Publication,
    progress: bus::Publisher,
    metrics_key: String,
    /// This session's id: what receivers believe the weights and progress of.
    me: String,
    last_progress: Instant,
    last_metrics: Instant,
    progress_period: Duration,
    metrics_period: Duration,
    span: tracing::span::EnteredSpan,
}

impl<'a, A: Algorithm> Role<'a, A> {
    /// The role of `learner`: its curve, schedule and publishers.
    fn open(
        session: &'a Session,
        keys: &'a Keys,
        config: &Validated<Config>,
        options: &'a LearnerOptions,
        learner: Learner<A>,
        me: String,
        ears: Ears<'a>,
    ) -> Result<Self> {
        let (t, b) = (&config.train, &config.bus);
        let counters = learner.counters;
        let stat_names: Vec<&str> = learner.algorithm.stats().iter().map(|s| s.name).collect();
        let curve = CurveWriter::open(
            &options.out,
            &stat_names,
            options.resume,
            counters.env_steps,
        )?;
        let seed = t.seed ^ armprior_common::seeds::LEARNER ^ counters.env_steps.rotate_left(17);
        let publication = Publication {
            weights: WeightsPublisher::new(session, keys, learner.algorithm.algo())?,
            announce: bus::publisher(session, &keys.published(), true)?,
            signer: options.signer.clone(),
            ledger: bus::Ledger::default(),
            recent: bus::PublishedVersions {
                learner: me.clone(),
                versions: Vec::new(),
            },
        };
        let window = Window::starting(&learner.counters, learner.algorithm.updates());
        let latest = learner.metrics(keys, &options.id, &window, (0, 0));
        Ok(Self {
            session,
            keys,
            options,
            scheduler: Scheduler::new(A::schedule(config), t),
            rng: ChaCha8Rng::seed_from_u64(seed),
            curve,
            checks: intake::Checks::new(config),
            streams: Streams::new(),
            window,
            latest,
            last_eval: None,
            ears,
            publication,
            progress: bus::publisher(session, &keys.progress(), false)?,
            metrics_key: keys.metrics("learner", &options.id),
            me,
            last_progress: Instant::now(),
            last_metrics: Instant::now(),
            progress_period: Duration::from_secs_f64(b.progress_period),
            metrics_period: Duration::from_secs_f64(b.metrics_period),
            span: tracing::info_span!("updates", from_step = counters.env_steps).entered(),
            learner,
        })
    }

    /// One owed update, its statistics into the window, and the weights out when their
    /// period says.
    fn update(&mut self) -> Result<()> {
        let stats = self.learner.update(&mut self.rng)?;
        self.window.stats.add(&stats);
        if self.scheduler.updated(self.learner.algorithm.updates()) {
            self.publication.publish(&self.learner, &self.me, false)?;
        }
        Ok(())
    }

    /// At a stop, the updates the data in hand owes (at most a batch's worth) go into the
    /// checkpoint: a resumed run owes nothing for steps it took in before the stop. Their
    /// statistics go into the stop's curve row, as every update's go into its row.
    fn take_owed_updates(&mut self) -> Result<()> {
        while self.scheduler.update_owed() {
            let stats = self.learner.update(&mut self.rng)?;
            self.window.stats.add(&stats);
            self.scheduler.updated(self.learner.algorithm.updates());
        }
        tracing::info!(
            steps = self.learner.counters.env_steps,
            "learner stopped: checkpointing"
        );
        Ok(())
    }

    /// The next batch of transitions, if one comes within a progress period: taken in
    /// through [`intake::ingest`], or refused and counted.
    fn receive(&mut self, config: &Config) {
        let Some((key, bytes)) = self.ears.transitions.recv_timeout(self.progress_period) else {
            return;
        };
        let before = self.learner.counters.env_steps;
        let algorithm = &mut self.learner.algorithm;
        let intake = intake::ingest(
            &bytes,
            &key,
            &self.checks,
            &mut |batch, n| algorithm.push_batch(batch, n),
            &mut self.learner.counters,
            &mut self.streams,
            config.train.steps,
        );
        match intake {
            Ok(batch) => self.window.add(&batch),
            Err(reject) => {
                self.learner.counters.rejected.count(&reject);
                self.ears.refusals.refused(&key, &reject);
            }
        }
        self.scheduler
            .took_in(before, self.learner.counters.env_steps);
    }

    /// The weights for the evaluator at an evaluation period (once there are any).
    fn publish_for_evaluation(&mut self) -> Result<()> {
        if self.learner.algorithm.updates() > 0 {
            self.publication.publish(&self.learner, &self.me, false)?;
        }
        Ok(())
    }

    /// A curve row: the scorecards that came in since the last (the latest believed one's
    /// success), the window's metrics to `metrics.csv` and `on_log`, and a new window.
    fn write_row(&mut self, on_log: &mut impl FnMut(&LearnerMetrics, Option<f64>)) -> Result<()> {
        while let Some((key, card)) = self.ears.cards.try_recv() {
            match scorecard_of_published(&key, &card, self.keys, &self.publication.ledger) {
                Ok(card) => self.last_eval = Some(card.success_rate),
                Err(why) => {
                    self.ears.card_refusals.refused(&key, &why);
                }
            }
        }
        let extra = (self.ears.transitions.dropped(), self.streams.len());
        self.latest = self
            .learner
            .metrics(self.keys, &self.options.id, &self.window, extra);
        self.curve.write(&self.latest, self.last_eval)?;
        on_log(&self.latest, self.last_eval);
        self.window = Window::starting(&self.learner.counters, self.learner.algorithm.updates());
        let from_step = self.learner.counters.env_steps;
        // The old span ends before the new one is entered.
        self.span = tracing::Span::none().entered();
        self.span = tracing::info_span!("updates", from_step).entered();
        Ok(())
    }

    /// What the bus needs between pieces of work: acknowledgements every progress period,
    /// the actors' reports, the transitions lost with actors that left, and the live metrics
    /// every metrics period.
    fn housekeeping(&mut self) -> Result<()> {
        if self.last_progress.elapsed() >= self.progress_period {
            self.last_progress = Instant::now();
            self.acknowledge(false)?;
        }
        self.note_actor_reports();
        self.forget_departed_actors();
        if self.last_metrics.elapsed() >= self.metrics_period {
            self.last_metrics = Instant::now();
            self.put_live_metrics();
        }
        Ok(())
    }

    /// Acknowledges every actor's batches taken in (their flow control), with the learner's
    /// counts; `done` once the run is finished.
    fn acknowledge(&self, done: bool) -> Result<()> {
        let acked = if done {
            Vec::new()
        } else {
            self.streams
                .iter()
                .map(|(k, s)| (k.clone(), s.next))
                .collect()
        };
        self.progress.put(&Progress {
            learner: self.me.clone(),
            env_steps: self.learner.counters.env_steps,
            updates: self.learner.algorithm.updates(),
            acked,
            done,
        })?;
        Ok(())
    }

    /// The steps each actor taking part says it has taken, from its live metrics.
    fn note_actor_reports(&mut self) {
        while let Some((_, bytes)) = self.ears.actor_metrics.try_recv() {
            if let Ok(m) = serde_json::from_slice::<bus::ActorMetrics>(&bytes) {
                if self.streams.contains_key(&m.id) {
                    self.ears.reported.insert(m.id, m.env_steps);
                }
            }
        }
    }

    /// Actors that left: what one had stepped by its last metrics but never sent is lost
    /// with it, and counted.
    fn forget_departed_actors(&mut self) {
        while let Some((id, up)) = self.ears.actors.try_recv() {
            if up {
                continue;
            }
            if let Some(stream) = self.streams.remove(&id) {
                let reported = self.ears.reported.remove(&id).unwrap_or(0);
                let lost = reported.saturating_sub(stream.accounted);
                self.learner.counters.transitions_lost += lost;
                tracing::warn!(actor = %id, transitions_lost = lost, "an actor left the run");
            }
        }
    }

    fn put_live_metrics(&mut self) {
        refresh(
            &mut self.latest,
            &self.learner,
            self.ears.transitions.dropped(),
            self.streams.len(),
        );
        bus::put_json(self.session, &self.metrics_key, &self.latest);
    }

    /// The end, finished or stopped: the checkpoint; when the budget is in, the final
    /// weights, the last acknowledgement, and (if asked) the wait for their scorecard; the
    /// last live metrics.
    fn finish(mut self, config: &Config, stop: &AtomicBool) -> Result<Counters> {
        self.span = tracing::Span::none().entered();
        self.learner.save(self.options)?;
        if self.learner.counters.env_steps >= config.train.steps {
            self.publication.publish(&self.learner, &self.me, true)?;
            self.acknowledge(true)?;
            if self.options.await_final_scorecard {
                let wait = Duration::from_secs_f64(config.bus.final_scorecard_wait);
                await_final_scorecard(
                    self.ears.cards,
                    self.keys,
                    &self.publication.ledger,
                    stop,
                    wait,
                );
            }
        }
        self.put_live_metrics();
        Ok(self.learner.counters())
    }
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
fn finite_stats(stats: &[(Stat, f64)], updates: u64) -> Result<()> {
    match stats.iter().find(|(_, v)| !v.is_finite()) {
        None => Ok(()),
        Some((stat, v)) => Err(crate::Error::Diverged(format!(
            "{} = {v} at update {updates}; the last checkpoint is the last good state",
            stat.name
        ))),
    }
}

/// The live counters in the last curve row's metrics, between rows.
fn refresh<A: Algorithm>(
    latest: &mut LearnerMetrics,
    learner: &Learner<A>,
    dropped: u64,
    actors: usize,
) {
    latest.inbox_dropped = dropped;
    latest.actors = actors as u64;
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
        let stats = [
            Stat::mean("losses/observation"),
            Stat::mean("grad_norm"),
            Stat::max("grad_norm_max"),
        ];
        let mut window = StatWindow::default();
        assert!(window.values().is_empty(), "no update, no values");
        for values in [[0.2, 3.0, 3.0], [0.4, 11.0, 11.0], [0.3, 1.0, 1.0]] {
            let update: Vec<(Stat, f64)> = stats.into_iter().zip(values).collect();
            window.add(&update);
        }
        // Means (0.2 + 0.4 + 0.3) / 3 and (3 + 11 + 1) / 3; the largest norm, 11.
        let values = window.values();
        let names: Vec<&str> = values.iter().map(|(name, _)| *name).collect();
        assert_eq!(names, ["losses/observation", "grad_norm", "grad_norm_max"]);
        assert!((values[0].1 - 0.3).abs() < 1e-12, "{values:?}");
        assert!((values[1].1 - 5.0).abs() < 1e-12, "{values:?}");
        assert_eq!(values[2].1, 11.0);
    }

    /// What a statistic is summarised by is its kind, not its name: a mean named `*_max`
    /// is still a mean, and a largest under any name still the largest.
    #[test]
    fn a_statistic_is_summarised_by_its_kind_whatever_its_name() {
        let (mean, max) = (Stat::mean("peak_max"), Stat::max("norm"));
        let mut window = StatWindow::default();
        window.add(&[(mean, 1.0), (max, 4.0)]);
        window.add(&[(mean, 3.0), (max, 2.0)]);
        assert_eq!(window.values(), [("peak_max", 2.0), ("norm", 4.0)]);
    }

    /// A budget of 100 steps, an update per step from the first.
    fn scheduler() -> Scheduler {
        let train = armprior_common::config::TrainConfig {
            steps: 100,
            ..Default::default()
        };
        let schedule = crate::algorithm::Schedule {
            learning_starts: 0,
            update_to_data_ratio: 1.0,
            weight_publish_period: 1000,
        };
        Scheduler::new(schedule, &train)
    }

    #[test]
    fn each_pass_takes_a_stop_then_the_end_then_an_owed_update_then_a_batch() {
        let mut s = scheduler();
        // Nothing in yet: wait for a batch; a stop comes first whatever is owed.
        assert_eq!(next_work(false, &s, 0), Work::Receive);
        assert_eq!(next_work(true, &s, 0), Work::Stop);
        // A batch of 60 owes 60 updates: they come before the next batch.
        s.took_in(0, 60);
        assert_eq!(next_work(false, &s, 60), Work::Update);
        assert_eq!(next_work(true, &s, 60), Work::Stop);
        for u in 1..=60 {
            s.updated(u);
        }
        assert_eq!(next_work(false, &s, 60), Work::Receive);
        // The budget's last 40 steps are in, but the run ends only after their 40 updates.
        s.took_in(60, 100);
        assert_eq!(next_work(false, &s, 100), Work::Update);
        for u in 61..=100 {
            s.updated(u);
        }
        assert_eq!(next_work(false, &s, 100), Work::Finish);
        assert_eq!(next_work(true, &s, 100), Work::Stop);
    }

    #[test]
    fn a_stop_writes_a_row_only_where_the_curve_does_not_end_at_its_steps() {
        // A row that fell due is written, stopping or not.
        assert!(row_now(true, false, Some(250), 500));
        assert!(row_now(true, true, Some(500), 500));
        // A stop at 2820 steps of a curve that ends at 2500 (or has no row) writes one.
        assert!(row_now(false, true, Some(2500), 2820));
        assert!(row_now(false, true, None, 2820));
        // Not where the curve already ends at the stop's steps, nor at 0 steps in.
        assert!(!row_now(false, true, Some(2820), 2820));
        assert!(!row_now(false, true, None, 0));
        // Without a stop, only when due.
        assert!(!row_now(false, false, Some(2500), 2820));
    }

    #[test]
    fn a_non_finite_statistic_stops_the_learner_naming_it() {
        let (critic, alpha) = (Stat::mean("losses/critic"), Stat::mean("alpha"));
        assert!(finite_stats(&[(critic, 0.5), (alpha, 0.1)], 7).is_ok());
        let err = finite_stats(&[(critic, f64::NAN), (alpha, 0.1)], 7)
            .unwrap_err()
            .to_string();
        assert!(err.contains("losses/critic = NaN at update 7"), "{err}");
        let err = finite_stats(&[(critic, 0.5), (alpha, f64::INFINITY)], 8)
            .unwrap_err()
            .to_string();
        assert!(err.contains("alpha = inf"), "{err}");
    }
}
