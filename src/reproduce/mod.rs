//! `armprior reproduce`: the paper's experiments as sweeps and a report, in the paper's
//! setting, in armprior's, or in both side by side. A reproduction is a folder:
//!
//! - `reproduce.toml`: what was asked for (the settings, seeds, quick or not, the flags that
//!   overrode a setting, the bootstrap's settings, the machine it was made on);
//! - one folder per setting, `paper/` and `armprior/`, each with
//!   - `model-free/`: a sweep (`armprior sweep`'s folder) of SAC with the baseline and each
//!     cost at the paper's three weights, torque control, every seed;
//!   - `model-based/`: a PlaNet sweep, one model per seed trained on the task reward, every
//!     cost at the three weights at decision time;
//!   - `paper-planner/` (the paper's setting, when it trains with a cheaper planner than the
//!     paper's): the first seed's model planning with the paper's CEM at decision time, the
//!     baseline and each cost at 0.1, on a smaller grid ([`Half::PaperPlanner`]);
//!   - `figures/`: Fig. 1b and Fig. 1c from the first seed's policies;
//!   - `setting.toml` (the paper's): the overlay it was made with, each line with its source;
//! - `why/EXPERIMENT/ARM/` (after `--why`): the experiments of "Why a claim fails here",
//!   each arm a sweep made from one of the parts with one change ([`why`]);
//! - `report.md`: what ran (read from every trial's own recorded config), the settings side
//!   by side, where the time went, the Table 1s, the weight tables, the figures and the
//!   claims, each claim's verdict in each setting in one table ([`report`], [`claims`]), and
//!   what the experiments found.
//!
//! The sweeps run one after the other on the sweep machinery, so `--resume` continues from
//! where it stopped, and the report is rewritten from whatever is done each time. `--export`
//! copies the files the report is made from (no checkpoints, replay or policies), so a
//! reproduction can be committed, rebuilt byte for byte by `--report`, and resumed elsewhere
//! ([`export`]).

mod claims;
mod estimate;
mod export;
mod figures;
mod report;
mod why;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{bail, Context as _};
use armprior_common::config::SacVariant;
use armprior_common::costs::COST_NAMES;
use armprior_common::{Algo, Config, ControlMode};
use serde::{Deserialize, Serialize};

use crate::sweep::ledger::{Ledger, State};
use crate::sweep::spec::{Backend, SweepSpec, TrialKind, WeightSeeds};

/// The paper's cost weights (section 3.2): every cost is tried at each.
pub const PAPER_WEIGHTS: [f64; 3] = [0.01, 0.1, 0.5];
/// The weight of the paper's Table 1.
pub const TABLE_WEIGHT: f64 = 0.1;

/// The paper's setting over armprior's defaults, each line with its source.
pub const PAPER_SETTING: &str = include_str!("paper.toml");
/// The paper setting's model-free budget, laid over its SAC trials alone (its PlaNet models
/// keep their own `train.steps`), with its source.
pub const PAPER_SAC: &str = include_str!("paper-sac.toml");
const QUICK_SAC: &str = include_str!("quick-sac.toml");
const QUICK_PLANET: &str = include_str!("quick-planet.toml");
const QUICK_PAPER_PLANNER: &str = include_str!("quick-paper-planner.toml");

/// The layout of `reproduce.toml` and the folders beside it. 1 had no `format` and one
/// setting, its sweeps at `DIR/model-free` and `DIR/model-based`.
const FORMAT: u32 = 2;

/// The grid the paper's planner is scored on: one ring of eight targets.
const PAPER_PLANNER_GRID: (u32, u32) = (1, 8);

#[derive(clap::Args, Debug)]
#[command(after_help = "Examples:\n  \
    armprior reproduce --out repro/paper             # both settings, 3 seeds\n  \
    armprior reproduce --setting armprior --out r      # armprior's setting alone\n  \
    armprior reproduce --quick --seeds 2 --out /tmp/q  # the whole pipeline in minutes\n  \
    armprior reproduce --resume repro/paper\n  \
    armprior reproduce --report repro/paper          # rewrite report.md from what is done\n  \
    armprior reproduce --export repro/paper --out docs/results/r  # the files to commit\n  \
    armprior reproduce --why repro/paper             # plan the experiments of the failing claims\n  \
    armprior reproduce --plan --times-from docs/results/r --out r2  # with a time estimate\n  \
    armprior reproduce --estimate r2 --times-from docs/results/s     # estimate a plan made before")]
