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

use armprior_agent::Agent;
use armprior_bus::{
    self as bus, ActorMetrics, EpisodeSummary, Keys, RejectCounts, Session, TransitionBatch,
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
    // 64-bit FNV-1a over the id, then a splitmix64 finaliser over everything.
    let h = armprior_common::hash::fnv1a_64(id.as_bytes());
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
    /// Whether one more full batch of `batch` transitions would put more than
    /// `max_in_flight` unacknowledged ones in flight (`bus.batch_transitions`,
    /// `bus.max_in_flight`): the actor then waits for the learner.
    fn blocked(&self, batch: usize, max_in_flight: u64) -> bool {
        self.in_flight + batch as u64 > max_in_flight
    }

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

/// The episode number whose seed seeds an actor's uniform exploration before the first
/// weights: no actor runs that many episodes, so it is no episode's seed.
pub const EXPLORATION_EPISODE: u64 = u64::MAX;
/// The episode number whose seed seeds an actor's stochastic SAC policy, likewise no
/// episode's.
pub const POLICY_EPISODE: u64 = u64::MAX - 1;

/// Runs an actor on `session` with `agent` until the learner says the run is done or `stop`
/// is set.
///
/// Each pass takes in what the bus brought (weights, cost weights, the learner's
/// acknowledgements), puts the live metrics when due, and, unless too much is in flight,
/// steps every arm once and sends the batch when it is full or holds an episode's end.
pub fn run(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &ActorOptions,
    agent: &mut dyn Agent,
    stop: &AtomicBool,
) -> Result<ActorReport> {
    check_name(&options.id)?;
    let me = bus_id(&options.id, session);
    let _span = tracing::info_span!("actor", id = %me).entered();
    let b = &config.bus;
    // Before the weights subscription, whose late-joiner cache answers at once.
    let mut gate = bus::WeightsGate::watch(session, keys, options.verify)?;
    let weights = bus::subscribe_weights(session, keys, config.train.algo, 16)?;
    let costs = bus::subscribe(session, &keys.planner_costs(), 16)?;
    let progress = bus::subscribe(session, &keys.progress(), 64)?;
    let mut outbox = Outbox {
        publisher: bus::publisher(session, &keys.transitions(&me), true)?,
        batch: TransitionBatch::new(&me, 0),
        seq: 0,
        sent: 0,
        flow: FlowControl::default(),
    };
    let _alive = bus::alive(session, keys, "actor", &me)?;

    let mut arms = Arms::start(config, &options.id, options.first_episode, agent);
    let exploration_seed = episode_seed(config.train.seed, &options.id, EXPLORATION_EPISODE);
    let mut explore = RandomPolicy::new(exploration_seed);
    let mut ledger = Ledger {
        me: me.clone(),
        progress_key: keys.progress(),
        report: ActorReport::default(),
        rejected: options.refused_before,
        weight_refusals: bus::RefusalLog::new("weights"),
        progress_refusals: bus::RefusalLog::new("a progress message"),
        cost_refusals: bus::RefusalLog::new("cost weights"),
        waiting: Duration::ZERO,
    };
    let start = Instant::now();
    let mut last_metrics = Instant::now();
    let patience = Duration::from_secs_f64((50.0 * b.progress_period).max(1.0));
    let mut done = false;

    while !done && !stop.load(Ordering::Relaxed) {
        done |= ledger.take_weights(&weights, agent, &mut gate);
        armprior_agent::take_cost_weights(
            &costs,
            agent,
            &mut ledger.rejected,
            &mut ledger.cost_refusals,
            &me,
        );
        let blocked = outbox.flow.blocked(b.batch_transitions, b.max_in_flight);
        done |= ledger.take_progress(&progress, &gate, &mut outbox.flow, blocked, patience);
        if last_metrics.elapsed().as_secs_f64() >= b.metrics_period {
            last_metrics = Instant::now();
            let dropped = weights.dropped() + costs.dropped() + progress.dropped();
            let metrics = ledger.metrics(keys, &me, start.elapsed(), dropped);
            bus::put_json(session, &keys.metrics("actor", &me), &metrics);
        }
        if done {
            break;
        }
        if outbox.flow.blocked(b.batch_transitions, b.max_in_flight) {
            continue;
        }
        let episode_ended =
            arms.step(agent, &mut explore, &mut outbox.batch, &mut ledger.report)?;
        if outbox.batch.len() >= b.batch_transitions || episode_ended {
            outbox.send(&me)?;
        }
    }
    tracing::info!(
        actor = %me,
        steps = ledger.report.env_steps,
        episodes = ledger.report.episodes,
        unacknowledged = outbox.flow.unacknowledged,
        "actor stopping"
    );
    Ok(ledger.report)
}

/// An actor's name is one key chunk of at most [`MAX_NAME`] characters.
fn check_name(name: &str) -> Result<()> {
    bus::chunk("actor id", name)?;
    if name.len() > MAX_NAME {
        return Err(bus::Error::Invalid(format!(
            "actor id {name:?}: at most {MAX_NAME} characters (the bus adds the session id)"
        ))
        .into());
    }
    Ok(())
}

/// The episode numbers an actor's arms draw their seeds from, in order.
struct Episodes {
    run_seed: u64,
    name: String,
    next: u64,
}

impl Episodes {
    /// The seed of the next episode, which is then taken.
    fn next_seed(&mut self) -> u64 {
        let seed = episode_seed(self.run_seed, &self.name, self.next);
        self.next += 1;
        seed
    }
}

/// The actor's arms, each in its episode.
struct Arms {
    arms: Vec<Arm>,
    episodes: Episodes,
}

impl Arms {
    /// `train.arms_per_actor` arms in episodes `first_episode`, `first_episode + 1`, ...,
    /// and the agent's arms reset to their seeds.
    fn start(config: &Config, name: &str, first_episode: u64, agent: &mut dyn Agent) -> Self {
        // SAC learns the costs from its reward; PlaNet's model learns the task reward alone
        // and its planner adds the costs (config.costs, or later weights from the bus) at
        // decision time.
        let reward_costs = match config.train.algo {
            Algo::Sac => config.costs,
            Algo::Planet => CostWeights::default(),
        };
        let mut episodes = Episodes {
            run_seed: config.train.seed,
            name: name.to_owned(),
            next: first_episode,
        };
        let arms: Vec<Arm> = (0..config.train.arms_per_actor)
            .map(|_| {
                let mut env = ReachEnv::new(config.env.clone(), reward_costs);
                let seed = episodes.next_seed();
                let obs = env.reset(seed).0;
                Arm {
                    env,
                    obs,
                    seed,
                    steps: 0,
                    episode_return: 0.0,
                }
            })
            .collect();
        for (i, arm) in arms.iter().enumerate() {
            agent.reset(i, arm.seed);
        }
        Self { arms, episodes }
    }

    /// One control step of every arm into `batch`, with the agent's actions once it has
    /// weights and `explore`'s before. An episode that ends puts its summary into the batch
    /// and `report`, and its arm starts the next episode. Whether any ended.
    fn step(
        &mut self,
        agent: &mut dyn Agent,
        explore: &mut RandomPolicy,
        batch: &mut TransitionBatch,
        report: &mut ActorReport,
    ) -> Result<bool> {
        let ready = agent.version();
        let version = ready.unwrap_or(0);
        report.policy_version = version;
        let mut episode_ended = false;
        for (i, arm) in self.arms.iter_mut().enumerate() {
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
                arm.seed = self.episodes.next_seed();
                arm.steps = 0;
                arm.episode_return = 0.0;
                arm.obs = arm.env.reset(arm.seed).0;
                agent.reset(i, arm.seed);
                episode_ended = true;
            }
        }
        batch.policy_version = version;
        Ok(episode_ended)
    }
}

