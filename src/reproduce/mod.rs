//! `armprior reproduce`: the paper's experiments as two sweeps and a report. A reproduction is
//! a folder:
//!
//! - `reproduce.toml`: what was asked for (seeds, quick or not, the bootstrap's settings);
//! - `model-free/`: a sweep (`armprior sweep`'s folder) of SAC with the baseline and each cost
//!   at the paper's three weights, torque control, every seed;
//! - `model-based/`: a PlaNet sweep, one model per seed trained on the task reward, every cost
//!   at the three weights at decision time;
//! - `figures/`: Fig. 1b (paths of the baseline and the energy agent) and Fig. 1c (joint
//!   velocities of the baseline and the continuity agent), from the first seed's policies;
//! - `report.md`: both Table 1s, the weight tables, the figures, the claims table ([`claims`])
//!   and where the time went ([`report`]).
//!
//! The sweeps run one after the other on the sweep machinery, so `--resume` continues either
//! from where it stopped, and the report is rewritten from whatever is done each time.

mod claims;
mod figures;
mod report;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use anyhow::{bail, Context as _};
use armprior_common::config::SacVariant;
use armprior_common::costs::COST_NAMES;
use armprior_common::{Algo, Config, ControlMode};
use serde::{Deserialize, Serialize};

use crate::sweep::ledger::{Ledger, State};
use crate::sweep::spec::{Backend, SweepSpec};

/// The paper's cost weights (section 3.2): every cost is tried at each.
pub const PAPER_WEIGHTS: [f64; 3] = [0.01, 0.1, 0.5];
/// The weight of the paper's Table 1.
pub const TABLE_WEIGHT: f64 = 0.1;

const QUICK_SAC: &str = include_str!("quick-sac.toml");
const QUICK_PLANET: &str = include_str!("quick-planet.toml");

const MODEL_FREE: &str = "model-free";
const MODEL_BASED: &str = "model-based";

#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    armprior reproduce --out repro/paper             # 3 seeds, about 3 hours here\n  \
    armprior reproduce --quick --seeds 2 --out /tmp/q  # the whole pipeline in minutes\n  \
    armprior reproduce --resume repro/paper\n  \
    armprior reproduce --report repro/paper          # rewrite report.md from what is done")]
pub struct ReproduceArgs {
    /// Seeds of every experiment: 0, 1, ... N-1 [default 3].
    #[arg(long, value_name = "N")]
    pub seeds: Option<u64>,
    /// The same pipeline at tiny budgets (seconds a trial): for tests and a first look. The
    /// report says it is quick; its numbers say nothing about the paper.
    #[arg(long)]
    pub quick: bool,
    /// Which SAC the model-free experiments train [default: the config default, crossq].
    #[arg(long, value_name = "sac|crossq")]
    pub sac_variant: Option<SacVariant>,
    /// The share of each SAC trial's updates over which its cost ramps in [default: the
    /// config default, 0.4]; `0` trains with fixed weights, as the paper did.
    #[arg(long, value_name = "F")]
    pub cost_warmup: Option<f64>,
    /// Environment steps of each SAC trial [default: train.steps, 60000; quick 1200].
    #[arg(long)]
    pub sac_steps: Option<u64>,
    /// Environment steps of each PlaNet model [default: train.steps for PlaNet, 18000;
    /// quick 600].
    #[arg(long)]
    pub planet_steps: Option<u64>,
    /// The planner of the model-based experiments, in training and at decision time
    /// [default: planet.planner, icem]; `paper` plans as the paper did (CEM, 10 iterations of
    /// 1000 candidates, top 100: 1.4 s an action on one core here).
    #[arg(long, value_name = "icem|cem|paper")]
    pub planner: Option<crate::cli::PlannerChoice>,
    /// Trials at once [default: one per core].
    #[arg(long)]
    pub parallel: Option<usize>,
    /// libtorch threads of each trial (its `eval.workers`, and SAC's `train.torch_threads` or
    /// PlaNet's `planet.train_threads`) [default: the cores shared out between the --parallel
    /// trials, at least 1]. Give 1
    /// when another reproduction, sweep or run shares the machine (`armprior sweep --help`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Where the trials run [default local].
    #[arg(long, value_enum)]
    pub backend: Option<Backend>,
    /// The swarm backend's image [default armprior:latest].
    #[arg(long)]
    pub image: Option<String>,
    /// Starts of a failed trial beyond its first [default 1].
    #[arg(long)]
    pub retries: Option<u32>,
    /// Bootstrap resamples of each claim's interval [default 10000].
    #[arg(long)]
    pub resamples: Option<usize>,
    /// Confidence of each claim's interval [default 0.95].
    #[arg(long)]
    pub confidence: Option<f64>,
    /// The reproduction's folder.
    #[arg(long, value_name = "DIR", required_unless_present_any = ["resume", "report"])]
    pub out: Option<PathBuf>,
    /// Write the reproduction's folder (both sweeps' trials) but run nothing; `--resume DIR`
    /// runs it.
    #[arg(long)]
    pub plan: bool,
    /// Continue the reproduction in DIR (--parallel and --retries may be given again).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "threads", "backend", "image", "resamples", "confidence", "out", "plan", "report"])]
    pub resume: Option<PathBuf>,
    /// Rewrite DIR/report.md (and its figures) from the trials done so far; runs nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "parallel", "threads", "backend", "image", "retries", "resamples", "confidence", "out", "plan"])]
    pub report: Option<PathBuf>,
}