pub struct ReproduceArgs {
    /// Which setting: `paper` (src/reproduce/paper.toml over the defaults: the paper's SAC,
    /// fixed weights, SPEC.md's continuity scale, the paper's planner objective, the original
    /// SAC and PlaNet numbers where the paper is silent), `armprior` (today's defaults) or
    /// `both`, reported side by side [default both].
    #[arg(long, value_enum)]
    pub setting: Option<SettingChoice>,
    /// Seeds of every experiment: 0, 1, ... N-1 [default 3].
    #[arg(long, value_name = "N")]
    pub seeds: Option<u64>,
    /// Seeds of the weights other than Table 1's (0.01 and 0.5, in both halves): the first N
    /// of --seeds [default: all of them]. The baseline and the costs at 0.1 take every seed.
    #[arg(long, value_name = "N")]
    pub weight_seeds: Option<u64>,
    /// The same pipeline at tiny budgets (seconds a trial): for tests and a first look. The
    /// report says it is quick; its numbers say nothing about the paper.
    #[arg(long)]
    pub quick: bool,
    /// Which SAC every setting's model-free experiments train, overriding the setting (the
    /// paper's: sac; armprior's: crossq). The report names the override.
    #[arg(long, value_name = "sac|crossq")]
    pub sac_variant: Option<SacVariant>,
    /// The share of each SAC trial's updates over which its cost ramps in, overriding the
    /// setting (the paper's: 0, fixed weights; armprior's: sac.cost_warmup).
    #[arg(long, value_name = "F")]
    pub cost_warmup: Option<f64>,
    /// Environment steps of each SAC trial [default: train.steps; quick 1200].
    #[arg(long)]
    pub sac_steps: Option<u64>,
    /// Environment steps of each PlaNet model [default: train.steps for PlaNet; quick 600].
    #[arg(long)]
    pub planet_steps: Option<u64>,
    /// The planner of the model-based experiments, in training and at decision time,
    /// overriding the setting: `paper` plans as the paper did (CEM, 10 iterations of 1000
    /// candidates, top 100; `armprior planbench` times it against the others).
    #[arg(long, value_name = "icem|cem|paper")]
    pub planner: Option<crate::cli::PlannerChoice>,
    /// Seeds of the paper's planner's subset (the first N of --seeds) [default 1]: each
    /// takes the paper's CEM over a 1x8 grid per cost; two give its claims an interval.
    #[arg(long, value_name = "N")]
    pub paper_planner_seeds: Option<u64>,
    /// Trials at once [default: one per core].
    #[arg(long)]
    pub parallel: Option<usize>,
    /// libtorch threads of each trial (its `eval.workers`, and SAC's `train.torch_threads` or
    /// PlaNet's `planet.train.threads`) [default: the cores shared out between the --parallel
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
    #[command(flatten)]
    pub slurm: crate::sweep::SlurmArgs,
    /// Starts of a failed trial beyond its first [default 1].
    #[arg(long)]
    pub retries: Option<u32>,
    /// Bootstrap resamples of each claim's interval [default 10000].
    #[arg(long)]
    pub resamples: Option<usize>,
    /// Confidence of each claim's interval [default 0.95].
    #[arg(long)]
    pub confidence: Option<f64>,
    /// The reproduction's folder (with --export: where the copy goes).
    #[arg(long, value_name = "DIR", required_unless_present_any = ["resume", "report", "estimate", "why"])]
    pub out: Option<PathBuf>,
    /// Write the reproduction's folder (every sweep's trials) but run nothing; `--resume DIR`
    /// runs it.
    #[arg(long)]
    pub plan: bool,
    /// With --plan or --estimate: estimate the wall time from the per-trial times of the
    /// reproduction or sweep in DIR (a finished one, a partial one, or a committed copy),
    /// scaled to the plan's budgets and grids; repeat it for more sources (each part takes
    /// the first that ran its config). The estimate is kept in the plan's `estimate.toml`,
    /// which the report shows.
    #[arg(long, value_name = "DIR")]
    pub times_from: Vec<PathBuf>,
    /// Estimate the wall time of the plan in DIR from --times-from, into DIR/estimate.toml
    /// (for a plan made without one); runs nothing.
    #[arg(long, value_name = "DIR", requires = "times_from", conflicts_with_all = ["setting", "seeds", "weight_seeds", "paper_planner_seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "parallel", "threads", "backend", "image", "retries", "resamples", "confidence", "out", "plan", "resume", "report", "export", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub estimate: Option<PathBuf>,
    /// Continue the reproduction in DIR (--parallel and --retries may be given again). DIR
    /// may be a committed copy (`--export`): its finished trials count as done.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["setting", "seeds", "weight_seeds", "paper_planner_seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "threads", "backend", "image", "resamples", "confidence", "out", "plan", "report", "export", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub resume: Option<PathBuf>,
    /// Rewrite DIR/report.md (and its figures, where the policies are there) from the trials
    /// done so far; runs nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["setting", "seeds", "weight_seeds", "paper_planner_seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "parallel", "threads", "backend", "image", "retries", "resamples", "confidence", "out", "plan", "export", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub report: Option<PathBuf>,
    /// Copy the reproduction in DIR to --out without checkpoints, replay or policies: the
    /// files its report is made from, and what a resume elsewhere needs (docs/reproduce.md,
    /// "Committing a reproduction").
    #[arg(long, value_name = "DIR", requires = "out", conflicts_with_all = ["setting", "seeds", "weight_seeds", "paper_planner_seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "parallel", "threads", "backend", "image", "retries", "resamples", "confidence", "plan", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub export: Option<PathBuf>,
    /// Plan the experiments of "Why a claim fails here" in the reproduction in DIR: each a
    /// hypothesis for a claim that fails, tested on its first three seeds by sweeps made from
    /// its parts with one change, in DIR/why/ (the sweeps share the parts' --parallel,
    /// threads and backend); `--resume DIR` runs them after the parts, and the report tests
    /// each. Runs nothing.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["setting", "seeds", "weight_seeds", "paper_planner_seeds", "quick", "sac_variant", "cost_warmup", "sac_steps", "planet_steps", "planner", "parallel", "threads", "backend", "image", "retries", "resamples", "confidence", "out", "plan", "resume", "report", "export", "estimate", "partition", "time", "cpus_per_trial", "mem_per_trial", "account", "qos", "signal_before", "sbatch", "live_endpoint"])]
    pub why: Option<PathBuf>,
}

