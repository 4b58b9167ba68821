//! The distributed roles, one process each: `armprior learner | planner | actor | evaluator |
//! router | watch`. `planner` is the learner role of a PlaNet run (the model trainer). Roles are Zenoh clients of a router (`armprior router` or a real `zenohd`), so N
//! actors do not gossip into a full mesh. The learner owns the run's config and answers for
//! it on the bus; actors and evaluators take it from there.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::Context as _;
use armprior_actor::ActorOptions;
use armprior_bus::{self as bus, BusOptions, Keys, Mode, Session};

use super::ConfigArgs;

/// Where the run lives on the bus.
#[derive(clap::Args, Debug, Clone)]
pub struct BusArgs {
    /// The router (or zenohd) to connect to, e.g. tcp/127.0.0.1:7447, or tls/router:7447
    /// with a secure config.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: String,
    /// The run's name on the bus.
    #[arg(long)]
    pub run: String,
    /// A Zenoh config file (JSON5, as zenohd -c takes), such as the ROLE.json5 that
    /// `armprior secure init` writes: TLS certificates, password and the weights key.
    /// armprior's own settings (mode, endpoints) are merged over it.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

impl BusArgs {
    /// Opens the session of one of `roles`; with it, what the config file says it trusts.
    fn open(&self, roles: &[&str]) -> anyhow::Result<(Session, Keys, bus::Trust)> {
        let keys = Keys::new(&self.run)?;
        let options = BusOptions::client(&self.connect).with_config_file(self.zenoh_config.clone());
        let trust = options.trust()?;
        trust.check_role(roles)?;
        trust.check_scope(Some(&self.run))?;
        secure_endpoints(&trust, std::slice::from_ref(&self.connect))?;
        let session = options
            .open()
            .with_context(|| format!("is a router listening on {}?", self.connect))?;
        Ok((session, keys, trust))
    }
}

/// The run's config from its learner, verified with the key these credentials hold, within
/// `wait` seconds (the actor's and evaluator's `--wait`).
fn fetch_config(
    session: &Session,
    keys: &Keys,
    trust: &bus::Trust,
    wait: f64,
) -> anyhow::Result<bus::FetchedConfig> {
    Ok(bus::fetch_config(
        session,
        keys,
        trust.verify()?,
        Duration::from_secs_f64(wait),
    )?)
}

/// Credentials from `secure init` speak TLS only: a tcp/ endpoint would fail to connect with
/// a less helpful message.
fn secure_endpoints(trust: &bus::Trust, endpoints: &[String]) -> anyhow::Result<()> {
    if trust.role.is_none() {
        return Ok(());
    }
    match endpoints.iter().find(|e| !e.starts_with("tls/")) {
        Some(e) => anyhow::bail!(
            "endpoint {e}: the secure config speaks TLS only; write it as tls/HOST:PORT \
             (HOST one of the names the router's certificate was made for, `secure init --hosts`)"
        ),
        None => Ok(()),
    }
}

/// The learner role's arguments (`learner` and `planner`; they need libtorch).
#[derive(clap::Args, Debug)]
pub struct LearnerArgs {
    #[command(flatten)]
    pub bus: BusArgs,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Environment steps to train for [config: train.steps].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Seed of the run [config: train.seed].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run folder [default: runs/RUN].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue from the run folder's checkpoint (under its config.toml).
    #[arg(long, conflicts_with_all = ["config", "control", "costs", "seed", "auto_resume"])]
    pub resume: bool,
    /// Resume when the run folder holds a checkpoint (its config.toml then wins over the
    /// config arguments), else start afresh: what a restarted container wants.
    #[arg(long)]
    pub auto_resume: bool,
    /// Replace the run that the run folder holds (its checkpoint, policy, curve and
    /// scorecards are deleted first); without it (or --resume), such a folder is refused.
    #[arg(long, conflicts_with_all = ["resume", "auto_resume"])]
    pub overwrite: bool,
}

/// `armprior planner`: the learner role with `train.algo = planet`.
#[cfg(feature = "torch")]
pub fn planner(mut args: LearnerArgs) -> anyhow::Result<()> {
    if args.resume {
        return learner(args);
    }
    // (With --auto-resume and a checkpoint, the folder's config.toml names the algorithm.)
    args.config.algo = Some(armprior_common::Algo::Planet);
    learner(args)
}

#[cfg(feature = "torch")]
pub fn learner(args: LearnerArgs) -> anyhow::Result<()> {
    use super::run_folder::{self, Claim};
    use armprior_learner::LearnerOptions;
    use std::sync::atomic::Ordering;
    // The run's name and folder are checked before anything is written anywhere.
    Keys::new(&args.bus.run)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&args.bus.run));
    let resume = args.resume || (args.auto_resume && armprior_learner::checkpoint::exists(&out));
    let claim = Claim::from_flags(resume, args.overwrite);
    run_folder::claim(&out, claim, "--out")?;
    if resume && !args.resume {
        eprintln!(
            "{} holds a checkpoint: resuming it under its config.toml",
            out.display()
        );
    }
    let config = if resume {
        run_folder::resumed_config(&out, args.steps)?
    } else {
        args.config.resolve_with(|config| {
            if let Some(seed) = args.seed {
                config.train.seed = seed;
            }
            if let Some(steps) = args.steps {
                config.train.steps = steps;
            }
        })?
    };
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("config.toml"), config.to_toml())?;
    super::set_torch_threads(config.train.torch_threads);
    // Either learner role's credentials serve both algorithms: their grants are the same.
    let (session, keys, trust) = args.bus.open(&["learner", "planner"])?;
    let signer = trust.signer()?.map(std::sync::Arc::new);
    if let Some(signer) = &signer {
        eprintln!("signing weights with key {}", signer.public_key().hex());
    }
    let _server = bus::serve_config(&session, &keys, &config, signer.as_deref())?;
    let options = LearnerOptions {
        out: out.clone(),
        resume,
        id: "l0".into(),
        signer,
        await_final_scorecard: true,
    };
    let stop = super::stop::on_signal()?;
    let counters =
        super::agents::run_learner(&session, &keys, &config, &options, &stop, |m, eval| {
            eprintln!(
                "steps {} updates {} ({:.0}/s, {:.0} transitions/s) success {:.0}%{} rejected {}",
                m.env_steps,
                m.updates,
                m.updates_per_second,
                m.transitions_per_second,
                100.0 * m.success_rate,
                eval.map_or(String::new(), |e| format!(" eval {:.0}%", 100.0 * e)),
                m.batches_rejected
            );
        })?;
    bus::close(&session);
    if stop.load(Ordering::Relaxed) {
        eprintln!(
            "learner stopped at {} steps, {} updates; checkpointed: continue with \
             `armprior learner --resume --out {}`",
            counters.env_steps,
            counters.updates,
            out.display()
        );
        return Ok(());
    }
    eprintln!(
        "learner done: {} steps, {} updates in {:.0} s; wrote {}",
        counters.env_steps,
        counters.updates,
        counters.seconds,
        out.display()
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct ActorArgs {
    #[command(flatten)]
    pub bus: BusArgs,
    /// Id on the bus [default: HOSTNAME-PID-RANDOM].
    #[arg(long)]
    pub id: Option<String>,
    /// Seconds to wait for the learner's config.
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
}

fn default_id(prefix: &str) -> String {
    let host = std::fs::read_to_string("/etc/hostname").unwrap_or_default();
    // At most 16 + 1 + 7 + 1 + 4 = 29 characters, within armprior_actor::MAX_NAME.
    let host: String = host
        .trim()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-')
        .take(16)
        .collect();
    let host = if host.is_empty() {
        prefix.to_owned()
    } else {
        host
    };
    // The random part gives a restarted container (same hostname, PID 1) its own episode
    // seeds; the bus tells its stream apart by its session id.
    format!(
        "{host}-{}-{:04x}",
        std::process::id(),
        rand::random::<u16>()
    )
}

pub fn actor(args: ActorArgs) -> anyhow::Result<()> {
    let (session, keys, trust) = args.bus.open(&["actor"])?;
    let fetched = fetch_config(&session, &keys, &trust, args.wait)?;
    let config = fetched.config;
    super::set_torch_threads(config.train.torch_threads);
    let options = ActorOptions {
        id: args.id.unwrap_or_else(|| default_id("actor")),
        first_episode: 0,
        verify: trust.verify()?,
        refused_before: fetched.refused,
    };
    let stop = super::stop::on_signal()?;
    let mut agent = super::agents::actor_agent(&config, &options.id)?;
    let report = armprior_actor::run(&session, &keys, &config, &options, agent.as_mut(), &stop)?;
    bus::close(&session);
    eprintln!(
        "actor {} done: {} steps, {} episodes ({} successful), policy version {}, {} weights refused",
        options.id,
        report.env_steps,
        report.episodes,
        report.successes,
        report.policy_version,
        report.weights_rejected
    );
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct EvaluatorArgs {
    #[command(flatten)]
    pub bus: BusArgs,
    /// Where to write the scorecards [default: runs/RUN].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Id on the bus [default: HOSTNAME-PID-RANDOM].
    #[arg(long)]
    pub id: Option<String>,
    /// Seconds to wait for the learner's config.
    #[arg(long, default_value_t = 60.0)]
    pub wait: f64,
    /// Replace the run that --out holds when it is not this run's folder (its config.toml
    /// differs from the learner's config); without it, such a folder is refused.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn evaluator(args: EvaluatorArgs) -> anyhow::Result<()> {
    let (session, keys, trust) = args.bus.open(&["evaluator"])?;
    let fetched = fetch_config(&session, &keys, &trust, args.wait)?;
    let config = fetched.config;
    super::set_torch_threads(config.train.torch_threads);
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(&args.bus.run));
    super::run_folder::claim_for_scores(&out, &config, args.overwrite, "--out")?;
    let id = args.id.unwrap_or_else(|| default_id("evaluator"));
    let stop = super::stop::on_signal()?;
    let mut agent = super::agents::evaluator_agent(&config)?;
    let options = armprior_evaluator::worker::WorkerOptions {
        out: Some(&out),
        id: &id,
        verify: trust.verify()?,
        refused_before: fetched.refused,
    };
    let card =
        armprior_evaluator::worker::run(&session, &keys, &config, agent.as_mut(), options, &stop)?;
    bus::close(&session);
    if let Some(card) = card {
        print!("{}", card.scorecard.to_markdown());
    }
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct RouterArgs {
    /// Where to accept connections, e.g. tcp/0.0.0.0:7447, or tls/0.0.0.0:7447 with the
    /// router.json5 of `armprior secure init`.
    #[arg(long, value_name = "ENDPOINT", default_value = "tcp/127.0.0.1:7447")]
    pub listen: Vec<String>,
    /// A Zenoh config file (JSON5, as zenohd -c takes), such as the router.json5 that
    /// `armprior secure init` writes (mutual TLS, passwords, access control).
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
}

pub fn router(args: RouterArgs) -> anyhow::Result<()> {
    let options = BusOptions {
        mode: Mode::Router,
        listen: args.listen.clone(),
        connect: Vec::new(),
        config_file: args.zenoh_config.clone(),
    };
    let trust = options.trust()?;
    trust.check_role(&["router"])?;
    trust.check_scope(None)?;
    secure_endpoints(&trust, &args.listen)?;
    let session = options.open()?;
    eprintln!(
        "armprior router {} listening on {}",
        session.zid(),
        args.listen.join(", ")
    );
    // SIGTERM ends it: as a container's PID 1 it would otherwise ignore the signal and
    // `docker-compose stop` would wait out its grace period (10 s) for a SIGKILL.
    let stop = super::stop::on_signal()?;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(100));
    }
    bus::close(&session);
    Ok(())
}

