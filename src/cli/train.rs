//! `armprior train [--algo sac|planet]`: the embedded default. The learner (SAC's, or
//! PlaNet's model trainer), N actors and an evaluator run in one
//! process on one Zenoh peer session (multicast scouting off, no listener unless `--listen`),
//! through exactly the code the distributed roles run, so what a newcomer trains here is what
//! a cluster trains.
//!
//! Writes into the run folder: `config.toml`, `metrics.csv` (the learning curve),
//! `learning_curve.svg`, `policy.json` or `model.safetensors` (what `armprior eval --policy
//! DIR` loads),
//! `checkpoint/` (networks, optimisers, counters, replay), `scorecards/<version>.json` and the
//! final `scorecard.json`/`.md`. `--resume DIR` continues the run from its checkpoint.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use armprior_actor::ActorOptions;
use armprior_bus::{self as bus, BusOptions, Keys, Mode, Session};
use armprior_common::{Config, Validated};
use armprior_learner::{read_counters, LearnerOptions};
use indicatif::{ProgressBar, ProgressStyle};

use super::run_folder::{self, Claim};
use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Environment steps over all actors [config: train.steps, default 60000; PlaNet 18000].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Actors (each simulating train.arms_per_actor arms) [config: train.actors, default 4;
    /// PlaNet 1].
    #[arg(long)]
    pub actors: Option<usize>,
    /// Seed of the run [config: train.seed, default 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run folder [default: runs/RUN].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Run name on the bus [default: ALGO-CONTROL-COSTS-seedS].
    #[arg(long)]
    pub run: Option<String>,
    /// Also accept Zenoh connections here (e.g. tcp/127.0.0.1:7447), so outside subscribers
    /// (`armprior watch`, Python, `z_sub`) can attach and remote actors can join.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Also connect to this Zenoh endpoint (a router, or the live table of the sweep that
    /// started this run), so what the run publishes reaches it.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// Continue the run in DIR from its checkpoint (its config.toml; --steps may extend it).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "config", "control", "costs", "algo", "seed", "actors"])]
    pub resume: Option<PathBuf>,
    /// Replace the run that the output folder holds (its checkpoint, policy, curve and
    /// scorecards are deleted first); without it, such a folder is refused.
    #[arg(long, conflicts_with = "resume")]
    pub overwrite: bool,
}

/// The default run name: `ALGO-CONTROL-COSTS-seedS`, as one key chunk. A cost mix too long
/// for the 64 characters of a key chunk is named by a hash of its label instead
/// (`costs-1a2b3c4d`), so the default name is always valid and still tells mixes apart.
pub fn default_run_name(config: &Config) -> String {
    let name = |costs: &str| {
        format!(
            "{}-{}-{costs}-seed{}",
            config.train.algo, config.env.control, config.train.seed
        )
    };
    let label = config.costs.label();
    let full = name(&label.replace(['=', ','], "_"));
    if full.len() <= 64 {
        return full;
    }
    name(&format!("costs-{:08x}", bus::name_hash(&label)))
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let (config, out, resume) = match &args.resume {
        Some(dir) => (
            run_folder::resumed_config(dir, args.steps)?,
            dir.clone(),
            true,
        ),
        None => {
            let config = args.config.resolve_with(|config| {
                if let Some(steps) = args.steps {
                    config.train.steps = steps;
                }
                if let Some(actors) = args.actors {
                    config.train.actors = actors;
                }
                if let Some(seed) = args.seed {
                    config.train.seed = seed;
                }
            })?;
            let run = args
                .run
                .clone()
                .unwrap_or_else(|| default_run_name(&config));
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| Path::new("runs").join(&run));
            (config, out, false)
        }
    };
    let run = args
        .run
        .clone()
        .unwrap_or_else(|| default_run_name(&config));
    // The name and the folder are checked before anything is written anywhere.
    let keys = Keys::new(&run)?;
    let claim = Claim::from_flags(resume, args.overwrite);
    if claim == Claim::Fresh {
        run_folder::claim(&out, claim, "--out")?;
    }
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let _lock = lock_run_folder(&out)?;
    if claim == Claim::Overwrite {
        run_folder::claim(&out, claim, "--out")?;
    }
    std::fs::write(out.join("config.toml"), config.to_toml())?;
    super::set_torch_threads(config.train.torch_threads);
    let session = BusOptions {
        mode: Mode::Peer,
        listen: args.listen.clone(),
        connect: args.connect.clone(),
        config_file: None,
    }
    .open()?;
    // A key for this process alone: a peer that joins over --listen can read the weights and
    // the config but not forge them.
    let (signer, _) = bus::Signer::generate()?;
    let _config_server = bus::serve_config(&session, &keys, &config, Some(&signer))?;
    let stop = super::stop::on_signal()?;
    let result = train(&session, &keys, &config, &out, resume, signer, &stop);
    bus::close(&session);
    result
}

