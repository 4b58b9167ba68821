//! `armprior sweep`: cost-weight sweeps. A sweep is a folder:
//!
//! - `sweep.toml`: the resolved spec (axes, base config), fixed when the sweep is made;
//! - `trials.csv`: each trial's state, attempts, times and last failure ([`ledger`]);
//! - `runs/<id>/`: each trial's run folder, exactly as `armprior train --out` makes one, with
//!   `trial.toml` (its config) and `trial.log` (its output);
//! - `sweep.log`: every start, resume, end and failure, one line each;
//! - `results.csv`, `table.md`, `plots/`: the results of the finished trials ([`results`]).
//!
//! The trials run on a backend ([`local`] child processes, or a Docker [`swarm`] stack) under
//! the one scheduling loop of [`run`], or as [`slurm`] job arrays that a watcher follows;
//! while they run, [`live`] collects their scorecards off the bus into a table any Zenoh
//! client can read.

pub mod ledger;
pub mod live;
pub mod local;
pub mod plots;
pub mod results;
pub mod run;
pub mod slurm;
pub mod spec;
pub mod swarm;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use armprior_common::config::SacVariant;
use armprior_common::{Algo, Config, ControlMode};
use serde::Deserialize;

use crate::cli::ConfigArgs;
use ledger::{Ledger, State};
use spec::{parse_list, Backend, SweepSpec, Trial, WeightSeeds};

#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    armprior sweep --costs none,energy,directness --weights 0.01,0.1,0.5 --seeds 1,2,3 --out sweeps/s1\n  \
    armprior sweep --resume sweeps/s1\n  \
    armprior sweep --status sweeps/s1\n  \
    armprior sweep --backend slurm --partition cpu --time 4:00:00 --costs none,energy --weights 0.1 --seeds 0,1,2 --out /shared/sweeps/s2\n  \
    armprior sweep --cancel /shared/sweeps/s2")]