/// The actor's stream to the learner: the batch being filled, its sequence number, the
/// transitions sent so far, and what is in flight.
struct Outbox {
    publisher: bus::Publisher,
    batch: TransitionBatch,
    seq: u64,
    sent: u64,
    flow: FlowControl,
}

impl Outbox {
    /// Sends the batch with the count sent so far, and starts the next.
    fn send(&mut self, me: &str) -> Result<()> {
        let len = self.batch.len() as u64;
        self.sent += len;
        self.batch.sent = self.sent;
        self.publisher.put(&self.batch)?;
        self.flow.sent(self.seq, len);
        self.seq += 1;
        self.batch = TransitionBatch::new(me, self.seq);
        Ok(())
    }
}

/// What the actor did and refused, for its report and live metrics.
struct Ledger {
    /// The actor's id on the bus.
    me: String,
    /// Where progress messages come from, as refusals name it.
    progress_key: String,
    report: ActorReport,
    rejected: RejectCounts,
    weight_refusals: bus::RefusalLog,
    progress_refusals: bus::RefusalLog,
    cost_refusals: bus::RefusalLog,
    /// Time spent blocked, waiting for the learner's acknowledgements.
    waiting: Duration,
}

impl Ledger {
    /// The weights that came in, each applied or refused and counted (the agent keeps the
    /// newest that validates). Whether they were the run's last.
    fn take_weights(
        &mut self,
        inbox: &bus::Inbox,
        agent: &mut dyn Agent,
        gate: &mut bus::WeightsGate,
    ) -> bool {
        let mut last = false;
        while let Some((_, bytes)) = inbox.try_recv() {
            match agent.apply_weights(&bytes, gate) {
                Ok(update) => last |= update.last,
                Err(refused) => {
                    refused.count(&mut self.rejected);
                    self.report.weights_rejected += 1;
                    self.weight_refusals.refused(&self.me, &refused);
                }
            }
        }
        last
    }

