//! Committing a reproduction, and estimating one from another's times.
//!
//! `--export DIR --out COPY` copies what the report is made from, and what a resume needs,
//! without checkpoints, replay, policies or logs:
//!
//! - `reproduce.toml`, `report.md`, and per setting `setting.toml` and `figures/*.svg` (the
//!   figures are kept as drawn: they are redrawn only where the policies are there);
//! - per sweep `sweep.toml`, `trials.csv`, `results.csv` and `table.md`;
//! - per finished trial its recorded `config.toml`, `scorecard.json`, the
//!   evaluations `scorecards/*.json` (the learning curve) and `metrics.csv`;
//! - per trial not finished only its `trial.toml`, so a resume starts it afresh: a trial that
//!   was running when the copy was made loses what it had trained, no more;
//! - a PlaNet model's `model.safetensors` (and its counters) while any decision-time
//!   evaluation of it is not finished, so the resume can plan with it.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{bail, Context as _};
use armprior_common::Config;

use super::{sweep_of, Half, ReproduceSpec};
use crate::sweep::ledger::{seconds_between, Ledger, State};
use crate::sweep::spec::{SweepSpec, Trial, TrialKind};

/// The files of a finished trial's run folder that are kept (its `trial.toml` only starts a
/// trial, and its `config.toml` records what ran).
const TRIAL_FILES: [&str; 4] = [
    "config.toml",
    "scorecard.json",
    "metrics.csv",
    "checkpoint/counters.json",
];

/// Copies the reproduction in `dir` into `out` (new or empty); returns the bytes copied.
pub fn export(dir: &Path, spec: &ReproduceSpec, out: &Path) -> anyhow::Result<u64> {
    if out.read_dir().is_ok_and(|mut d| d.next().is_some()) {
        bail!(
            "{} is not empty; --export copies into a new or empty folder",
            out.display()
        );
    }
    if let (Ok(a), Ok(b)) = (dir.canonicalize(), out.canonicalize()) {
        if a == b {
            bail!("--out is the reproduction itself; give another folder");
        }
    }
    let mut copier = Copier {
        from: dir,
        to: out,
        bytes: 0,
    };
    copier.file("reproduce.toml")?;
    copier.file("report.md")?;
    for setting in &spec.settings {
        copier.file(&format!("{}/setting.toml", setting.name()))?;
        let figures = format!("{}/figures", setting.name());
        copier.folder(&figures, "svg")?;
    }
    for part in spec.parts(dir) {
        let rel = format!("{}/{}", part.setting.name(), part.half.dir_name());
        for file in ["sweep.toml", "trials.csv", "results.csv", "table.md"] {
            copier.file(&format!("{rel}/{file}"))?;
        }
        let sweep = sweep_of(dir, part)?;
        let ledger = Ledger::open(&part.dir(dir))?;
        let trials = sweep.trials()?;
        let done = |id: &str| ledger.get(id).is_some_and(|r| r.state == State::Done);
        for trial in &trials {
            let run = format!("{rel}/runs/{}", trial.id);
            if !done(&trial.id) {
                copier.file(&format!("{run}/trial.toml"))?;
                continue;
            }
            for file in TRIAL_FILES {
                copier.file(&format!("{run}/{file}"))?;
            }
            copier.folder(&format!("{run}/scorecards"), "json")?;
            if serves_pending(trial, &trials, &done) {
                copier.file(&format!("{run}/model.safetensors"))?;
            }
        }
    }
    Ok(copier.bytes)
}

/// Whether `trial` is a model that some evaluation not yet done plans with.
fn serves_pending(trial: &Trial, trials: &[Trial], done: &dyn Fn(&str) -> bool) -> bool {
    trial.kind == TrialKind::Train
        && trials.iter().any(|t| {
            matches!(&t.kind, TrialKind::Evaluate { model } if *model == trial.id) && !done(&t.id)
        })
}

struct Copier<'a> {
    from: &'a Path,
    to: &'a Path,
    bytes: u64,
}

impl Copier<'_> {
    /// Copies `rel` where it exists.
    fn file(&mut self, rel: &str) -> anyhow::Result<()> {
        let source = self.from.join(rel);
        if !source.is_file() {
            return Ok(());
        }
        let target = self.to.join(rel);
        if let Some(parent) = target.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        self.bytes += std::fs::copy(&source, &target)
            .with_context(|| format!("copying {} to {}", source.display(), target.display()))?;
        Ok(())
    }

    /// Copies every `*.ext` file of folder `rel`.
    fn folder(&mut self, rel: &str, ext: &str) -> anyhow::Result<()> {
        let Ok(entries) = std::fs::read_dir(self.from.join(rel)) else {
            return Ok(());
        };
        let mut names: Vec<String> = entries
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(&format!(".{ext}")))
            .collect();
        names.sort();
        for name in names {
            self.file(&format!("{rel}/{name}"))?;
        }
        Ok(())
    }
}

