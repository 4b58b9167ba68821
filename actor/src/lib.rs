//! An actor: simulates one or more arms with the agent of the run (SAC's policy network in
//! pure Rust, or PlaNet's planner) on the weights the learner publishes, and streams the
//! transitions to the learner over the bus.
//!
//! Until the first weights arrive it explores with uniform random actions (the learner first
//! publishes once learning has started). Transitions go out in batches of
//! `bus.batch_transitions`, and at every episode end with that episode's summary, each batch
//! with the actor's next sequence number. An actor never has more than `bus.max_in_flight`
//! transitions the learner has not acknowledged; beyond that it waits, which is what lets the
//! learner hold its update-to-data ratio. Malformed weights are refused and counted, and the
//! actor keeps acting with its last good policy. A planning agent also takes decision-time
//! cost weights from `armprior/<run>/planner/costs` (JSON); malformed ones are refused and
//! counted the same way.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use armprior_bus::{
    self as bus, ActorMetrics, Agent, EpisodeSummary, Keys, RejectCounts, Session, TransitionBatch,
    JSON_SCHEMA,
};
use armprior_common::transition::Transition;
use armprior_common::{
    Algo, Config, CostWeights, Observation, Policy, RandomPolicy, ReachEnv, Validated,
};

/// What stops an actor: the bus, or the environment refusing an action.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Bus(#[from] armprior_bus::Error),
    #[error(transparent)]
    Core(#[from] armprior_common::Error),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Who this actor is, which episodes it runs and what it trusts.
#[derive(Debug, Clone)]
pub struct ActorOptions {
    /// Its name (one key chunk of at most [`MAX_NAME`] characters), e.g. `a0` or
    /// `host-1234-9f3a`: it seeds the episodes. On the bus the actor is `NAME.SESSION` (its
    /// Zenoh session id), so a restarted actor is a new stream to the learner.
    pub id: String,
    /// Episode numbers start here (a resumed run passes its step count so no episode seed
    /// repeats).
    pub first_episode: u64,
    /// What weights must be signed with.
    pub verify: bus::Verify,
    /// Messages refused before the actor began (replies to its config query), counted in
    /// its metrics with the rest.
    pub refused_before: RejectCounts,
}

/// The longest actor name: with `.` and a 32-digit session id it makes one 64-character chunk.
pub const MAX_NAME: usize = 31;

/// The actor's id on the bus: its name and its session.
pub fn bus_id(name: &str, session: &Session) -> String {
    format!("{name}.{}", bus::session_id(session))
}

/// What an actor did, when it stops.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ActorReport {
    pub env_steps: u64,
    pub episodes: u64,
    pub successes: u64,
    pub weights_rejected: u64,
    pub policy_version: u64,
}

/// The seed of episode `n` of actor `id` in a run seeded with `run_seed`: distinct streams per
/// actor without any actor knowing how many others there are.
pub fn episode_seed(run_seed: u64, id: &str, n: u64) -> u64 {
    // FNV-1a over the id, then a splitmix64 finaliser over everything.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
    }
    let mut z =
        h ^ run_seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ n.wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

struct Arm {
    env: ReachEnv,
    obs: Observation,
    seed: u64,
    steps: u32,
    episode_return: f64,
}

/// Sent batches the learner has not acknowledged yet.
#[derive(Default)]
struct FlowControl {
    unacked: VecDeque<(u64, u64)>,
    in_flight: u64,
    /// Since when the actor has been waiting while the learner does not list it.
    unknown_since: Option<Instant>,
    /// Transitions given up on: sent while no learner took them in.
    unacknowledged: u64,
}

impl FlowControl {
    fn sent(&mut self, seq: u64, len: u64) {
        self.unacked.push_back((seq, len));
        self.in_flight += len;
    }