    /// The learner's progress messages: each believed one acknowledges this actor's batches
    /// in `flow`. Blocked, it first sleeps until the next (the learner publishes one every
    /// `bus.progress_period`, at most 50 ms here) rather than poll. Whether the learner said
    /// the run is done.
    fn take_progress(
        &mut self,
        inbox: &bus::Inbox,
        gate: &bus::WeightsGate,
        flow: &mut FlowControl,
        blocked: bool,
        patience: Duration,
    ) -> bool {
        let first = if blocked {
            let t = Instant::now();
            let message = inbox.recv_timeout(Duration::from_millis(50));
            self.waiting += t.elapsed();
            message
        } else {
            None
        };
        let mut done = false;
        for (_, bytes) in first
            .into_iter()
            .chain(std::iter::from_fn(|| inbox.try_recv()))
        {
            match gate.progress(&bytes) {
                Ok(progress) => {
                    done |= progress.done;
                    let mine = progress
                        .acked
                        .iter()
                        .find(|(id, _)| *id == self.me)
                        .map(|&(_, next)| next);
                    flow.acknowledge(mine, blocked, patience);
                }
                Err(reject) => {
                    self.rejected.count(&reject);
                    self.progress_refusals.refused(&self.progress_key, &reject);
                }
            }
        }
        done
    }

    fn metrics(&self, keys: &Keys, me: &str, running: Duration, dropped: u64) -> ActorMetrics {
        let report = &self.report;
        ActorMetrics {
            schema: JSON_SCHEMA,
            run: keys.run().to_owned(),
            role: "actor".into(),
            id: me.to_owned(),
            seconds: running.as_secs_f64(),
            env_steps: report.env_steps,
            episodes: report.episodes,
            success_rate: report.successes as f64 / report.episodes.max(1) as f64,
            policy_version: report.policy_version,
            weights_rejected: report.weights_rejected,
            rejected: self.rejected,
            inbox_dropped: dropped,
            waiting_seconds: self.waiting.as_secs_f64(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acknowledged_batches_leave_the_window_and_an_unknown_learner_is_given_up_on_only_while_blocked(
    ) {
        let mut flow = FlowControl::default();
        for seq in 0..3 {
            flow.sent(seq, 10);
        }
        assert_eq!(flow.in_flight, 30);
        // The learner took in batches 0 and 1 (next = 2): 10 left in flight.
        flow.acknowledge(Some(2), true, Duration::ZERO);
        assert_eq!((flow.in_flight, flow.unacked.len()), (10, 1));
        // A learner that does not list this actor is waited for while not blocked...
        flow.acknowledge(None, false, Duration::ZERO);
        assert_eq!((flow.in_flight, flow.unacknowledged), (10, 0));
        // ... and within the patience while blocked ...
        flow.acknowledge(None, true, Duration::from_secs(3600));
        assert_eq!((flow.in_flight, flow.unacknowledged), (10, 0));
        // ... and once it has run out (here a patience of none), the window is given up on
        // and counted.
        flow.acknowledge(None, true, Duration::ZERO);
        assert_eq!((flow.in_flight, flow.unacknowledged), (0, 10));
        assert!(flow.unacked.is_empty() && flow.unknown_since.is_none());
    }

    #[test]
    fn an_actor_waits_once_one_more_batch_would_pass_the_in_flight_limit() {
        let mut flow = FlowControl::default();
        // Batches of 32 under a limit of 64: two may be in flight, not three.
        assert!(!flow.blocked(32, 64));
        flow.sent(0, 32);
        assert!(!flow.blocked(32, 64));
        flow.sent(1, 32);
        assert!(flow.blocked(32, 64));
        // A short batch (an episode's end) counts by its length.
        let mut flow = FlowControl::default();
        flow.sent(0, 33);
        assert!(flow.blocked(32, 64));
    }

    #[test]
    fn each_arm_takes_the_next_episode_number_of_the_actor() {
        let mut episodes = Episodes {
            run_seed: 7,
            name: "a0".into(),
            next: 5,
        };
        assert_eq!(episodes.next_seed(), episode_seed(7, "a0", 5));
        // The value every run's episode 5 of actor "a0" at seed 7 has drawn: 64-bit FNV-1a
        // of "a0", xored with 7 x 0x9e3779b97f4a7c15 and 5 x 0xbf58476d1ce4e5b9, through
        // splitmix64's finaliser (worked out in Python from those definitions).
        assert_eq!(episode_seed(7, "a0", 5), 0x0778_b3d6_6121_46b0);
        assert_eq!(episodes.next_seed(), episode_seed(7, "a0", 6));
        assert_eq!(episodes.next, 7);
    }

    #[test]
    fn a_name_too_long_for_one_key_chunk_with_the_session_is_refused() {
        assert!(check_name(&"a".repeat(MAX_NAME)).is_ok());
        let err = check_name(&"a".repeat(MAX_NAME + 1))
            .unwrap_err()
            .to_string();
        assert!(err.contains("at most 31 characters"), "{err}");
        assert!(check_name("a/b").is_err());
    }
}