#[derive(clap::Args, Debug)]
pub struct WatchArgs {
    /// The router (or zenohd) to connect to, e.g. tcp/127.0.0.1:7447.
    #[arg(long, value_name = "ENDPOINT", required_unless_present = "sweep")]
    pub connect: Option<String>,
    /// The run's name on the bus.
    #[arg(long, required_unless_present = "sweep")]
    pub run: Option<String>,
    /// A Zenoh config file (JSON5), such as the ROLE.json5 of `armprior secure init`.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    /// Watch the live table of the sweep running in DIR instead of one run.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["connect", "run", "zenoh_config"])]
    pub sweep: Option<PathBuf>,
    /// Exit after the run's last scorecard (with --sweep: every trial's).
    #[arg(long)]
    pub until_done: bool,
}

/// Prints the run's live metrics (one line each), its scorecards (as tables), and roles as
/// they join and leave.
pub fn watch(args: WatchArgs) -> anyhow::Result<()> {
    if let Some(dir) = &args.sweep {
        let stop = super::stop::on_signal()?;
        return crate::sweep::live::watch(dir, args.until_done, &stop);
    }
    let bus = BusArgs {
        connect: args
            .connect
            .clone()
            .expect("clap requires --connect without --sweep"),
        run: args
            .run
            .clone()
            .expect("clap requires --run without --sweep"),
        zenoh_config: args.zenoh_config.clone(),
    };
    let (session, keys, _) = bus.open(&["watch", "operator"])?;
    let inbox = bus::subscribe(&session, &keys.all_metrics(), 1024)?;
    let cards = bus::subscribe(&session, &keys.all_scorecards(), 64)?;
    // Scorecards are shown only for versions the run's learner published (believed only
    // from a live learner session of the run).
    let learners = bus::Learners::watch(&session, &keys)?;
    let announced = bus::subscribe(&session, &keys.published(), 64)?;
    let mut judge = CardJudge::default();
    // Roles joining (liveliness token declared; history: those already up) and leaving.
    let _alive = bus::watch_alive(&session, &keys, |key, up| {
        println!("{key} {}", if up { "joined" } else { "left" });
    })?;
    eprintln!("watching {} (Ctrl-C to stop)", keys.all());
    let stop = super::stop::on_signal()?;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        if let Some((key, bytes)) = inbox.recv_timeout(Duration::from_millis(50)) {
            match serde_json::from_slice::<serde_json::Value>(&bytes) {
                Ok(v) => println!("{key} {}", summarise(&v)),
                Err(_) => println!("{key} (not JSON, {} bytes)", bytes.len()),
            }
        }
        while let Some((_, bytes)) = announced.try_recv() {
            match bus::decode::<bus::PublishedVersions>(&bytes) {
                Ok(message) if learners.is_live(&message.learner) => {
                    judge.ledger.record_all(&message)
                }
                Ok(message) => println!(
                    "{} from session {} refused: not a live learner of the run",
                    keys.published(),
                    message.learner
                ),
                Err(reject) => println!("{} refused: {reject}", keys.published()),
            }
        }
        while let Some((key, bytes)) = cards.try_recv() {
            match bus::ScorecardMessage::from_json(&bytes) {
                Some(card)
                    if card.run == keys.run() && key == keys.scorecard(card.policy_version) =>
                {
                    judge.pending.push((key, card))
                }
                Some(card) => println!(
                    "{key} refused: a scorecard of run {:?}, version {}",
                    card.run, card.policy_version
                ),
                None => println!("{key} (not a scorecard)"),
            }
        }
        for (key, card, verdict) in judge.ready() {
            let mark = match &verdict {
                bus::Verdict::Published => "",
                bus::Verdict::BeforeJoining => " (unconfirmed: published before this watch joined)",
                bus::Verdict::NotPublished(why) => {
                    println!("{key} refused: {why}");
                    continue;
                }
                bus::Verdict::NotYet => unreachable!("CardJudge::ready holds these back"),
            };
            println!(
                "{key}: policy {} after {} steps, success {:.0}%{}{mark}",
                card.policy_version,
                card.env_steps,
                100.0 * card.success_rate,
                if card.last { " (final)" } else { "" }
            );
            print!("{}", card.scorecard.to_markdown());
            if card.last && args.until_done && verdict == bus::Verdict::Published {
                return Ok(());
            }
        }
    }
    Ok(())
}