/// Holds `DIR/.lock` for the life of the run: two processes training into one folder would
/// interleave their checkpoints and curves. A sweep waits on it before it resumes a trial.
fn lock_run_folder(out: &Path) -> anyhow::Result<std::fs::File> {
    let path = out.join(".lock");
    let file =
        std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => bail!(
            "another armprior process is training into {} (it holds {}); wait for it or stop it",
            out.display(),
            path.display()
        ),
        // flock(2) is what the lock relies on: local filesystems and NFS (Linux emulates it
        // there with byte-range locks that hold across clients) have it; Lustre mounted
        // without -o flock refuses it (ENOSYS). There the run goes on unlocked: on Slurm one
        // instance of an array task runs at a time, and the watcher never submits a trial
        // that is queued or running (docs/sweeps.md).
        Err(std::fs::TryLockError::Error(e)) if e.kind() == std::io::ErrorKind::Unsupported => {
            tracing::warn!(
                "{} cannot be locked here ({e}: a Lustre mount without -o flock?); nothing \
                 else may train into {} while this run does",
                path.display(),
                out.display()
            );
            Ok(file)
        }
        Err(e) => Err(anyhow::Error::from(e).context(format!("locking {}", path.display()))),
    }
}

/// The learner, `train.actors` actors and an evaluator on `session`, each on its own thread,
/// until the learner's budget is in or `stop_learner` is set; then the learning curve and the
/// final scorecard.
fn train(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    out: &Path,
    resume: bool,
    signer: bus::Signer,
    stop_learner: &AtomicBool,
) -> anyhow::Result<()> {
    let first_episode = if resume {
        read_counters(out)?.env_steps
    } else {
        0
    };
    let bar = progress_bar(config.train.steps, first_episode);
    let verify = bus::Verify::SignedBy(signer.public_key());
    let options = LearnerOptions {
        out: out.to_path_buf(),
        resume,
        id: "l0".into(),
        signer: Some(std::sync::Arc::new(signer)),
        await_final_scorecard: false,
    };
    let stop_actors = AtomicBool::new(false);
    let stop_evaluator = AtomicBool::new(false);
    let (learned, card) = std::thread::scope(|s| {
        let evaluator = s.spawn(|| evaluate(session, keys, config, out, verify, &stop_evaluator));
        let actors: Vec<_> = (0..config.train.actors)
            .map(|k| {
                let stop = &stop_actors;
                s.spawn(move || act(session, keys, config, k, first_episode, verify, stop))
            })
            .collect();
        let learned = evaluator_up(session, keys, "e0", || evaluator.is_finished())
            .and_then(|()| learn(session, keys, config, &options, stop_learner, &bar));
        // The actors stop on the learner's last weights; a failed or stopped learner stops
        // them (and the evaluator, which will get no last weights) here.
        stop_actors.store(true, Ordering::Relaxed);
        if learned.is_err() || stop_learner.load(Ordering::Relaxed) {
            stop_evaluator.store(true, Ordering::Relaxed);
        }
        for actor in actors {
            match actor.join() {
                Ok(Err(e)) => tracing::warn!("an actor failed: {e}"),
                Err(_) => tracing::warn!("an actor panicked"),
                Ok(Ok(_)) => {}
            }
        }
        (learned, evaluator.join())
    });
    bar.finish_and_clear();
    let counters = match learned {
        Ok(counters) => counters,
        // An evaluator that failed before the learner began says why itself.
        Err(e) => {
            return Err(match card {
                Ok(Err(why)) => why,
                _ => e,
            })
        }
    };
    if stop_learner.load(Ordering::Relaxed) {
        eprintln!(
            "stopped at {} steps, {} updates; checkpointed: continue with \
             `armprior train --resume {}`",
            counters.env_steps,
            counters.updates,
            out.display()
        );
        return Ok(());
    }
    let card = match card {
        Ok(card) => card?,
        Err(_) => bail!("the evaluator panicked"),
    };
    finish(out, config, card, &counters)
}