/// `--setting`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SettingChoice {
    Paper,
    Armprior,
    Both,
}

/// One setting of the experiments: the paper's, or armprior's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Setting {
    Paper,
    Armprior,
}

impl Setting {
    /// Its folder, and its column in the report.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Armprior => "armprior",
        }
    }

    pub fn title(self) -> &'static str {
        match self {
            Self::Paper => "the paper's setting",
            Self::Armprior => "armprior's setting",
        }
    }
}

/// One sweep of a setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Half {
    /// SAC with the costs in its reward.
    ModelFree,
    /// PlaNet with the costs in its planner's objective at decision time.
    ModelBased,
    /// The paper's CEM (10 x 1000) at decision time on the first seed's model of
    /// `model-based/` (the first `--paper-planner-seeds`), on a 1 x 8 grid: the decision-time
    /// claims checked with the paper's own planner where it is too slow for every model's
    /// training and every grid.
    PaperPlanner,
}

impl Half {
    pub const ALL: [Half; 3] = [Half::ModelFree, Half::ModelBased, Half::PaperPlanner];

    pub fn dir_name(self) -> &'static str {
        match self {
            Self::ModelFree => "model-free",
            Self::ModelBased => "model-based",
            Self::PaperPlanner => "paper-planner",
        }
    }
}

/// One sweep of the reproduction: a setting's half.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Part {
    pub setting: Setting,
    pub half: Half,
}

impl Part {
    pub fn dir(self, root: &Path) -> PathBuf {
        root.join(self.setting.name()).join(self.half.dir_name())
    }

    /// `paper/model-free`.
    pub fn label(self) -> String {
        format!("{}/{}", self.setting.name(), self.half.dir_name())
    }
}

/// `DIR/reproduce.toml`: what the reproduction was asked for, beside its sweeps' specs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReproduceSpec {
    /// The folder's layout ([`FORMAT`]).
    pub format: u32,
    /// Tiny budgets: the report says its numbers mean nothing.
    pub quick: bool,
    pub seeds: Vec<u64>,
    /// The seeds of the weights other than Table 1's, where fewer than `seeds`
    /// (`--weight-seeds`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight_seeds: Option<Vec<u64>>,
    pub settings: Vec<Setting>,
    /// The flags that overrode every setting, as given (`--sac-variant crossq`).
    pub overrides: Vec<String>,
    /// The machine the reproduction was made on (its CPU and cores), for time estimates
    /// read from it.
    pub machine: String,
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
        let table: toml::Table = toml::from_str(&text)
            .with_context(|| format!("{} is not a reproduction's spec", path.display()))?;
        match table.get("format").and_then(toml::Value::as_integer) {
            Some(f) if f == i64::from(FORMAT) => {}
            None => bail!(
                "{} is a reproduction of an older armprior (format 1: one setting, its sweeps at \
                 {1}/model-free and {1}/model-based, no settings side by side); this build \
                 neither reports nor resumes it. Run a new one (`armprior reproduce --out DIR`); \
                 docs/results.md says what the old committed one held",
                path.display(),
                dir.display()
            ),
            Some(f) => bail!(
                "{} has format {f}; this build reads format {FORMAT}: use the armprior that \
                 made it",
                path.display()
            ),
        }
        let spec: Self = toml::Value::Table(table)
            .try_into()
            .with_context(|| format!("{} is not a reproduction's spec", path.display()))?;
        spec.bootstrap
            .validate()
            .with_context(|| format!("{} no longer validates", path.display()))?;
        if spec.settings.is_empty() {
            bail!("{} names no setting", path.display());
        }
        Ok(spec)
    }

    /// The parts whose sweep is in `dir`, in the order they run.
    pub fn parts(&self, dir: &Path) -> Vec<Part> {
        self.settings
            .iter()
            .flat_map(|&setting| Half::ALL.map(|half| Part { setting, half }))
            .filter(|part| part.dir(dir).join("sweep.toml").is_file())
            .collect()
    }
}