pub struct SweepArgs {
    /// The cost axis: `none` (the baseline), cost names (each crossed with --weights), or
    /// fixed mixes such as `energy=0.1+smoothness=0.1` [spec: costs].
    #[arg(long, value_name = "COST,...")]
    pub costs: Option<String>,
    /// The weights each named cost is tried at [spec: weights].
    #[arg(long, value_name = "W,...", allow_hyphen_values = true)]
    pub weights: Option<String>,
    /// The seeds; each trial runs once per seed [spec: seeds].
    #[arg(long, value_name = "S,...")]
    pub seeds: Option<String>,
    /// A weight tried on fewer seeds, some of --seeds, e.g. `0.5=0,1,2`; give it once per such
    /// weight [spec: weight_seeds = [{ weight = 0.5, seeds = [0, 1, 2] }]].
    #[arg(long, value_name = "W=S,...")]
    pub weight_seeds: Vec<String>,
    /// Learning algorithm of every trial, overriding the base config's `train.algo`.
    #[arg(long, value_name = "sac|planet")]
    pub algo: Option<Algo>,
    /// Control mode, overriding the base config's `env.control`.
    #[arg(long, value_name = "torque|velocity")]
    pub control: Option<ControlMode>,
    /// Which SAC, overriding the base config's `sac.variant`.
    #[arg(long, value_name = "sac|crossq")]
    pub sac_variant: Option<SacVariant>,
    /// PlaNet's planner, overriding the base config's `planet.search.planner` (`paper`: the paper's
    /// CEM, 10 x 1000).
    #[arg(long, value_name = "icem|cem|paper")]
    pub planner: Option<crate::cli::PlannerChoice>,
    /// The share of SAC's updates over which the costs ramp in, overriding the base
    /// config's `sac.cost_warmup` (0: fixed weights, as the paper trained).
    #[arg(long, value_name = "F")]
    pub cost_warmup: Option<f64>,
    /// The base config (TOML) every trial starts from [spec: config].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// A spec file (TOML with any of costs, weights, seeds, weight_seeds, parallel, threads,
    /// backend, retries, config); the flags above override it.
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,
    /// Environment steps of each trial, overriding the base config's `train.steps`.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Trials at once [spec: parallel; default: one per core, since a trial's learner is one
    /// thread].
    #[arg(long)]
    pub parallel: Option<usize>,
    /// libtorch threads of each trial (its `eval.workers`, and SAC's `train.torch_threads` or
    /// PlaNet's `planet.train.threads`) [spec: threads; default: the cores shared out between
    /// the --parallel trials, at least 1].
    /// Give 1 when another sweep or run shares the machine: libtorch's OpenMP threads spin
    /// while they wait, and a machine with more threads than cores slows every trial.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where the trials run [spec: backend; default local].
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// The swarm backend's image, as deploy/build-image.sh tags it [spec: image; default
    /// armprior:latest].
    #[arg(long)]
    pub image: Option<String>,
    /// Starts of a failed trial beyond its first [spec: retries; default 1].
    #[arg(long)]
    pub retries: Option<u32>,
    /// The sweep folder.
    #[arg(long, value_name = "DIR", required_unless_present_any = ["resume", "status", "cancel"])]
    pub out: Option<PathBuf>,
    /// Write the sweep folder and list its trials, but run nothing (`--resume DIR` runs it).
    #[arg(long)]
    pub plan: bool,
    /// Continue the sweep in DIR: done trials are kept, interrupted ones continue from their
    /// checkpoints, failed ones are retried (--parallel and --retries may be given again).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["costs", "weights", "seeds", "weight_seeds", "algo", "control", "sac_variant", "cost_warmup", "planner", "config", "spec", "steps", "threads", "backend", "image", "out", "status", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub resume: Option<PathBuf>,
    /// Print what is done, running and failed (and why) in the sweep in DIR.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["costs", "weights", "seeds", "weight_seeds", "out", "resume", "plan"])]
    pub status: Option<PathBuf>,
    /// Cancel every Slurm job of the sweep in DIR (killing the watcher does not); the trials
    /// stay resumable, and `--resume DIR` submits them again.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["costs", "weights", "seeds", "weight_seeds", "out", "resume", "plan", "status"])]
    pub cancel: Option<PathBuf>,
    #[command(flatten)]
    pub slurm: SlurmArgs,
}

/// The slurm backend's sbatch options; each overrides the spec file's `[slurm]` table.
#[derive(clap::Args, Debug, Default, Clone)]
#[command(next_help_heading = "Slurm (--backend slurm)")]
pub struct SlurmArgs {
    /// The partition of every trial's job [slurm: partition; default the cluster's].
    #[arg(long)]
    pub partition: Option<String>,
    /// Each trial's time limit, as sbatch takes it (e.g. 4:00:00); a trial that reaches it
    /// checkpoints and is requeued [slurm: time; default the partition's].
    #[arg(long, value_name = "TIME")]
    pub time: Option<String>,
    /// CPUs of each trial [slurm: cpus_per_trial; default its libtorch threads, --threads].
    #[arg(long, value_name = "N")]
    pub cpus_per_trial: Option<usize>,
    /// Memory of each trial, as sbatch's --mem takes it (e.g. 4G) [slurm: mem_per_trial;
    /// default the config's own memory estimate, half again, and 1 GiB].
    #[arg(long, value_name = "MEM")]
    pub mem_per_trial: Option<String>,
    /// The account charged [slurm: account].
    #[arg(long)]
    pub account: Option<String>,
    /// The quality of service [slurm: qos].
    #[arg(long)]
    pub qos: Option<String>,
    /// Seconds before the time limit a trial is told to checkpoint and requeue [slurm:
    /// signal_before; default 300].
    #[arg(long, value_name = "SECONDS")]
    pub signal_before: Option<u32>,
    /// A further #SBATCH line, one option, e.g. --sbatch=--constraint=avx2; give it once per
    /// line [slurm: sbatch = [...]].
    #[arg(long, value_name = "--OPTION[=VALUE]", allow_hyphen_values = true)]
    pub sbatch: Vec<String>,
    /// Where the trials reach the live table, tcp/HOST:PORT [slurm: live_endpoint; default
    /// this host's name and a free port].
    #[arg(long, value_name = "ENDPOINT")]
    pub live_endpoint: Option<String>,
}