/// What one trial of a kind cost in a finished reproduction: seconds per environment step
/// (a training trial) or per grid target (a decision-time evaluation).
#[derive(Default)]
struct Rates {
    train: Vec<f64>,
    evaluate: Vec<f64>,
}

fn targets(config: &Config) -> usize {
    armprior_evaluator::grid_targets(&config.env, &config.eval)
        .0
        .len()
}

fn rates(dir: &Path, sweep: &SweepSpec) -> anyhow::Result<Rates> {
    let ledger = Ledger::open(dir)?;
    let mut rates = Rates::default();
    for trial in sweep.trials()? {
        let Some(record) = ledger.get(&trial.id) else {
            continue;
        };
        if record.state != State::Done {
            continue;
        }
        let Some(seconds) = seconds_between(&record.started, &record.ended) else {
            continue;
        };
        match trial.kind {
            TrialKind::Train => rates
                .train
                .push(seconds / trial.config.train.steps.max(1) as f64),
            TrialKind::Evaluate { .. } => rates
                .evaluate
                .push(seconds / targets(&trial.config).max(1) as f64),
        }
    }
    Ok(rates)
}

/// A config as far as its time per step or per target goes: its budget, grid, seed, costs and
/// threads aside.
fn comparable(config: &Config) -> Config {
    let mut c = config.clone();
    c.train.steps = 0;
    c.train.seed = 0;
    c.costs = Default::default();
    c.eval = Default::default();
    c.train.torch_threads = 1;
    c.planet.train_threads = 1;
    c
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// The wall-time estimate of the plan in `dir`, from the per-trial times of the reproduction
/// in `from`, part by part: each training trial at the source's seconds per step times its
/// steps, each evaluation at the source's seconds per target times its targets, a part's
/// trials packed perfectly onto its `parallel` slots. A part's times carry over only from a
/// source part that ran the same config but for its budget, grid and threads (a quick run's
/// tiny networks say nothing of a full one's).
pub fn estimate(dir: &Path, spec: &ReproduceSpec, from: &Path) -> anyhow::Result<String> {
    let source = ReproduceSpec::read(from).context("--times-from")?;
    let mut text = format!(
        "estimate from the trial times of {} (made on {}; this machine: {}):\n",
        from.display(),
        source.machine,
        super::machine()
    );
    let (mut total, mut unknown) = (0.0, Vec::new());
    for part in spec.parts(dir) {
        let plan = sweep_of(dir, part)?;
        let (rates, why) = if !source.parts(from).contains(&part) {
            (Rates::default(), " (not in the source)")
        } else {
            let timed = sweep_of(from, part)?;
            if comparable(&timed.base) == comparable(&plan.base) {
                (rates(&part.dir(from), &timed)?, "")
            } else {
                (
                    Rates::default(),
                    " (the source's part ran another config than the budget and grid: its \
                     times do not carry over)",
                )
            }
        };
        let (train, evaluate) = (mean(&rates.train), mean(&rates.evaluate));
        let mut seconds = 0.0;
        let mut missing = 0;
        for trial in plan.trials()? {
            let cost = match &trial.kind {
                // The paper's planner adopts its models: nothing to train.
                TrialKind::Train if part.half == Half::PaperPlanner => Some(0.0),
                TrialKind::Train => train.map(|r| r * trial.config.train.steps as f64),
                TrialKind::Evaluate { .. } => evaluate.map(|r| r * targets(&trial.config) as f64),
            };
            match cost {
                Some(s) => seconds += s,
                None => missing += 1,
            }
        }
        let wall = seconds / plan.parallel as f64;
        total += wall;
        let _ = writeln!(
            text,
            "  {}: {} trials, {:.1} min of trial time, {:.1} min at --parallel {}{}",
            part.label(),
            plan.trials()?.len(),
            seconds / 60.0,
            wall / 60.0,
            plan.parallel,
            if missing > 0 {
                format!(" ({missing} trials untimed, left out{why})")
            } else {
                String::new()
            }
        );
        if missing > 0 {
            unknown.push(part.label());
        }
    }
    let _ = writeln!(
        text,
        "  all: {:.1} h ({:.0} min){}",
        total / 3600.0,
        total / 60.0,
        if unknown.is_empty() {
            String::new()
        } else {
            format!(", more for {}", unknown.join(", "))
        }
    );
    Ok(text)
}