/// `armprior reproduce`: one of --estimate, --report and --export on a folder made before;
/// else a new reproduction (only planned with --plan) or --resume of one, its report, and
/// what failed.
pub fn run(args: ReproduceArgs) -> anyhow::Result<()> {
    if !args.times_from.is_empty() && !args.plan && args.estimate.is_none() {
        bail!("--times-from goes with --plan (a new plan) or --estimate DIR (one made before)");
    }
    if let Some(dir) = &args.estimate {
        return write_estimate(dir, &args.times_from);
    }
    if let Some(dir) = &args.report {
        let path = report::write(dir, &ReproduceSpec::read(dir)?)?;
        eprintln!("wrote {}", path.display());
        return Ok(());
    }
    if let Some(dir) = &args.why {
        return plan_why(dir);
    }
    if let Some(dir) = &args.export {
        let out = args
            .out
            .as_deref()
            .expect("clap requires --out with --export");
        return copy_out(dir, out);
    }
    let stop = crate::cli::stop::on_signal()?;
    let (dir, spec) = match &args.resume {
        Some(dir) => (dir.clone(), resume(dir, &args, &stop)?),
        None => {
            let dir = args.out.clone().expect("clap requires --out here");
            let Some(spec) = start(&dir, &args, &stop)? else {
                return Ok(());
            };
            (dir, spec)
        }
    };
    finish(&dir, &spec, &stop)
}

/// `--estimate DIR`: the time estimate of a reproduction made before, from `--times-from`.
fn write_estimate(dir: &Path, times_from: &[PathBuf]) -> anyhow::Result<()> {
    let spec = ReproduceSpec::read(dir)?;
    let estimate = estimate::estimate(dir, &spec, times_from)?;
    let path = estimate.write_new(dir)?;
    eprint!("{}", estimate.text());
    eprintln!(
        "wrote {}; the report shows it (`armprior reproduce --report {}` rewrites it now)",
        path.display(),
        dir.display()
    );
    Ok(())
}

/// `--why DIR`: the experiments' sweeps, planned beside the parts.
fn plan_why(dir: &Path) -> anyhow::Result<()> {
    let spec = ReproduceSpec::read(dir)?;
    let made = why::plan(dir, &spec)?;
    if made.is_empty() {
        eprintln!(
            "{}: every experiment the reproduction has parts for is planned already",
            dir.display()
        );
        return Ok(());
    }
    let mut total = 0.0;
    for (label, trials, seconds) in &made {
        match seconds {
            Some(seconds) => {
                total += seconds;
                eprintln!(
                    "{label}: {trials} trials, about {:.0} min of trial time (at the mean of \
                     its part's finished trials)",
                    seconds / 60.0
                );
            }
            None => eprintln!(
                "{label}: {trials} trials, not estimated (its part has no finished trial of \
                 each kind it runs)"
            ),
        }
    }
    eprintln!(
        "planned; about {:.1} h of trial time in all, as estimated (divide by the trials run \
         at once); run them with `armprior reproduce --resume {}` (after any part not \
         finished)",
        total / 3600.0,
        dir.display()
    );
    Ok(())
}

/// `--export DIR --out OUT`: the folder's results, without what can be rebuilt.
fn copy_out(dir: &Path, out: &Path) -> anyhow::Result<()> {
    let spec = ReproduceSpec::read(dir)?;
    let bytes = export::export(dir, &spec, out)?;
    eprintln!(
        "copied {} into {} ({:.1} MB): `armprior reproduce --report {1}` rebuilds its report, \
         `--resume {1}` continues it",
        dir.display(),
        out.display(),
        bytes as f64 / 1e6
    );
    Ok(())
}