impl SlurmArgs {
    /// The options of `file` (the spec file's `[slurm]`), each flag given laid over it.
    pub fn over(&self, file: slurm::SlurmOptions) -> slurm::SlurmOptions {
        let mut sbatch = file.sbatch;
        sbatch.extend(self.sbatch.iter().cloned());
        slurm::SlurmOptions {
            partition: self.partition.clone().or(file.partition),
            time: self.time.clone().or(file.time),
            cpus_per_trial: self.cpus_per_trial.or(file.cpus_per_trial),
            mem_per_trial: self.mem_per_trial.clone().or(file.mem_per_trial),
            account: self.account.clone().or(file.account),
            qos: self.qos.clone().or(file.qos),
            signal_before: self.signal_before.or(file.signal_before),
            sbatch,
            live_endpoint: self.live_endpoint.clone().or(file.live_endpoint),
        }
    }
}

/// A spec file: every field optional, the command line overrides it.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    costs: Option<Vec<String>>,
    weights: Option<Vec<f64>>,
    seeds: Option<Vec<u64>>,
    weight_seeds: Option<Vec<WeightSeeds>>,
    parallel: Option<usize>,
    threads: Option<usize>,
    backend: Option<Backend>,
    retries: Option<u32>,
    image: Option<String>,
    config: Option<PathBuf>,
    slurm: Option<slurm::SlurmOptions>,
}

pub fn run(args: SweepArgs) -> anyhow::Result<()> {
    if let Some(dir) = &args.status {
        return status(dir);
    }
    if let Some(dir) = &args.cancel {
        return slurm::cancel(dir);
    }
    if let Some(dir) = &args.resume {
        return resume(dir, args.parallel, args.retries);
    }
    let out = args.out.clone().expect("clap requires --out here");
    let spec = resolve(&args)?;
    if !args.plan {
        // No swarm or image, no Slurm controller: refused before the folder is made.
        preflight(&spec)?;
    }
    let trials = create(&out, &spec)?;
    eprintln!(
        "sweep {}: {} trials ({} seeds), {} at a time on the {} backend",
        out.display(),
        trials.len(),
        spec.seeds.len(),
        spec.parallel,
        spec.backend
    );
    if args.plan {
        let ids: String = trials.iter().map(|t| format!("{}\n", t.id)).collect();
        print_all(&ids)?;
        eprintln!(
            "planned; run it with `armprior sweep --resume {}`",
            out.display()
        );
        return Ok(());
    }
    let stop = crate::cli::stop::on_signal()?;
    execute(&out, &spec, &BTreeMap::new(), &stop)
}

/// Refuses a backend that cannot run here (no swarm manager or image; no Slurm controller).
pub(crate) fn preflight(spec: &SweepSpec) -> anyhow::Result<()> {
    match spec.backend {
        Backend::Local => Ok(()),
        Backend::Swarm => swarm::preflight(&spec.image),
        Backend::Slurm => slurm::cluster::preflight(),
    }
}

/// The slurm backend's options and trial threads: the options from the spec file's `[slurm]`
/// and the flags, refused on another backend; without --threads a Slurm trial has
/// --cpus-per-trial threads, or 1 (the learner is one thread).
pub(crate) fn slurm_options(
    args: &SlurmArgs,
    file: Option<slurm::SlurmOptions>,
    backend: Backend,
    threads: Option<usize>,
) -> anyhow::Result<(slurm::SlurmOptions, Option<usize>)> {
    let options = args.over(file.unwrap_or_default());
    if backend != Backend::Slurm && !options.is_unset() {
        bail!("the Slurm options (--partition, --time, ... or [slurm]) go with --backend slurm");
    }
    options.validate()?;
    let threads = match backend {
        Backend::Slurm => Some(threads.or(options.cpus_per_trial).unwrap_or(1)),
        _ => threads,
    };
    Ok((options, threads))
}