/// The scorecards `watch` has, judged against the versions the learner published: those not
/// yet published wait (the learner's message may come a moment after the scorecard), at most
/// [`CardJudge::PENDING`] of them, the oldest given up first.
#[derive(Default)]
struct CardJudge {
    ledger: bus::Ledger,
    pending: Vec<(String, bus::ScorecardMessage)>,
}

impl CardJudge {
    const PENDING: usize = 64;

    /// The cards that can be judged now, with their verdicts, in arrival order.
    fn ready(&mut self) -> Vec<(String, bus::ScorecardMessage, bus::Verdict)> {
        let mut ready = Vec::new();
        let mut waiting = Vec::new();
        for (key, card) in self.pending.drain(..) {
            match self.ledger.judge(&card) {
                bus::Verdict::NotYet => waiting.push((key, card)),
                verdict => ready.push((key, card, verdict)),
            }
        }
        let excess = waiting.len().saturating_sub(Self::PENDING);
        for (key, _) in waiting.drain(..excess) {
            println!("{key} dropped: its version was never published while it waited");
        }
        self.pending = waiting;
        ready
    }
}

/// `name=value` pairs of a metrics message's numbers, by name (nested ones, such as the
/// learner's `losses`, under their own names).
fn summarise(v: &serde_json::Value) -> String {
    let Some(map) = v.as_object() else {
        return v.to_string();
    };
    let number = |k: &str, v: &serde_json::Value| {
        let n = v.as_f64()?;
        Some(if n.fract() == 0.0 && n.abs() < 1e15 {
            format!("{k}={n:.0}")
        } else {
            format!("{k}={n:.4}")
        })
    };
    map.iter()
        .filter(|(k, _)| !matches!(k.as_str(), "schema" | "run" | "role" | "id"))
        .flat_map(|(k, v)| match (k.as_str(), v.as_object()) {
            ("losses", Some(inner)) => inner.iter().filter_map(|(k, v)| number(k, v)).collect(),
            _ => number(k, v).into_iter().collect::<Vec<_>>(),
        })
        .collect::<Vec<_>>()
        .join(" ")
}