/// `--resume DIR`: every part's sweep continued in order, then the experiments' arms,
/// until one is stopped.
fn resume(dir: &Path, args: &ReproduceArgs, stop: &AtomicBool) -> anyhow::Result<ReproduceSpec> {
    let spec = ReproduceSpec::read(dir)?;
    for part in spec.parts(dir) {
        let (sweep, before) =
            crate::sweep::prepare_resume(&part.dir(dir), args.parallel, args.retries)?;
        run_part(dir, &spec, part, &sweep, &before, stop)?;
        if stop.load(Ordering::Relaxed) {
            return Ok(spec);
        }
    }
    for (experiment, arm) in why::planned(dir) {
        let sub = arm.dir(dir, experiment);
        let (sweep, before) = crate::sweep::prepare_resume(&sub, args.parallel, args.retries)?;
        eprintln!(
            "reproduce {}: the {} sweep, {} trials",
            dir.display(),
            arm.label(experiment),
            sweep.trials()?.len()
        );
        if let Err(e) = crate::sweep::execute(&sub, &sweep, &before, stop) {
            if why::failed_trials(dir)?.is_empty() {
                return Err(e);
            }
            eprintln!("the {} sweep: {e:#}", arm.label(experiment));
        }
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(spec)
}

/// A new reproduction in `dir`: its folder, then (unless `--plan` only plans it, returning
/// `None`) every part's sweep in order, until one is stopped.
fn start(
    dir: &Path,
    args: &ReproduceArgs,
    stop: &AtomicBool,
) -> anyhow::Result<Option<ReproduceSpec>> {
    let (spec, sweeps) = resolve(args)?;
    estimate::check_sources(&args.times_from)?;
    create(dir, &spec, &sweeps, args.plan)?;
    if args.plan {
        for (part, sweep) in &sweeps {
            eprintln!("{}: {} trials", part.label(), sweep.trials()?.len());
        }
        if args.times_from.is_empty() {
            eprintln!(
                "no time estimate: give --times-from DIR, a finished reproduction or sweep of \
                 the same configs (a committed one will do), to scale its per-trial times"
            );
        } else {
            let estimate = estimate::estimate(dir, &spec, &args.times_from)?;
            estimate.write_new(dir)?;
            eprint!("{}", estimate.text());
        }
        eprintln!(
            "planned; run it with `armprior reproduce --resume {}`",
            dir.display()
        );
        return Ok(None);
    }
    for (part, sweep) in &sweeps {
        run_part(dir, &spec, *part, sweep, &BTreeMap::new(), stop)?;
        if stop.load(Ordering::Relaxed) {
            break;
        }
    }
    Ok(Some(spec))
}

/// After the sweeps: the report, then how to continue a stopped reproduction or which trials
/// failed.
fn finish(dir: &Path, spec: &ReproduceSpec, stop: &AtomicBool) -> anyhow::Result<()> {
    let path = report::write(dir, spec)?;
    eprintln!("wrote {}", path.display());
    if stop.load(Ordering::Relaxed) {
        eprintln!(
            "stopped; continue with `armprior reproduce --resume {}`",
            dir.display()
        );
        return Ok(());
    }
    let failed = failed_trials(dir, spec)?;
    if !failed.is_empty() {
        bail!(
            "trials failed (the report leaves them out): {}; see `armprior sweep --status \
             {}/PART`, fix what they say, then `armprior reproduce --resume {1}`",
            failed.join(", "),
            dir.display()
        );
    }
    Ok(())
}

/// Runs one sweep. A sweep whose trials failed does not stop the others: the report says what
/// is missing, and `--resume` retries them.
fn run_part(
    dir: &Path,
    spec: &ReproduceSpec,
    part: Part,
    sweep: &SweepSpec,
    before: &BTreeMap<String, u32>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    let sub = part.dir(dir);
    if part.half == Half::PaperPlanner {
        adopt_models(
            &sub,
            &Part {
                half: Half::ModelBased,
                ..part
            }
            .dir(dir),
            sweep,
        )?;
    }
    eprintln!(
        "reproduce {}: the {} sweep, {} trials",
        dir.display(),
        part.label(),
        sweep.trials()?.len()
    );
    if let Err(e) = crate::sweep::execute(&sub, sweep, before, stop) {
        if failed_trials(dir, spec)?.is_empty() {
            // Not a failed trial but the sweep itself (the backend, the folder): nothing to
            // report around.
            return Err(e);
        }
        eprintln!("the {} sweep: {e:#}", part.label());
    }
    Ok(())
}

/// The paper's planner plans with the models of the setting's `model-based/` sweep: each
/// model trial of `sub` is that sweep's finished one, its model copied in (and marked done),
/// or failed when that one did not finish, so that the sweep never trains a model itself.
fn adopt_models(sub: &Path, source: &Path, sweep: &SweepSpec) -> anyhow::Result<()> {
    let mut ledger = Ledger::open(sub)?;
    let from = Ledger::open(source)?;
    for trial in sweep.trials()? {
        if trial.kind != TrialKind::Train
            || ledger.get(&trial.id).map(|r| r.state) == Some(State::Done)
        {
            continue;
        }
        let there = source.join("runs").join(&trial.id);
        let model = there.join(armprior_planner_model_file());
        let record = ledger.get_mut(&trial.id);
        match from.get(&trial.id).map(|r| r.state) {
            Some(State::Done) if model.is_file() => {
                let here = sub.join("runs").join(&trial.id);
                std::fs::create_dir_all(here.join("checkpoint"))
                    .with_context(|| format!("creating {}", here.display()))?;
                for file in [
                    armprior_planner_model_file(),
                    "checkpoint/counters.json",
                    "config.toml",
                    "scorecard.json",
                ] {
                    if there.join(file).is_file() {
                        std::fs::copy(there.join(file), here.join(file))
                            .with_context(|| format!("copying {}", there.join(file).display()))?;
                    }
                }
                record.state = State::Done;
                record.reason = format!("the model of ../model-based/runs/{}", trial.id);
            }
            state => {
                record.state = State::Failed;
                record.reason = format!(
                    "its model, ../model-based/runs/{}, is {} (run `armprior reproduce \
                     --resume` once it is done)",
                    trial.id,
                    state.map_or("missing", |s| if s == State::Done {
                        "done but its model file is gone"
                    } else {
                        s.name()
                    })
                );
            }
        }
    }
    ledger.save()
}

/// The file a PlaNet run's model is saved in.
fn armprior_planner_model_file() -> &'static str {
    // Spelled here too for the build without libtorch, which has no planner crate.
    "model.safetensors"
}