/// The spec from the spec file and the flags, validated.
fn resolve(args: &SweepArgs) -> anyhow::Result<SweepSpec> {
    let file: SpecFile = match &args.spec {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("{} is not a sweep spec file", path.display()))?
        }
        None => SpecFile::default(),
    };
    let costs = match &args.costs {
        Some(s) => parse_list("costs", s)?,
        None => file.costs.unwrap_or_default(),
    };
    let weights = match &args.weights {
        Some(s) => parse_list("weights", s)?,
        None => file.weights.unwrap_or_default(),
    };
    let seeds = match &args.seeds {
        Some(s) => parse_list("seeds", s)?,
        None => file.seeds.unwrap_or_default(),
    };
    let weight_seeds = if args.weight_seeds.is_empty() {
        file.weight_seeds.unwrap_or_default()
    } else {
        args.weight_seeds
            .iter()
            .map(|s| WeightSeeds::parse(s))
            .collect::<anyhow::Result<_>>()?
    };
    let backend = args.backend.or(file.backend).unwrap_or_default();
    let given_parallel = args.parallel.or(file.parallel);
    let parallel = given_parallel.unwrap_or_else(cores);
    let (slurm, threads) = slurm_options(
        &args.slurm,
        file.slurm,
        backend,
        args.threads.or(file.threads),
    )?;
    let threads = resolve_threads(threads, parallel, backend)?;
    let base = ConfigArgs {
        config: args.config.clone().or(file.config),
        saved: false,
        control: args.control,
        costs: None,
        algo: args.algo,
        sac_variant: args.sac_variant,
        cost_warmup: args.cost_warmup,
        planner: args.planner,
        device: None,
    }
    .resolve_with(|config| {
        if let Some(steps) = args.steps {
            config.train.steps = steps;
        }
        give_threads(config, threads);
    })
    .context("the base config")?;
    let mut spec = SweepSpec {
        costs,
        weights,
        seeds,
        weight_seeds,
        parallel,
        backend,
        retries: args.retries.or(file.retries).unwrap_or(1),
        image: args
            .image
            .clone()
            .or(file.image)
            .unwrap_or_else(spec::default_image),
        slurm,
        base: Config::clone(&base),
    };
    if backend == Backend::Slurm && given_parallel.is_none() {
        // On Slurm the scheduler decides how many run at once: no throttle.
        spec.parallel = spec.trials()?.len().max(1);
    }
    spec.validate()?;
    Ok(spec)
}

/// A trial's libtorch threads: `given` (`--threads`), else the cores shared out between the
/// `parallel` trials at once. Warns when a local sweep's own trials would want more threads
/// than the machine has cores.
/// Gives a trial its `threads`: the evaluation's workers, and SAC's libtorch intra-op threads
/// or a PlaNet training step's threads (`planet.train.threads`, at most its batch) with one
/// intra-op thread each. Two training threads with two intra-op threads each train at 0.61x
/// of two with one (OpenMP spins while it waits; docs/benchmarks.md).
pub(crate) fn give_threads(config: &mut Config, threads: i32) {
    config.eval.workers = threads as usize;
    match config.train.algo {
        Algo::Sac => config.train.torch_threads = threads,
        Algo::Planet => {
            config.train.torch_threads = 1;
            config.planet.train.threads =
                (threads as usize).clamp(1, config.planet.train.batch_size);
        }
    }
}

