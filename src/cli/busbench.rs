//! `armprior busbench`: transitions per second the learner takes in over Zenoh, against the
//! same stream taken in inside one process, side by side in one run.
//!
//! Every side runs the learner's own intake (`armprior_learner::intake::ingest`: postcard
//! decode, validation, replay push) on the same pre-encoded batches of real transitions. Over
//! Zenoh, `--actors` publishers on one session send reliably with congestion control Block,
//! over loopback, to a second session whose subscriber hands samples to an inbox that a
//! learner thread drains, exactly as in a run. The plain side is two peers over TCP. With
//! `--secure`, two more sides go through a router, as a deployment does: plain TCP, and the
//! credentials of `armprior secure init` (mutual TLS, passwords, the access-control list; an
//! actor's and a learner's config). Prints one JSON line per round and the best of each.

use std::time::{Duration, Instant};

use anyhow::bail;
use armprior_bus::{self as bus, BusOptions, Keys, Mode, TransitionBatch};
use armprior_common::transition::Transition;
use armprior_common::{Policy, RandomPolicy, ReachEnv};
use armprior_learner::intake::{ingest, Streams};
use armprior_learner::Counters;
use armprior_sac::ReplayBuffer;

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
    /// Loopback port for the second session to connect to (with --secure, this and the
    /// next two, for the routers).
    #[arg(long, default_value_t = 17447)]
    pub port: u16,
    /// Also measure through a router over plain TCP and over mutual TLS with passwords and
    /// the access-control list of `armprior secure init`.
    #[arg(long)]
    pub secure: bool,
}

/// Two sessions the stream goes between, and the router between them (if any).
struct Link {
    name: &'static str,
    sender: bus::Session,
    receiver: bus::Session,
    _router: Option<bus::Session>,
}

impl Link {
    fn peers(endpoint: &str) -> anyhow::Result<Self> {
        let sender = BusOptions {
            mode: Mode::Peer,
            listen: vec![endpoint.to_owned()],
            connect: Vec::new(),
            config_file: None,
        }
        .open()?;
        let receiver = BusOptions {
            mode: Mode::Peer,
            listen: Vec::new(),
            connect: vec![endpoint.to_owned()],
            config_file: None,
        }
        .open()?;
        Ok(Self {
            name: "tcp_peers",
            sender,
            receiver,
            _router: None,
        })
    }

    /// A router on `endpoint` and two clients of it, all with the files in `credentials`
    /// (router.json5, actor.json5, learner.json5) when given.
    fn routed(
        name: &'static str,
        endpoint: &str,
        credentials: Option<&std::path::Path>,
    ) -> anyhow::Result<Self> {
        let file = |role: &str| credentials.map(|d| d.join(format!("{role}.json5")));
        let router = BusOptions {
            mode: Mode::Router,
            listen: vec![endpoint.to_owned()],
            connect: Vec::new(),
            config_file: file("router"),
        }
        .open()?;
        let sender = BusOptions::client(endpoint)
            .with_config_file(file("actor"))
            .open()?;
        let receiver = BusOptions::client(endpoint)
            .with_config_file(file("learner"))
            .open()?;
        Ok(Self {
            name,
            sender,
            receiver,
            _router: Some(router),
        })
    }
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
            batch.sent = ((seq + 1) * size) as u64;
            while batch.len() < size {
                let action = policy.act(&obs);
                let step = env.step(&action).expect("finite random actions");
                batch.push(&Transition::of_step(&obs, &action, &step));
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

/// The sides after the in-process one: two peers over TCP, and with `--secure` a router over
/// plain TCP and one over mutual TLS with the credentials of `armprior secure init` (written
/// into `credentials`, a throwaway folder).
fn links(args: &BusbenchArgs, credentials: Option<&std::path::Path>) -> anyhow::Result<Vec<Link>> {
    let mut links = vec![Link::peers(&format!("tcp/127.0.0.1:{}", args.port))?];
    if let Some(credentials) = credentials {
        bus::secure::init(credentials, &bus::secure::InitOptions::default())?;
        links.push(Link::routed(
            "tcp_router",
            &format!("tcp/127.0.0.1:{}", args.port + 1),
            None,
        )?);
        links.push(Link::routed(
            "tls_acl_router",
            &format!("tls/localhost:{}", args.port + 2),
            Some(credentials),
        )?);
    }
    Ok(links)
}

/// One link as the bench uses it: the learner's inbox on the receiving session, and a
/// publisher per actor's stream on the sending one.
struct Side<S> {
    name: &'static str,
    inbox: bus::Subscription<S>,
    publishers: Vec<bus::Publisher>,
}

/// The learner's intake of one side, with what it fills: the replay and the counters.
struct Intake<'a> {
    checks: &'a armprior_learner::intake::Checks,
    replay: ReplayBuffer,
    counters: Counters,
    streams: Streams,
}

impl<'a> Intake<'a> {
    fn new(checks: &'a armprior_learner::intake::Checks, capacity: usize) -> Self {
        Self {
            checks,
            replay: ReplayBuffer::new(capacity),
            counters: Counters::default(),
            streams: Streams::new(),
        }
    }