/// The failed trials of every part, as `part/id`, then of the experiments' arms.
fn failed_trials(dir: &Path, spec: &ReproduceSpec) -> anyhow::Result<Vec<String>> {
    let mut failed = Vec::new();
    for part in spec.parts(dir) {
        failed.extend(failed_in(&part.dir(dir), &part.label())?);
    }
    failed.extend(why::failed_trials(dir)?);
    Ok(failed)
}

/// The failed trials of the sweep in `sub`, as `label/id` (none before it has a ledger).
fn failed_in(sub: &Path, label: &str) -> anyhow::Result<Vec<String>> {
    if !sub.join("trials.csv").is_file() {
        return Ok(Vec::new());
    }
    Ok(Ledger::open(sub)?
        .records
        .into_iter()
        .filter(|r| r.state == State::Failed)
        .map(|r| format!("{label}/{}", r.id))
        .collect())
}

/// A setting's base config for `algo`: the defaults, the paper's overlay for the paper's
/// setting, then `--quick`'s sizes. Not yet validated.
pub fn setting_base(setting: Setting, algo: Algo, quick: bool) -> anyhow::Result<Config> {
    let mut config = Config::defaults_for(algo);
    if setting == Setting::Paper {
        config = config
            .overlay(PAPER_SETTING)
            .context("src/reproduce/paper.toml")?;
        if algo == Algo::Sac {
            config = config
                .overlay(PAPER_SAC)
                .context("src/reproduce/paper-sac.toml")?;
        }
    }
    if quick {
        let (preset, what) = match algo {
            Algo::Sac => (QUICK_SAC, "quick-sac.toml"),
            Algo::Planet => (QUICK_PLANET, "quick-planet.toml"),
        };
        config = config.overlay(preset).with_context(|| what.to_owned())?;
    }
    config.train.algo = algo;
    // The paper's task: torque control, and nothing in the reward but the trial's cost.
    config.env.control = ControlMode::Torque;
    Ok(config)
}

/// The flags that override every setting, applied, and as the report names them.
fn overrides(args: &ReproduceArgs, free: &mut Config, based: &mut Config) -> Vec<String> {
    let mut given = Vec::new();
    if let Some(variant) = args.sac_variant {
        free.sac.variant = variant;
        given.push(format!("--sac-variant {variant}"));
    }
    if let Some(warmup) = args.cost_warmup {
        free.sac.cost_warmup = warmup;
        given.push(format!("--cost-warmup {warmup}"));
    }
    if let Some(steps) = args.sac_steps {
        free.train.steps = steps;
        given.push(format!("--sac-steps {steps}"));
    }
    if let Some(steps) = args.planet_steps {
        based.train.steps = steps;
        given.push(format!("--planet-steps {steps}"));
    }
    if let Some(planner) = args.planner {
        planner.apply(&mut based.planet);
        given.push(format!("--planner {planner}"));
    }
    given
}

/// The reproduction's spec and its sweeps, validated.
fn resolve(args: &ReproduceArgs) -> anyhow::Result<(ReproduceSpec, Vec<(Part, SweepSpec)>)> {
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
    let settings = match args.setting.unwrap_or(SettingChoice::Both) {
        SettingChoice::Paper => vec![Setting::Paper],
        SettingChoice::Armprior => vec![Setting::Armprior],
        SettingChoice::Both => vec![Setting::Paper, Setting::Armprior],
    };
    let seeds: Vec<u64> = (0..n).collect();
    // Every seed is what no --weight-seeds means: nothing recorded.
    let weight_seeds = match args.weight_seeds {
        Some(k) if k != n => Some(first_seeds("--weight-seeds", "each weight", k, n)?),
        _ => None,
    };
    let plan = SweepPlan::new(args, weight_seeds.as_deref(), n)?;
    let mut sweeps = Vec::new();
    let mut given = Vec::new();
    for &setting in &settings {
        let mut free = setting_base(setting, Algo::Sac, args.quick)?;
        let mut based = setting_base(setting, Algo::Planet, args.quick)?;
        given = overrides(args, &mut free, &mut based);
        sweeps.extend(plan.parts(setting, free, based, &seeds, args.quick)?);
    }
    for (part, sweep) in &mut sweeps {
        if plan.backend == Backend::Slurm && args.parallel.is_none() {
            // On Slurm the scheduler decides how many run at once: no throttle.
            sweep.parallel = sweep.trials()?.len().max(1);
        }
        sweep
            .validate()
            .with_context(|| format!("the {} sweep", part.label()))?;
    }
    let spec = ReproduceSpec {
        format: FORMAT,
        quick: args.quick,
        seeds,
        weight_seeds,
        settings,
        overrides: given,
        machine: machine(),
        bootstrap,
    };
    Ok((spec, sweeps))
}

