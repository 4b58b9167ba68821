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

    let mut links = vec![Link::peers(&format!("tcp/127.0.0.1:{}", args.port))?];
    // Throwaway credentials, removed when the bench ends.
    let credentials = args.secure.then(tempfile::tempdir).transpose()?;
    if let Some(credentials) = &credentials {
        bus::secure::init(credentials.path(), &bus::secure::InitOptions::default())?;
        links.push(Link::routed(
            "tcp_router",
            &format!("tcp/127.0.0.1:{}", args.port + 1),
            None,
        )?);
        links.push(Link::routed(
            "tls_acl_router",
            &format!("tls/localhost:{}", args.port + 2),
            Some(credentials.path()),
        )?);
    }
    let keys = Keys::new("busbench")?;
    let mut sides = Vec::new();
    for link in &links {
        let inbox = bus::subscribe(
            &link.receiver,
            &keys.all_transitions(),
            per_actor * args.actors + 16,
        )?;
        let publishers = streams
            .iter()
            .map(|(id, _)| bus::publisher(&link.sender, &keys.transitions(id), true))
            .collect::<Result<Vec<_>, _>>()?;
        sides.push((link.name, inbox, publishers));
    }
    // Let the sessions exchange their subscriptions before timing.
    std::thread::sleep(Duration::from_millis(500));
    let intake =
        |bytes: &[u8], key: &str, replay: &mut ReplayBuffer, state: &mut (Counters, Streams)| {
            ingest(
                bytes,
                key,
                &checks,
                &mut |batch, n| replay.push_batch(batch, n, false),
                &mut state.0,
                &mut state.1,
                u64::MAX,
            )
            .map_err(|e| anyhow::anyhow!("{e}"))
        };

    let mut best = vec![0.0f64; 1 + sides.len()];
    for round in 0..args.rounds {
        // In one process: the learner's intake on the same bytes.
        let mut replay = ReplayBuffer::new(capacity);
        let mut state = (Counters::default(), Streams::new());
        let start = Instant::now();
        for (id, stream) in &streams {
            let key = keys.transitions(id);
            for m in stream {
                intake(m, &key, &mut replay, &mut state)?;
            }
        }
        let mut rates = vec![("in_process", total as f64 / start.elapsed().as_secs_f64())];
        let mut lost = 0;
        let mut dropped = 0;

        // Over Zenoh: publishers in threads, the learner's intake draining the inbox.
        for (name, inbox, publishers) in &sides {
            let mut replay = ReplayBuffer::new(capacity);
            let mut state = (Counters::default(), Streams::new());
            let start = Instant::now();
            let dropped_before = inbox.dropped();
            std::thread::scope(|s| -> anyhow::Result<()> {
                for ((_, stream), publisher) in streams.iter().zip(publishers) {
                    s.spawn(move || {
                        for m in stream {
                            publisher.put_bytes(m.clone()).expect("a reliable put");
                        }
                    });
                }
                while (state.0.env_steps as usize) < total {
                    let Some((key, bytes)) = inbox.recv_timeout(Duration::from_secs(10)) else {
                        bail!(
                            "{name}: only {} of {total} transitions arrived within 10 s of silence",
                            state.0.env_steps
                        );
                    };
                    intake(&bytes, &key, &mut replay, &mut state)?;
                }
                Ok(())
            })?;
            rates.push((name, total as f64 / start.elapsed().as_secs_f64()));
            lost += state.0.batches_lost;
            dropped += inbox.dropped() - dropped_before;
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
    let names: Vec<&str> = std::iter::once("in_process")
        .chain(sides.iter().map(|(name, _, _)| *name))
        .collect();
    let mut fields: Vec<String> = names
        .iter()
        .zip(&best)
        .map(|(name, rate)| format!("\"best_{name}_per_second\": {rate:.0}"))
        .collect();
    fields.push(format!(
        "\"tcp_peers_over_in_process\": {:.3}",
        best[1] / best[0]
    ));
    if args.secure {
        fields.push(format!(
            "\"tls_acl_router_over_tcp_router\": {:.3}",
            best[3] / best[2]
        ));
    }
    println!("{{{}}}", fields.join(", "));
    drop(sides);
    for link in &links {
        bus::close(&link.sender);
        bus::close(&link.receiver);
    }
    Ok(())
}