/// The progress bar of a run of `steps` steps, `done` of them in already.
fn progress_bar(steps: u64, done: u64) -> ProgressBar {
    let bar = ProgressBar::new(steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps {msg} (ETA {eta})",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done.min(steps));
    bar
}

/// The run's evaluator, `e0`: it scores each published version into `out/scorecards/` and
/// returns the final scorecard (none when stopped first).
fn evaluate(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    out: &Path,
    verify: bus::Verify,
    stop: &AtomicBool,
) -> anyhow::Result<Option<bus::ScorecardMessage>> {
    let mut agent = super::agents::evaluator_agent(config)?;
    let options = armprior_evaluator::worker::WorkerOptions {
        out: Some(out),
        id: "e0",
        verify,
        refused_before: Default::default(),
    };
    Ok(armprior_evaluator::worker::run(
        session,
        keys,
        config,
        agent.as_mut(),
        options,
        stop,
    )?)
}

/// Actor `a{k}`, its episodes numbered from `first_episode`.
fn act(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    k: usize,
    first_episode: u64,
    verify: bus::Verify,
    stop: &AtomicBool,
) -> anyhow::Result<armprior_actor::ActorReport> {
    let options = ActorOptions {
        id: format!("a{k}"),
        first_episode,
        verify,
        refused_before: Default::default(),
    };
    let mut agent = super::agents::actor_agent(config, &options.id)?;
    Ok(armprior_actor::run(
        session,
        keys,
        config,
        &options,
        agent.as_mut(),
        stop,
    )?)
}

/// The learner, its rows shown on the progress bar.
fn learn(
    session: &Session,
    keys: &Keys,
    config: &Validated<Config>,
    options: &LearnerOptions,
    stop: &AtomicBool,
    bar: &ProgressBar,
) -> anyhow::Result<armprior_learner::Counters> {
    let show = |m: &bus::LearnerMetrics, eval: Option<f64>| {
        bar.set_position(m.env_steps);
        bar.set_message(format!(
            "{:.0} upd/s, train success {:.0}%{}",
            m.updates_per_second,
            100.0 * m.success_rate,
            eval.map_or(String::new(), |e| format!(", eval {:.0}%", 100.0 * e))
        ));
    };
    Ok(super::agents::run_learner(
        session, keys, config, options, stop, show,
    )?)
}

/// A finished run: its learning curve drawn, its final scorecard printed.
fn finish(
    out: &Path,
    config: &Config,
    card: Option<bus::ScorecardMessage>,
    counters: &armprior_learner::Counters,
) -> anyhow::Result<()> {
    std::fs::write(
        out.join("learning_curve.svg"),
        learning_curve(&out.join("metrics.csv"), config)?,
    )?;
    match card {
        Some(card) => print!("{}", card.scorecard.to_markdown()),
        None => bail!("the evaluator stopped before the final scorecard"),
    }
    eprintln!(
        "trained {} steps, {} updates in {:.0} s; wrote {}",
        counters.env_steps,
        counters.updates,
        counters.seconds,
        out.display()
    );
    Ok(())
}

/// How long `train` waits for its evaluator to subscribe before it gives up.
const EVALUATOR_START: Duration = Duration::from_secs(120);

/// Waits until evaluator `id` is up; an error if `ended()` says its thread ended first (its
/// own error is what `train` reports) or it takes over [`EVALUATOR_START`]. The learner must
/// not start before: its last weights are the evaluator's cue for the final scorecard, and on
/// a resume whose checkpoint already holds the whole budget the learner published them at
/// once and dropped its publisher, late-joiner cache and all, before a slower evaluator had
/// subscribed, which then waited forever (seen once in tests/sweep.rs). The evaluator
/// declares its liveliness token after its weights subscription, so once the token is seen
/// the subscription is in place.
fn evaluator_up(
    session: &Session,
    keys: &Keys,
    id: &str,
    ended: impl Fn() -> bool,
) -> anyhow::Result<()> {
    let up = std::sync::Arc::new(AtomicBool::new(false));
    let (seen, wanted) = (up.clone(), id.to_owned());
    let _watch = bus::watch_role_with(session, keys, "evaluator", move |id, is_up| {
        if is_up && id == wanted {
            seen.store(true, Ordering::Relaxed);
        }
    })?;
    let start = Instant::now();
    while !up.load(Ordering::Relaxed) {
        if ended() {
            bail!("the evaluator ended before training began");
        }
        if start.elapsed() > EVALUATOR_START {
            bail!(
                "the evaluator did not come up within {} s",
                EVALUATOR_START.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

/// `learning_curve.svg` from the run's `metrics.csv`.
fn learning_curve(csv: &Path, config: &Config) -> anyhow::Result<String> {
    let curve = armprior_common::curve::Curve::read(csv)?;
    let points = |name: &str| -> Vec<(f64, f64)> {
        let column = curve.column(name).unwrap_or_default();
        column.into_iter().map(|(x, y)| (x as f64, y)).collect()
    };
    let train_success = points("train/success_rate");
    let eval_success = points("eval/success_rate");
    let episode_return = points("train/episode_return");
    let title = format!(
        "{}, costs {}",
        config.train.algo.name().to_uppercase(),
        config.costs.label()
    );
    let curve = armprior_evaluator::plot::Curve {
        train_success: &train_success,
        eval_success: &eval_success,
        episode_return: &episode_return,
    };
    Ok(armprior_evaluator::plot::learning_curve_svg(
        &curve, &title,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_run_names_are_always_one_key_chunk() {
        let mut config = Config::default();
        assert_eq!(default_run_name(&config), "sac-torque-none-seed0");
        config.costs = armprior_common::CostWeights::parse(
            "duration=0.1,energy=0.1,directness=0.1,smoothness=0.1,continuity=0.1",
        )
        .unwrap();
        config.train.seed = 12;
        let name = default_run_name(&config);
        assert!(
            name.starts_with("sac-torque-costs-") && name.ends_with("-seed12"),
            "{name}"
        );
        armprior_bus::chunk("run name", &name).unwrap();
        // Another mix, another name.
        config.costs.energy = 0.2;
        assert_ne!(default_run_name(&config), name);
    }
}