/// What every sweep of a reproduction shares (the costs, the seeds of the weights off Table
/// 1, how trials run), and the paper's planner's seeds.
struct SweepPlan {
    costs: Vec<String>,
    /// The weights other than Table 1's on their fewer seeds (none: every weight on every
    /// seed).
    fewer: Vec<WeightSeeds>,
    subset_seeds: Vec<u64>,
    parallel: usize,
    backend: Backend,
    slurm: crate::sweep::slurm::SlurmOptions,
    threads: i32,
    retries: u32,
    image: String,
}

impl SweepPlan {
    fn new(args: &ReproduceArgs, weight_seeds: Option<&[u64]>, n: u64) -> anyhow::Result<Self> {
        let fewer = weight_seeds
            .iter()
            .flat_map(|seeds| {
                PAPER_WEIGHTS
                    .into_iter()
                    .filter(|&w| w != TABLE_WEIGHT)
                    .map(|weight| WeightSeeds {
                        weight,
                        seeds: seeds.to_vec(),
                    })
            })
            .collect();
        let subset_seeds = first_seeds(
            "--paper-planner-seeds",
            "the paper's planner",
            args.paper_planner_seeds.unwrap_or(1),
            n,
        )?;
        let parallel = args.parallel.unwrap_or_else(crate::sweep::cores);
        let backend = args.backend.unwrap_or_default();
        let (slurm, threads) =
            crate::sweep::slurm_options(&args.slurm, None, backend, args.threads)?;
        Ok(Self {
            costs: std::iter::once("none")
                .chain(COST_NAMES)
                .map(String::from)
                .collect(),
            fewer,
            subset_seeds,
            parallel,
            backend,
            slurm,
            threads: crate::sweep::resolve_threads(threads, parallel, backend)?,
            retries: args.retries.unwrap_or(1),
            image: args
                .image
                .clone()
                .unwrap_or_else(crate::sweep::spec::default_image),
        })
    }

    /// The sweep of every cost at `weights` on `seeds` over `base`.
    fn sweep(&self, mut base: Config, weights: Vec<f64>, seeds: Vec<u64>) -> SweepSpec {
        crate::sweep::give_threads(&mut base, self.threads);
        SweepSpec {
            costs: self.costs.clone(),
            weight_seeds: self
                .fewer
                .iter()
                .filter(|ws| weights.contains(&ws.weight))
                .cloned()
                .collect(),
            weights,
            seeds,
            parallel: self.parallel,
            backend: self.backend,
            retries: self.retries,
            image: self.image.clone(),
            slurm: self.slurm.clone(),
            base,
        }
    }

    /// A setting's parts: its model-free and model-based halves, and the paper's planner on
    /// its subset where the setting trains with a cheaper one.
    fn parts(
        &self,
        setting: Setting,
        free: Config,
        based: Config,
        seeds: &[u64],
        quick: bool,
    ) -> anyhow::Result<Vec<(Part, SweepSpec)>> {
        let part = |half| Part { setting, half };
        let mut paper = based.clone();
        paper.planet.use_paper_planner();
        let subset = setting == Setting::Paper && paper.planet != based.planet;
        let mut parts = vec![
            (
                part(Half::ModelFree),
                self.sweep(free, PAPER_WEIGHTS.to_vec(), seeds.to_vec()),
            ),
            (
                part(Half::ModelBased),
                self.sweep(based, PAPER_WEIGHTS.to_vec(), seeds.to_vec()),
            ),
        ];
        if subset {
            (paper.eval.rings, paper.eval.sectors) = PAPER_PLANNER_GRID;
            if quick {
                paper = paper
                    .overlay(QUICK_PAPER_PLANNER)
                    .context("quick-paper-planner.toml")?;
            }
            parts.push((
                part(Half::PaperPlanner),
                self.sweep(paper, vec![TABLE_WEIGHT], self.subset_seeds.clone()),
            ));
        }
        Ok(parts)
    }
}

/// The first `k` of the `n` seeds, for a `flag` that gives `who` fewer seeds than `--seeds`.
fn first_seeds(flag: &str, who: &str, k: u64, n: u64) -> anyhow::Result<Vec<u64>> {
    match k {
        0 => bail!("{flag} 0: {who} needs one seed at least"),
        k if k > n => bail!("{flag} {k}: at most --seeds ({n})"),
        k => Ok((0..k).collect()),
    }
}

/// This machine in a few words: its CPU model and cores.
pub fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, name)| name.trim().to_owned())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_owned());
    format!("{cpu}, {} cores", crate::sweep::cores())
}

