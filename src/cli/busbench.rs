//! `armprior busbench`: transitions per second the learner takes in over Zenoh, against the
//! same stream taken in inside one process, side by side in one run.
//!
//! Both sides run the learner's own intake (`armprior_learner::intake::ingest`: postcard decode,
//! validation, replay push) on the same pre-encoded batches of real transitions. Over Zenoh,
//! `--actors` publishers on one peer session send reliably with congestion control Block, over
//! TCP loopback, to a second peer session whose subscriber hands samples to an inbox that a
//! learner thread drains, exactly as in a run. Prints one JSON line per round and the best.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use anyhow::bail;
use armprior_bus::{self as bus, BusOptions, Keys, Mode, TransitionBatch};
use armprior_common::transition::Transition;
use armprior_common::{Policy, RandomPolicy, ReachEnv};
use armprior_learner::intake::ingest;
use armprior_learner::Counters;
use armprior_learner::ReplayBuffer;

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct BusbenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Transitions per round.
    #[arg(long, default_value_t = 200_000)]
    pub transitions: usize,
    /// Publishing actors (each its own key and sequence).
    #[arg(long, default_value_t = 1)]
    pub actors: usize,
    /// Rounds; the best of each side is reported.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Loopback port for the second session to connect to.
    #[arg(long, default_value_t = 17447)]
    pub port: u16,
}

/// `count` encoded batches of real transitions (random actions) from actor `id`.
fn messages(config: &armprior_common::Config, id: &str, count: usize) -> Vec<Vec<u8>> {
    let mut env = ReachEnv::new(config.env.clone(), config.costs);
    let mut policy = RandomPolicy::new(1);
    let mut episode = 0;
    let (mut obs, _) = env.reset(episode);
    let size = config.bus.batch_transitions;
    (0..count)
        .map(|seq| {
            let mut batch = TransitionBatch::new(id, seq as u64);
            while batch.len() < size {
                let action = policy.act(&obs);
                let step = env.step(&action).expect("finite random actions");
                batch.push(&Transition {
                    obs: obs.to_array(),
                    action: action.map(|a| a as f32),
                    reward: step.reward as f32,
                    next_obs: step.obs.to_array(),
                    terminated: step.terminated,
                    truncated: step.truncated,
                });
                obs = step.obs;
                if step.terminated || step.truncated {
                    episode += 1;
                    obs = env.reset(episode).0;
                }
            }
            bus::encode(&batch)
        })
        .collect()
}

pub fn run(args: BusbenchArgs) -> anyhow::Result<()> {
    let config = args.config.resolve()?;
    let per_actor = args.transitions / config.bus.batch_transitions / args.actors.max(1);
    if per_actor == 0 {
        bail!("--transitions must cover at least one batch per actor");
    }
    let streams: Vec<(String, Vec<Vec<u8>>)> = (0..args.actors)
        .map(|k| {
            let id = format!("a{k}");
            let m = messages(&config, &id, per_actor);
            (id, m)
        })
        .collect();
    let total = per_actor * args.actors * config.bus.batch_transitions;
    let capacity = config.sac.replay_capacity;
    let checks = armprior_learner::intake::Checks::new(&config);

    let endpoint = format!("tcp/127.0.0.1:{}", args.port);
    let sender = BusOptions {
        mode: Mode::Peer,
        listen: vec![endpoint.clone()],
        connect: Vec::new(),
    }
    .open()?;
    let receiver = BusOptions {
        mode: Mode::Peer,
        listen: Vec::new(),
        connect: vec![endpoint.clone()],
    }
    .open()?;
    let keys = Keys::new("busbench")?;
    let inbox = bus::subscribe(
        &receiver,
        &keys.all_transitions(),
        per_actor * args.actors + 16,
    )?;
    let publishers = streams
        .iter()
        .map(|(id, _)| bus::publisher(&sender, &keys.transitions(id), true))
        .collect::<Result<Vec<_>, _>>()?;
    // Let the two sessions exchange their subscriptions before timing.
    std::thread::sleep(Duration::from_millis(500));

    let mut best = (0.0f64, 0.0f64);
    for round in 0..args.rounds {
        // In one process: the learner's intake on the same bytes.
        let mut replay = ReplayBuffer::new(capacity);
        let mut counters = Counters::default();
        let mut acked = BTreeMap::new();
        let start = Instant::now();
        for (_, stream) in &streams {
            for m in stream {
                ingest(
                    m,
                    &checks,
                    &mut |batch, n| replay.push_batch(batch, n, false),
                    &mut counters,
                    &mut acked,
                    u64::MAX,
                )
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
        }
        let local = total as f64 / start.elapsed().as_secs_f64();

        // Over Zenoh: publishers in threads, the learner's intake draining the inbox.
        let mut replay = ReplayBuffer::new(capacity);
        let mut counters = Counters::default();
        let mut acked = BTreeMap::new();
        let start = Instant::now();
        let dropped_before = inbox.dropped();
        std::thread::scope(|s| -> anyhow::Result<()> {
            for ((_, stream), publisher) in streams.iter().zip(&publishers) {
                s.spawn(move || {
                    for m in stream {
                        publisher.put_bytes(m.clone()).expect("a reliable put");
                    }
                });
            }
            while (counters.env_steps as usize) < total {
                let Some((_, bytes)) = inbox.recv_timeout(Duration::from_secs(10)) else {
                    bail!(
                        "over zenoh: only {} of {total} transitions arrived within 10 s of silence",
                        counters.env_steps
                    );
                };
                ingest(
                    &bytes,
                    &checks,
                    &mut |batch, n| replay.push_batch(batch, n, false),
                    &mut counters,
                    &mut acked,
                    u64::MAX,
                )
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            }
            Ok(())
        })?;
        let over_bus = total as f64 / start.elapsed().as_secs_f64();
        println!(
            "{{\"round\": {round}, \"transitions\": {total}, \"batch\": {}, \"actors\": {}, \
             \"in_process_per_second\": {local:.0}, \"zenoh_per_second\": {over_bus:.0}, \
             \"lost_batches\": {}, \"inbox_dropped\": {}}}",
            config.bus.batch_transitions,
            args.actors,
            counters.batches_lost,
            inbox.dropped() - dropped_before
        );
        best = (best.0.max(local), best.1.max(over_bus));
    }
    println!(
        "{{\"best_in_process_per_second\": {:.0}, \"best_zenoh_per_second\": {:.0}, \
         \"zenoh_over_in_process\": {:.3}}}",
        best.0,
        best.1,
        best.1 / best.0
    );
    bus::close(&sender);
    bus::close(&receiver);
    Ok(())
}