pub(crate) fn resolve_threads(
    given: Option<usize>,
    parallel: usize,
    backend: Backend,
) -> anyhow::Result<i32> {
    let threads = match given {
        Some(0) => bail!("--threads 0: each trial needs at least one libtorch thread"),
        Some(n) => i32::try_from(n).map_err(|_| anyhow::anyhow!("--threads {n} is too many"))?,
        None => trial_threads(parallel),
    };
    // Measured here: two sweeps at --parallel 1 on 2 cores (2 threads a trial) ran their
    // learners at 37 updates/s against 185 for two single-thread runs side by side; the
    // stacks sat in libgomp's barrier, spinning for a core the other process held.
    if backend == Backend::Local
        && threads > 1
        && parallel.saturating_mul(threads as usize) > cores()
    {
        tracing::warn!(
            "{parallel} trials at once x {threads} libtorch threads is more than this \
             machine's {} cores: libtorch's threads spin while they wait, so every trial \
             slows down; give fewer --threads or --parallel",
            cores()
        );
    }
    Ok(threads)
}

/// The cores shared out between the `parallel` trials at once, at least 1.
fn trial_threads(parallel: usize) -> i32 {
    i32::try_from((cores() / parallel.max(1)).max(1)).expect("a core count fits an i32")
}

pub(crate) fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Makes the sweep folder: `sweep.toml`, `trials.csv` and each trial's `trial.toml`. Refuses
/// a folder that holds anything already.
pub(crate) fn create(out: &Path, spec: &SweepSpec) -> anyhow::Result<Vec<Trial>> {
    if out.join("sweep.toml").exists() {
        bail!(
            "{} already holds a sweep: continue it with `armprior sweep --resume {0}`, or give \
             another --out",
            out.display()
        );
    }
    if out.read_dir().is_ok_and(|mut d| d.next().is_some()) {
        bail!(
            "{} is not empty and holds no sweep; give a new or empty --out",
            out.display()
        );
    }
    let trials = spec.trials()?;
    std::fs::create_dir_all(out.join("runs"))
        .with_context(|| format!("creating {}", out.display()))?;
    for trial in &trials {
        let dir = out.join("runs").join(&trial.id);
        std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
        std::fs::write(dir.join("trial.toml"), trial.config.to_toml())?;
    }
    Ledger::create(out, trials.iter().map(|t| t.id.clone()))?;
    // Last, so a folder with a sweep.toml is a whole sweep.
    std::fs::write(out.join("sweep.toml"), spec.to_toml())?;
    Ok(trials)
}

/// Reads a sweep folder's spec and ledger.
pub(crate) fn open(dir: &Path) -> anyhow::Result<(SweepSpec, Ledger)> {
    let path = dir.join("sweep.toml");
    if !path.is_file() {
        bail!(
            "{} holds no sweep (no sweep.toml); start one with `armprior sweep --out {0}`",
            dir.display()
        );
    }
    let spec = SweepSpec::read(&path)?;
    spec.validate()
        .with_context(|| format!("{} no longer validates", path.display()))?;
    Ok((spec, Ledger::open(dir)?))
}

fn resume(dir: &Path, parallel: Option<usize>, retries: Option<u32>) -> anyhow::Result<()> {
    let (spec, before) = prepare_resume(dir, parallel, retries)?;
    let stop = crate::cli::stop::on_signal()?;
    execute(dir, &spec, &before, &stop)
}