    /// Applies the learner's acknowledgement: `next` is one past the last sequence number it
    /// took in from this actor, or `None` when it does not know this actor (it started after
    /// the actor, or restarted from a checkpoint). Unknown for `patience` while waiting: the
    /// window is given up on and counted.
    fn acknowledge(&mut self, next: Option<u64>, blocked: bool, patience: Duration) {
        match next {
            Some(next) => {
                self.unknown_since = None;
                while let Some(&(seq, len)) = self.unacked.front() {
                    if seq >= next {
                        break;
                    }
                    self.unacked.pop_front();
                    self.in_flight -= len;
                }
            }
            None if blocked => {
                let since = *self.unknown_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= patience {
                    self.unacknowledged += self.in_flight;
                    self.unacked.clear();
                    self.in_flight = 0;
                    self.unknown_since = None;
                }
            }
            None => {}
        }
    }
}

/// Runs an actor on `session` with `agent` until the learner says the run is done or `stop`
/// is set.
pub fn run(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &ActorOptions,
    agent: &mut dyn Agent,
    stop: &AtomicBool,
) -> Result<ActorReport> {
    bus::chunk("actor id", &options.id)?;
    if options.id.len() > MAX_NAME {
        return Err(bus::Error::Invalid(format!(
            "actor id {:?}: at most {MAX_NAME} characters (the bus adds the session id)",
            options.id
        ))
        .into());
    }
    let me = bus_id(&options.id, session);
    let _span = tracing::info_span!("actor", id = %me).entered();
    let b = &config.bus;
    // Before the weights subscription, whose late-joiner cache answers at once.
    let mut gate = bus::WeightsGate::watch(session, keys, options.verify)?;
    let weights_inbox = bus::subscribe_weights(session, keys, config.train.algo, 16)?;
    let costs_inbox = bus::subscribe(session, &keys.planner_costs(), 16)?;
    let progress_inbox = bus::subscribe(session, &keys.progress(), 64)?;
    let transitions = bus::publisher(session, &keys.transitions(&me), true)?;
    let metrics_key = keys.metrics("actor", &me);
    let _alive = bus::alive(session, keys, "actor", &me)?;

    let seed = config.train.seed;
    // SAC learns the costs from its reward; PlaNet's model learns the task reward alone and
    // its planner adds the costs (config.costs, or later weights from the bus) at decision time.
    let reward_costs = match config.train.algo {
        Algo::Sac => config.costs,
        Algo::Planet => CostWeights::default(),
    };
    let mut episode = options.first_episode;
    let mut arms: Vec<Arm> = (0..config.train.arms_per_actor)
        .map(|_| {
            let mut env = ReachEnv::new(config.env.clone(), reward_costs);
            let s = episode_seed(seed, &options.id, episode);
            episode += 1;
            let obs = env.reset(s).0;
            Arm {
                env,
                obs,
                seed: s,
                steps: 0,
                episode_return: 0.0,
            }
        })
        .collect();
    let mut explore = RandomPolicy::new(episode_seed(seed, &options.id, u64::MAX));
    for (i, arm) in arms.iter().enumerate() {
        agent.reset(i, arm.seed);
    }
    let mut report = ActorReport::default();
    let mut rejected = options.refused_before;
    let mut flow = FlowControl::default();
    let mut seq = 0u64;
    let mut sent = 0u64;
    let mut batch = TransitionBatch::new(&me, seq);
    let start = Instant::now();
    let mut last_metrics = Instant::now();
    let mut waiting = Duration::ZERO;
    let patience = Duration::from_secs_f64((50.0 * b.progress_period).max(1.0));
    let mut done = false;
    let mut weight_refusals = bus::RefusalLog::new("weights");
    let mut progress_refusals = bus::RefusalLog::new("a progress message");
    let mut cost_refusals = bus::RefusalLog::new("cost weights");

    while !done && !stop.load(Ordering::Relaxed) {
        // New weights: keep the newest that validates.
        while let Some((_, bytes)) = weights_inbox.try_recv() {
            match agent.apply_weights(&bytes, &mut gate) {
                Ok(update) => done |= update.last,
                Err(refused) => {
                    refused.count(&mut rejected);
                    report.weights_rejected += 1;
                    weight_refusals.refused(&me, &refused);
                }
            }
        }
        bus::take_cost_weights(&costs_inbox, agent, &mut rejected, &mut cost_refusals, &me);
        let blocked = flow.in_flight + (b.batch_transitions as u64) > b.max_in_flight;
        // Blocked: sleep until the learner's next acknowledgement (it publishes one every
        // bus.progress_period), rather than poll.
        let first = if blocked {
            let t = Instant::now();
            let message = progress_inbox.recv_timeout(Duration::from_millis(50));
            waiting += t.elapsed();
            message
        } else {
            None
        };
        for (_, bytes) in first
            .into_iter()
            .chain(std::iter::from_fn(|| progress_inbox.try_recv()))
        {
            match gate.progress(&bytes) {
                Ok(progress) => {
                    done |= progress.done;
                    let mine = progress
                        .acked
                        .iter()
                        .find(|(id, _)| *id == me)
                        .map(|&(_, next)| next);
                    flow.acknowledge(mine, blocked, patience);
                }
                Err(reject) => {
                    rejected.count(&reject);
                    progress_refusals.refused(&keys.progress(), &reject);
                }
            }
        }
        if last_metrics.elapsed().as_secs_f64() >= b.metrics_period {
            last_metrics = Instant::now();
            let metrics = ActorMetrics {
                schema: JSON_SCHEMA,
                run: keys.run().to_owned(),
                role: "actor".into(),
                id: me.clone(),
                seconds: start.elapsed().as_secs_f64(),
                env_steps: report.env_steps,
                episodes: report.episodes,
                success_rate: report.successes as f64 / report.episodes.max(1) as f64,
                policy_version: report.policy_version,
                weights_rejected: report.weights_rejected,
                rejected,
                inbox_dropped: weights_inbox.dropped()
                    + costs_inbox.dropped()
                    + progress_inbox.dropped(),
                waiting_seconds: waiting.as_secs_f64(),
            };
            bus::put_json(session, &metrics_key, &metrics);
        }
        if done {
            break;
        }
        if flow.in_flight + (b.batch_transitions as u64) > b.max_in_flight {
            continue;
        }

        // One control step of every arm.
        let ready = agent.version();
        let version = ready.unwrap_or(0);
        report.policy_version = version;
        let mut episode_ended = false;
        for (i, arm) in arms.iter_mut().enumerate() {
            let action = match ready {
                Some(_) => agent.act(i, &arm.obs),
                None => explore.act(&arm.obs),
            };
            let step = arm.env.step(&action)?;
            batch.push(&Transition::of_step(&arm.obs, &action, &step));
            report.env_steps += 1;
            arm.steps += 1;
            arm.episode_return += step.reward;
            arm.obs = step.obs;
            if step.terminated || step.truncated {
                batch.episodes.push(EpisodeSummary {
                    seed: arm.seed,
                    steps: arm.steps,
                    episode_return: arm.episode_return,
                    success: step.terminated,
                });
                report.episodes += 1;
                report.successes += u64::from(step.terminated);
                arm.seed = episode_seed(seed, &options.id, episode);
                episode += 1;
                arm.steps = 0;
                arm.episode_return = 0.0;
                arm.obs = arm.env.reset(arm.seed).0;
                agent.reset(i, arm.seed);
                episode_ended = true;
            }
        }
        batch.policy_version = version;
        if batch.len() >= b.batch_transitions || episode_ended {
            sent += batch.len() as u64;
            batch.sent = sent;
            transitions.put(&batch)?;
            flow.sent(seq, batch.len() as u64);
            seq += 1;
            batch = TransitionBatch::new(&me, seq);
        }
    }
    tracing::info!(
        actor = %me,
        steps = report.env_steps,
        episodes = report.episodes,
        unacknowledged = flow.unacknowledged,
        "actor stopping"
    );
    Ok(report)
}