/// `DIR/reproduce.toml`: what the reproduction was asked for, beside its two sweeps' specs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReproduceSpec {
    /// Tiny budgets: the report says its numbers mean nothing.
    pub quick: bool,
    pub seeds: Vec<u64>,
    pub bootstrap: Bootstrap,
}

/// The claims' intervals: a percentile bootstrap over seeds (see [`claims`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bootstrap {
    /// Resamples of the seeds per interval.
    pub resamples: usize,
    /// The interval's coverage, in (0, 1).
    pub confidence: f64,
    /// Seed of every interval's resampling, so a rewritten report gives the same intervals.
    pub seed: u64,
}

impl Default for Bootstrap {
    fn default() -> Self {
        Self {
            resamples: 10_000,
            confidence: 0.95,
            seed: 0,
        }
    }
}

impl Bootstrap {
    fn validate(&self) -> anyhow::Result<()> {
        if self.resamples < 100 {
            bail!(
                "--resamples {}: a bootstrap interval needs at least 100 resamples",
                self.resamples
            );
        }
        if !(self.confidence > 0.0 && self.confidence < 1.0) {
            bail!(
                "--confidence {}: an interval's confidence lies strictly between 0 and 1, e.g. 0.95",
                self.confidence
            );
        }
        Ok(())
    }
}