/// Makes the reproduction's folder, refusing one that holds anything.
/// A plan (`plan`) makes the folder without a swarm to check: `--resume` checks it before
/// anything runs.
fn create(
    dir: &Path,
    spec: &ReproduceSpec,
    sweeps: &[(Part, SweepSpec)],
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
    if let (Some((_, first)), false) = (sweeps.first(), plan) {
        // No swarm or image, no Slurm controller: refused before the folder is made.
        crate::sweep::preflight(first)?;
    }
    for (part, sweep) in sweeps {
        crate::sweep::create(&part.dir(dir), sweep)?;
    }
    if spec.settings.contains(&Setting::Paper) {
        let path = dir.join(Setting::Paper.name()).join("setting.toml");
        std::fs::write(&path, paper_setting_file())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    // Last, so a folder with a reproduce.toml holds every sweep.
    std::fs::write(
        dir.join("reproduce.toml"),
        toml::to_string_pretty(spec).expect("a reproduction's spec serialises to TOML"),
    )
    .with_context(|| format!("writing {}", dir.join("reproduce.toml").display()))?;
    Ok(())
}

/// `paper/setting.toml`: the overlays the paper's setting was made with, every line with its
/// source (paper-sac.toml's only for the model-free half, as its first line says).
pub fn paper_setting_file() -> String {
    format!("{PAPER_SETTING}\n{PAPER_SAC}")
}

/// A part's sweep spec, as its folder holds it.
fn sweep_of(dir: &Path, part: Part) -> anyhow::Result<SweepSpec> {
    SweepSpec::read(&part.dir(dir).join("sweep.toml"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_settings_budget_is_laid_over_its_sac_trials_alone() {
        let budget: toml::Table = toml::from_str(PAPER_SAC).unwrap();
        let steps = budget["train"]["steps"].as_integer().unwrap() as u64;
        let free = setting_base(Setting::Paper, Algo::Sac, false).unwrap();
        assert_eq!(free.train.steps, steps);
        // PlaNet keeps its own budget, the same in both settings.
        let based = setting_base(Setting::Paper, Algo::Planet, false).unwrap();
        let ours = setting_base(Setting::Armprior, Algo::Planet, false).unwrap();
        assert_eq!(based.train.steps, 18_000);
        assert_eq!(ours.train.steps, 18_000);
        // armprior's SAC keeps the default; --quick's tiny budget is laid over both.
        assert_eq!(
            setting_base(Setting::Armprior, Algo::Sac, false)
                .unwrap()
                .train
                .steps,
            Config::default().train.steps
        );
        let quick = setting_base(Setting::Paper, Algo::Sac, true).unwrap();
        assert_eq!(quick.train.steps, 1200);
    }

    fn args(extra: &[&str]) -> ReproduceArgs {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            args: ReproduceArgs,
        }
        let mut argv = vec!["reproduce", "--out", "/nonexistent/r", "--parallel", "2"];
        argv.extend_from_slice(extra);
        <Cli as clap::Parser>::parse_from(argv).args
    }

    #[test]
    fn weight_seeds_run_the_weights_beside_table_1s_on_fewer_seeds() {
        let (spec, sweeps) = resolve(&args(&[
            "--setting",
            "paper",
            "--seeds",
            "5",
            "--weight-seeds",
            "3",
        ]))
        .unwrap();
        assert_eq!(spec.seeds, [0, 1, 2, 3, 4]);
        assert_eq!(spec.weight_seeds, Some(vec![0, 1, 2]));
        let count = |half: Half| {
            let (_, sweep) = sweeps.iter().find(|(p, _)| p.half == half).unwrap();
            sweep.trials().unwrap()
        };
        // Model-free: (the baseline + 5 costs at 0.1) x 5 seeds + 5 costs x 2 weights x 3 = 60.
        let free = count(Half::ModelFree);
        assert_eq!(free.len(), 60);
        assert!(free
            .iter()
            .all(|t| t.weight == Some(TABLE_WEIGHT) || t.weight.is_none() || t.seed < 3));
        // Model-based: 5 models + 6 x 5 evaluations at 0.1 and of the baseline + 30 = 65.
        assert_eq!(count(Half::ModelBased).len(), 65);
        // The paper's planner: w = 0.1 alone, on its own subset (1 model + 6 evaluations).
        assert_eq!(count(Half::PaperPlanner).len(), 7);
        // As many as --seeds is every seed: nothing recorded.
        let (spec, _) = resolve(&args(&["--seeds", "3", "--weight-seeds", "3"])).unwrap();
        assert_eq!(spec.weight_seeds, None);
        for (bad, says) in [("0", "one seed at least"), ("4", "at most --seeds (3)")] {
            let e = resolve(&args(&["--seeds", "3", "--weight-seeds", bad])).unwrap_err();
            assert!(format!("{e:#}").contains(says), "{e:#}");
        }
    }
}