    /// One encoded batch through the learner's own intake, into the replay.
    fn take(&mut self, bytes: &[u8], key: &str) -> anyhow::Result<()> {
        let replay = &mut self.replay;
        ingest(
            bytes,
            key,
            self.checks,
            &mut |batch, n| replay.push_batch(batch, n, false),
            &mut self.counters,
            &mut self.streams,
            u64::MAX,
        )
        .map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(())
    }
}

/// Transitions per second of the intake on the pre-encoded streams, inside one process.
fn in_process(
    streams: &[(String, Vec<Vec<u8>>)],
    keys: &Keys,
    mut intake: Intake,
    total: usize,
) -> anyhow::Result<f64> {
    let start = Instant::now();
    for (id, stream) in streams {
        let key = keys.transitions(id);
        for m in stream {
            intake.take(m, &key)?;
        }
    }
    Ok(total as f64 / start.elapsed().as_secs_f64())
}

/// What one side measured in a round.
struct OverBus {
    per_second: f64,
    batches_lost: u64,
    inbox_dropped: u64,
}

/// The streams over one side: publishers in threads, the learner's intake draining the inbox
/// until every transition is in (or 10 s pass without one).
fn over_bus<S>(
    side: &Side<S>,
    streams: &[(String, Vec<Vec<u8>>)],
    mut intake: Intake,
    total: usize,
) -> anyhow::Result<OverBus> {
    let start = Instant::now();
    let dropped_before = side.inbox.dropped();
    std::thread::scope(|s| -> anyhow::Result<()> {
        for ((_, stream), publisher) in streams.iter().zip(&side.publishers) {
            s.spawn(move || {
                for m in stream {
                    publisher.put_bytes(m.clone()).expect("a reliable put");
                }
            });
        }
        while (intake.counters.env_steps as usize) < total {
            let Some((key, bytes)) = side.inbox.recv_timeout(Duration::from_secs(10)) else {
                bail!(
                    "{}: only {} of {total} transitions arrived within 10 s of silence",
                    side.name,
                    intake.counters.env_steps
                );
            };
            intake.take(&bytes, &key)?;
        }
        Ok(())
    })?;
    Ok(OverBus {
        per_second: total as f64 / start.elapsed().as_secs_f64(),
        batches_lost: intake.counters.batches_lost,
        inbox_dropped: side.inbox.dropped() - dropped_before,
    })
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

    // Throwaway credentials, removed when the bench ends.
    let credentials = args.secure.then(tempfile::tempdir).transpose()?;
    let links = links(&args, credentials.as_ref().map(|d| d.path()))?;
    let keys = Keys::new("busbench")?;
    let mut sides = Vec::new();
    for link in &links {
        sides.push(Side {
            name: link.name,
            inbox: bus::subscribe(
                &link.receiver,
                &keys.all_transitions(),
                per_actor * args.actors + 16,
            )?,
            publishers: streams
                .iter()
                .map(|(id, _)| bus::publisher(&link.sender, &keys.transitions(id), true))
                .collect::<Result<Vec<_>, _>>()?,
        });
    }
    // Let the sessions exchange their subscriptions before timing.
    std::thread::sleep(Duration::from_millis(500));

    let mut best = vec![0.0f64; 1 + sides.len()];
    for round in 0..args.rounds {
        let mut rates = vec![(
            "in_process",
            in_process(&streams, &keys, Intake::new(&checks, capacity), total)?,
        )];
        let (mut lost, mut dropped) = (0, 0);
        for side in &sides {
            let measured = over_bus(side, &streams, Intake::new(&checks, capacity), total)?;
            rates.push((side.name, measured.per_second));
            lost += measured.batches_lost;
            dropped += measured.inbox_dropped;
        }
        let fields: Vec<String> = rates
            .iter()
            .map(|(name, rate)| format!("\"{name}_per_second\": {rate:.0}"))
            .collect();
        println!(
            "{{\"round\": {round}, \"transitions\": {total}, \"batch\": {}, \"actors\": {}, {}, \
             \"lost_batches\": {lost}, \"inbox_dropped\": {dropped}}}",
            config.bus.batch_transitions,
            args.actors,
            fields.join(", ")
        );
        for (b, (_, rate)) in best.iter_mut().zip(&rates) {
            *b = b.max(*rate);
        }
    }
    print_best(&sides, &best, args.secure);
    drop(sides);
    for link in &links {
        bus::close(&link.sender);
        bus::close(&link.receiver);
    }
    Ok(())
}

/// The last line: each side's best round, and the ratios the benchmark reports.
fn print_best<S>(sides: &[Side<S>], best: &[f64], secure: bool) {
    let names = std::iter::once("in_process").chain(sides.iter().map(|side| side.name));
    let mut fields: Vec<String> = names
        .zip(best)
        .map(|(name, rate)| format!("\"best_{name}_per_second\": {rate:.0}"))
        .collect();
    fields.push(format!(
        "\"tcp_peers_over_in_process\": {:.3}",
        best[1] / best[0]
    ));
    if secure {
        fields.push(format!(
            "\"tls_acl_router_over_tcp_router\": {:.3}",
            best[3] / best[2]
        ));
    }
    println!("{{{}}}", fields.join(", "));
}