/// Readies the sweep in `dir` to continue: interrupted and failed trials become pending again.
/// Returns its spec (with `parallel` and `retries` as given) and each trial's attempts so far.
pub(crate) fn prepare_resume(
    dir: &Path,
    parallel: Option<usize>,
    retries: Option<u32>,
) -> anyhow::Result<(SweepSpec, BTreeMap<String, u32>)> {
    let (mut spec, mut ledger) = open(dir)?;
    let slurm = spec.backend == Backend::Slurm;
    if let Some(p) = parallel {
        spec.parallel = p;
    }
    if let Some(r) = retries {
        spec.retries = r;
    }
    spec.validate()?;
    // A sweep made by an older build wrote its trials' trial.toml without a config_version:
    // read as a hand-written config, each would take today's defaults for the fields added
    // since. Each such file of a trial still to start is rewritten from the spec, whose base
    // was migrated on reading, so the trial runs the meaning it was planned with. A versioned
    // trial.toml is left as it is (a started trial resumes from its own config.toml).
    for trial in spec.trials()? {
        let started = ledger.get(&trial.id).is_some_and(|r| r.attempts > 0);
        let path = dir.join("runs").join(&trial.id).join("trial.toml");
        let unversioned = std::fs::read_to_string(&path)
            .ok()
            .and_then(|text| text.parse::<toml::Table>().ok())
            .is_some_and(|t| !t.contains_key(armprior_common::config::saved::VERSION_KEY));
        if !started && unversioned {
            std::fs::write(&path, trial.config.to_toml())
                .with_context(|| format!("writing {}", path.display()))?;
        }
    }
    let mut before = BTreeMap::new();
    for record in &mut ledger.records {
        match record.state {
            // A Slurm trial may still be queued or running: its watcher decides from the queue.
            State::Running if slurm => {}
            State::Running => {
                record.state = State::Pending;
                record.reason = "interrupted: the sweep stopped while it ran".into();
            }
            // A failed trial gets its retries again: whatever failed may have been fixed.
            State::Failed => record.state = State::Pending,
            State::Pending | State::Done => {}
        }
        before.insert(record.id.clone(), record.attempts);
    }
    ledger.save()?;
    eprintln!(
        "resuming sweep {}: {} done, {} to run",
        dir.display(),
        ledger.count(State::Done),
        ledger.count(State::Pending)
    );
    Ok((spec, before))
}

/// Runs the sweep's pending trials on its backend until they end or `stop` is set, then
/// writes its results.
pub(crate) fn execute(
    dir: &Path,
    spec: &SweepSpec,
    before: &BTreeMap<String, u32>,
    stop: &std::sync::atomic::AtomicBool,
) -> anyhow::Result<()> {
    let trials = spec.trials()?;
    let ledger = Ledger::open(dir)?;
    let ids: Vec<String> = trials.iter().map(|t| t.id.clone()).collect();
    let result = match spec.backend {
        Backend::Local => {
            let live = live::Live::start(dir, ids)?;
            let endpoint = live.endpoint().to_owned();
            let runs = dir.join("runs");
            let arguments = |trial: &Trial, resume: bool| {
                run::trial_arguments(trial, resume, &runs, Some(&endpoint))
            };
            let mut sweep = run::Sweep {
                dir,
                spec,
                trials,
                ledger,
                arguments: &arguments,
                before: before.clone(),
            };
            let result = sweep.run(&mut local::Local::new()?, stop);
            live.stop();
            result
        }
        Backend::Swarm => swarm::run(dir, spec, trials, ledger, before, stop),
        Backend::Slurm => slurm::run(dir, spec, trials, ledger, stop),
    };
    let ledger = Ledger::open(dir)?;
    let written = results::write(dir, spec, &ledger)?;
    let (done, failed) = (ledger.count(State::Done), ledger.count(State::Failed));
    eprintln!(
        "{done} of {} trials done, {failed} failed; results of {written} in {}",
        ledger.records.len(),
        dir.join("table.md").display()
    );
    result?;
    if failed > 0 {
        bail!(
            "{failed} trials failed: see `armprior sweep --status {}`",
            dir.display()
        );
    }
    Ok(())
}

