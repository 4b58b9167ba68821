//! Committing a reproduction.
//!
//! `--export DIR --out COPY` copies what the report is made from, and what a resume needs,
//! without checkpoints, replay, policies or logs:
//!
//! - `reproduce.toml`, `report.md`, `estimate.toml` (where made), and per setting `setting.toml` and `figures/*.svg` (the
//!   figures are kept as drawn: they are redrawn only where the policies are there);
//! - per sweep `sweep.toml`, `trials.csv`, `results.csv` and `table.md`;
//! - per finished trial its recorded `config.toml`, `scorecard.json`, `episodes.csv` (the
//!   final evaluation's episodes, where its build wrote them), the evaluations
//!   `scorecards/*.json` (the learning curve) and `metrics.csv`;
//! - per trial not finished only its `trial.toml`, so a resume starts it afresh: a trial that
//!   was running when the copy was made loses what it had trained, no more;
//! - a PlaNet model's `model.safetensors` (and its counters) while any decision-time
//!   evaluation of it is not finished, so the resume can plan with it;
//! - the same of every sweep of the experiments (`why/EXPERIMENT/ARM/`).

use std::path::Path;

use anyhow::{bail, Context as _};

use super::{sweep_of, ReproduceSpec};
use crate::sweep::ledger::{Ledger, State};
use crate::sweep::spec::{SweepSpec, Trial, TrialKind};

/// The files of a finished trial's run folder that are kept (its `trial.toml` only starts a
/// trial, and its `config.toml` records what ran).
const TRIAL_FILES: [&str; 5] = [
    "config.toml",
    "scorecard.json",
    "episodes.csv",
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
    copier.file(super::estimate::FILE)?;
    for setting in &spec.settings {
        copier.file(&format!("{}/setting.toml", setting.name()))?;
        let figures = format!("{}/figures", setting.name());
        copier.folder(&figures, "svg")?;
    }
    for part in spec.parts(dir) {
        let rel = format!("{}/{}", part.setting.name(), part.half.dir_name());
        copier.sweep(&rel, &sweep_of(dir, part)?)?;
    }
    for (experiment, arm) in super::why::planned(dir) {
        let sub = arm.dir(dir, experiment);
        copier.sweep(
            &arm.label(experiment),
            &SweepSpec::read(&sub.join("sweep.toml"))?,
        )?;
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
    /// A sweep's files at `rel`: its own, and each trial's as [`export`] says.
    fn sweep(&mut self, rel: &str, sweep: &SweepSpec) -> anyhow::Result<()> {
        for file in ["sweep.toml", "trials.csv", "results.csv", "table.md"] {
            self.file(&format!("{rel}/{file}"))?;
        }
        let ledger = Ledger::open(&self.from.join(rel))?;
        let trials = sweep.trials()?;
        let done = |id: &str| ledger.get(id).is_some_and(|r| r.state == State::Done);
        for trial in &trials {
            let run = format!("{rel}/runs/{}", trial.id);
            if !done(&trial.id) {
                self.file(&format!("{run}/trial.toml"))?;
                continue;
            }
            for file in TRIAL_FILES {
                self.file(&format!("{run}/{file}"))?;
            }
            self.folder(&format!("{run}/scorecards"), "json")?;
            if serves_pending(trial, &trials, &done) {
                self.file(&format!("{run}/model.safetensors"))?;
            }
        }
        Ok(())
    }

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