impl ReproduceSpec {
    fn read(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join("reproduce.toml");
        if !path.is_file() {
            bail!(
                "{} holds no reproduction (no reproduce.toml); start one with \
                 `armprior reproduce --out {0}`",
                dir.display()
            );
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let spec: Self = toml::from_str(&text)
            .with_context(|| format!("{} is not a reproduction's spec", path.display()))?;
        spec.bootstrap
            .validate()
            .with_context(|| format!("{} no longer validates", path.display()))?;
        Ok(spec)
    }
}

pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    if let Some(dir) = &args.report {
        let spec = ReproduceSpec::read(dir)?;
        let path = report::write(dir, &spec)?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    let stop = crate::cli::stop::on_signal()?;
    let (dir, spec) = match &args.resume {
        Some(dir) => {
            let spec = ReproduceSpec::read(dir)?;
            for part in [MODEL_FREE, MODEL_BASED] {
                let (sweep, before) =
                    crate::sweep::prepare_resume(&dir.join(part), args.parallel, args.retries)?;
                run_part(dir, part, &sweep, &before, &stop)?;
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            (dir.clone(), spec)
        }
        None => {
            let dir = args.out.clone().expect("clap requires --out here");
            let (spec, sweeps) = resolve(&args)?;
            create(&dir, &spec, &sweeps, args.plan)?;
            if args.plan {
                for (part, sweep) in [MODEL_FREE, MODEL_BASED].into_iter().zip(&sweeps) {
                    eprintln!("the {part} sweep: {} trials", sweep.trials()?.len());
                }
                eprintln!(
                    "planned; run it with `armprior reproduce --resume {}`",
                    dir.display()
                );
                return Ok(());
            }
            for (part, sweep) in [MODEL_FREE, MODEL_BASED].into_iter().zip(&sweeps) {
                run_part(&dir, part, sweep, &BTreeMap::new(), &stop)?;
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
            (dir, spec)
        }
    };
    let path = report::write(&dir, &spec)?;
    eprintln!("wrote {}", path.display());
    if stop.load(Ordering::Relaxed) {
        eprintln!(
            "stopped; continue with `armprior reproduce --resume {}`",
            dir.display()
        );
        return Ok(());
    }
    let failed = failed_trials(&dir)?;
    if failed > 0 {
        bail!(
            "{failed} trials failed (the report leaves them out): see `armprior sweep --status \
             {0}/{MODEL_FREE}` and `--status {0}/{MODEL_BASED}`, fix what they say, then \
             `armprior reproduce --resume {0}`",
            dir.display()
        );
    }
    Ok(())
}

/// Runs one of the two sweeps. A sweep whose trials failed does not stop the other: the report
/// says what is missing, and `--resume` retries them.
fn run_part(
    dir: &Path,
    part: &str,
    sweep: &SweepSpec,
    before: &BTreeMap<String, u32>,
    stop: &std::sync::atomic::AtomicBool,
) -> anyhow::Result<()> {
    let sub = dir.join(part);
    eprintln!(
        "reproduce {}: the {part} sweep, {} trials",
        dir.display(),
        sweep.trials()?.len()
    );
    if let Err(e) = crate::sweep::execute(&sub, sweep, before, stop) {
        if failed_trials(dir)? == 0 {
            // Not a failed trial but the sweep itself (the backend, the folder): nothing to
            // report around.
            return Err(e);
        }
        eprintln!("the {part} sweep: {e:#}");
    }
    Ok(())
}

/// Failed trials over both sweeps.
fn failed_trials(dir: &Path) -> anyhow::Result<usize> {
    let mut failed = 0;
    for part in [MODEL_FREE, MODEL_BASED] {
        let sub = dir.join(part);
        if sub.join("trials.csv").is_file() {
            failed += Ledger::open(&sub)?.count(State::Failed);
        }
    }
    Ok(failed)
}

/// The reproduction's spec and its two sweeps, validated.
fn resolve(args: &ReproduceArgs) -> anyhow::Result<(ReproduceSpec, [SweepSpec; 2])> {
    let n = args.seeds.unwrap_or(3);
    if n == 0 {
        bail!("--seeds 0: a reproduction needs at least one seed (and two for its intervals)");
    }
    let bootstrap = Bootstrap {
        resamples: args.resamples.unwrap_or(Bootstrap::default().resamples),
        confidence: args.confidence.unwrap_or(Bootstrap::default().confidence),
        ..Bootstrap::default()
    };
    bootstrap.validate()?;
    let spec = ReproduceSpec {
        quick: args.quick,
        seeds: (0..n).collect(),
        bootstrap,
    };
    let parallel = args.parallel.unwrap_or_else(crate::sweep::cores);
    let backend = args.backend.unwrap_or_default();
    let threads = crate::sweep::resolve_threads(args.threads, parallel, backend)?;
    // Full size, each sweep's base is its algorithm's defaults (PlaNet: 18k steps planned
    // with iCEM, README "PlaNet results"); --quick swaps in the tiny presets.
    let preset = |quick: &str, algo: Algo, what: &str| -> anyhow::Result<Config> {
        Ok(if args.quick {
            let config = Config::from_toml(quick).with_context(|| format!("the {what} preset"))?;
            Config::clone(&config)
        } else {
            Config::defaults_for(algo)
        })
    };
    let mut model_free = preset(QUICK_SAC, Algo::Sac, "model-free")?;
    model_free.train.algo = Algo::Sac;
    if let Some(variant) = args.sac_variant {
        model_free.sac.variant = variant;
    }
    if let Some(warmup) = args.cost_warmup {
        model_free.sac.cost_warmup = warmup;
    }
    if let Some(steps) = args.sac_steps {
        model_free.train.steps = steps;
    }
    let mut model_based = preset(QUICK_PLANET, Algo::Planet, "model-based")?;
    model_based.train.algo = Algo::Planet;
    if let Some(steps) = args.planet_steps {
        model_based.train.steps = steps;
    }
    if let Some(planner) = args.planner {
        planner.apply(&mut model_based.planet);
    }
    let costs: Vec<String> = std::iter::once("none")
        .chain(COST_NAMES)
        .map(String::from)
        .collect();
    let sweeps = [model_free, model_based].map(|mut base| {
        // The paper's task: torque control, and nothing in the reward but the trial's cost.
        base.env.control = ControlMode::Torque;
        crate::sweep::give_threads(&mut base, threads);
        SweepSpec {
            costs: costs.clone(),
            weights: PAPER_WEIGHTS.to_vec(),
            seeds: spec.seeds.clone(),
            parallel,
            backend,
            retries: args.retries.unwrap_or(1),
            image: args
                .image
                .clone()
                .unwrap_or_else(crate::sweep::spec::default_image),
            base,
        }
    });
    for (part, sweep) in [MODEL_FREE, MODEL_BASED].iter().zip(&sweeps) {
        sweep
            .validate()
            .with_context(|| format!("the {part} sweep"))?;
    }
    Ok((spec, sweeps))
}

/// Makes the reproduction's folder, refusing one that holds anything.
/// A plan (`plan`) makes the folder without a swarm to check: `--resume` checks it before
/// anything runs.
fn create(
    dir: &Path,
    spec: &ReproduceSpec,
    sweeps: &[SweepSpec; 2],
    plan: bool,
) -> anyhow::Result<()> {
    if dir.join("reproduce.toml").exists() {
        bail!(
            "{} already holds a reproduction: continue it with `armprior reproduce --resume \
             {0}`, or give another --out",
            dir.display()
        );
    }
    if dir.read_dir().is_ok_and(|mut d| d.next().is_some()) {
        bail!(
            "{} is not empty and holds no reproduction; give a new or empty --out",
            dir.display()
        );
    }
    if sweeps[0].backend == Backend::Swarm && !plan {
        crate::sweep::swarm::preflight(&sweeps[0].image)?;
    }
    for (part, sweep) in [MODEL_FREE, MODEL_BASED].iter().zip(sweeps) {
        crate::sweep::create(&dir.join(part), sweep)?;
    }
    // Last, so a folder with a reproduce.toml holds both sweeps.
    std::fs::write(
        dir.join("reproduce.toml"),
        toml::to_string_pretty(spec).expect("a reproduction's spec serialises to TOML"),
    )
    .with_context(|| format!("writing {}", dir.join("reproduce.toml").display()))?;
    Ok(())
}

/// Both sweeps' specs, as their folders hold them.
fn sweeps(dir: &Path) -> anyhow::Result<[SweepSpec; 2]> {
    let read = |part: &str| SweepSpec::read(&dir.join(part).join("sweep.toml"));
    Ok([read(MODEL_FREE)?, read(MODEL_BASED)?])
}