/// `armprior sweep --status DIR`.
fn status(dir: &Path) -> anyhow::Result<()> {
    let (spec, ledger) = open(dir)?;
    let services = match spec.backend {
        Backend::Swarm => swarm::service_states(dir, &spec),
        Backend::Slurm => slurm::queue_states(dir),
        Backend::Local => BTreeMap::new(),
    };
    let mut text = format!(
        "sweep {}: {} done, {} running, {} failed, {} pending ({} backend)\n",
        dir.display(),
        ledger.count(State::Done),
        ledger.count(State::Running),
        ledger.count(State::Failed),
        ledger.count(State::Pending),
        spec.backend
    );
    for record in &ledger.records {
        let run_dir = dir.join("runs").join(&record.id);
        let progress = run::latest(&run_dir).map_or(String::new(), |(steps, eval)| {
            format!(
                " {steps} steps{}",
                eval.map_or(String::new(), |e| format!(", eval {:.0}%", 100.0 * e))
            )
        });
        let service = services
            .get(&record.id)
            .map_or(String::new(), |s| format!(" [{}: {s}]", spec.backend));
        let reason = if record.reason.is_empty() {
            String::new()
        } else {
            format!(" ({})", record.reason)
        };
        let requeues = if record.requeues > 0 {
            format!(" ({} requeued)", record.requeues)
        } else {
            String::new()
        };
        let _ = writeln!(
            text,
            "{:<8} {:<44} attempts {}{requeues}{progress}{service}{reason}",
            record.state.name(),
            record.id,
            record.attempts
        );
    }
    print_all(&text)
}

/// Prints to stdout; a reader that stops early (`| head`) ends the output, not the process
/// with a panic.
fn print_all(text: &str) -> anyhow::Result<()> {
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(text.as_bytes()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::config::saved::VERSION_KEY;

    /// A sweep planned by a build before config versions: sweep.toml and every trial.toml
    /// without `config_version`, and without `sac.cost_warmup` (added later with a default of
    /// 0.4; the old builds had fixed weights).
    fn old_sweep(dir: &Path) -> SweepSpec {
        let spec = SweepSpec {
            costs: vec!["none".into()],
            weights: vec![],
            seeds: vec![1, 2],
            weight_seeds: Vec::new(),
            parallel: 1,
            backend: Backend::Local,
            retries: 0,
            image: spec::default_image(),
            slurm: Default::default(),
            base: Config::default(),
        };
        create(dir, &spec).unwrap();
        let strip = |path: &Path| {
            let text = std::fs::read_to_string(path).unwrap();
            let old: String = text
                .lines()
                .filter(|l| !l.starts_with(VERSION_KEY) && !l.starts_with("cost_warmup"))
                .map(|l| format!("{l}\n"))
                .collect();
            std::fs::write(path, old).unwrap();
        };
        strip(&dir.join("sweep.toml"));
        for trial in spec.trials().unwrap() {
            strip(&dir.join("runs").join(&trial.id).join("trial.toml"));
        }
        spec
    }

    #[test]
    fn resuming_an_old_sweep_rewrites_its_unstarted_trials_with_the_values_they_were_planned_with()
    {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().join("sweep");
        let spec = old_sweep(&dir);
        // The second trial was hand-edited after a versioned rewrite: left as it is.
        let edited = dir.join("runs/sac-torque-none-seed2/trial.toml");
        let mut mine = Config::default();
        mine.sac.hidden = 64;
        std::fs::write(&edited, mine.to_toml()).unwrap();

        let (resumed, _) = prepare_resume(&dir, None, None).unwrap();
        assert_eq!(resumed.base.sac.cost_warmup, 0.0);
        let first = dir.join("runs/sac-torque-none-seed1/trial.toml");
        let text = std::fs::read_to_string(first).unwrap();
        assert!(text.starts_with(VERSION_KEY), "{text}");
        let config = Config::parse(&text, None).unwrap();
        assert_eq!(config.sac.cost_warmup, 0.0);
        assert_eq!(config.train.seed, 1);
        // Read as a hand-written file, the old one would have taken today's 0.4.
        assert_eq!(spec.base.sac.cost_warmup, 0.4);
        assert_eq!(Config::read_saved(&edited).unwrap().sac.hidden, 64);
    }
}
