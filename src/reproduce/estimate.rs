//! The wall-time estimate of a plan, made before it runs, from the per-trial times of earlier
//! runs of the same configs.
//!
//! `--plan --times-from SRC ...` makes it with the plan, `--estimate DIR --times-from SRC ...`
//! for a plan already written. Each SRC is a reproduction (each of its parts a source) or a
//! sweep. It is kept in the plan's folder as `estimate.toml`, so the report shows it beside
//! the time each part took, and a copy's report rebuilds it byte for byte.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use armprior_common::Config;
use serde::{Deserialize, Serialize};

use super::{sweep_of, Half, Part, ReproduceSpec};
use crate::sweep::ledger::{seconds_between, Ledger, State};
use crate::sweep::spec::{SweepSpec, TrialKind};

/// The estimate's file in a reproduction's folder.
pub const FILE: &str = "estimate.toml";

/// A plan's estimate: per part, the trial time it expects and whose times it scaled.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Estimate {
    /// When it was made (RFC 3339).
    pub made: String,
    /// The machine it was made on, the one the plan is to run on.
    pub machine: String,
    /// The sources, as given to `--times-from`, each with what it is.
    pub sources: Vec<String>,
    /// The plan's trials done when it was made (0: made before the run).
    pub trials_done: usize,
    pub parts: Vec<PartEstimate>,
}

/// One part's estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartEstimate {
    /// The part, as the report labels it (`paper/model-free`).
    pub part: String,
    pub trials: usize,
    /// Trials no source timed, left out of the sums.
    pub untimed: usize,
    /// The timed trials' time, summed (s).
    pub trial_seconds: f64,
    /// That time packed perfectly onto the part's `--parallel` slots (s).
    pub wall_seconds: f64,
    /// `--parallel` of the part.
    pub parallel: usize,
    /// Whose times it scaled (a source and its part), or why none carried over.
    pub from: String,
}

impl Estimate {
    pub fn read(dir: &Path) -> anyhow::Result<Option<Self>> {
        let path = dir.join(FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let estimate = toml::from_str(&text)
            .with_context(|| format!("{} is not a reproduction's estimate", path.display()))?;
        Ok(Some(estimate))
    }

    /// Writes `DIR/estimate.toml`; a plan keeps the first estimate made of it.
    pub fn write_new(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let path = dir.join(FILE);
        if path.exists() {
            bail!(
                "{} already holds the estimate made {} (the report shows it); remove the file \
                 to make another",
                dir.display(),
                Self::read(dir)?.map_or_else(String::new, |e| format!("on {}", e.made))
            );
        }
        std::fs::write(&path, toml::to_string_pretty(self)?)
            .with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }

    /// The whole plan's estimated wall time (s), the timed trials only.
    pub fn wall_seconds(&self) -> f64 {
        self.parts.iter().map(|p| p.wall_seconds).sum()
    }

    /// What `--plan` and `--estimate` print.
    pub fn text(&self) -> String {
        let mut text = format!(
            "estimate from the trial times of {}; this machine: {}:\n",
            self.sources.join(", "),
            self.machine
        );
        let mut untimed = Vec::new();
        for p in &self.parts {
            let _ = writeln!(
                text,
                "  {}: {} trials, {:.1} min of trial time, {:.1} min at --parallel {}{}",
                p.part,
                p.trials,
                p.trial_seconds / 60.0,
                p.wall_seconds / 60.0,
                p.parallel,
                if p.untimed > 0 {
                    format!(" ({} trials untimed, left out: {})", p.untimed, p.from)
                } else {
                    String::new()
                }
            );
            if p.untimed > 0 {
                untimed.push(p.part.as_str());
            }
        }
        let total = self.wall_seconds();
        let _ = writeln!(
            text,
            "  all: {:.1} h ({:.0} min){}",
            total / 3600.0,
            total / 60.0,
            if untimed.is_empty() {
                String::new()
            } else {
                format!(", more for {}", untimed.join(", "))
            }
        );
        text
    }

    /// The report's section: the estimate beside nothing else, so it reads the same whatever
    /// has run since.
    pub fn markdown(&self) -> String {
        let mut md = format!(
            "\n### The estimate made before the run\n\n\
             Made {} on {}, when {} of the plan's trials were done, from the per-trial times of \
             earlier runs of the same configs (`--times-from`: {}), scaled to these budgets and \
             grids, each part's trials packed perfectly onto its `--parallel` slots. Trials no \
             earlier run timed are left out of the sums.\n\n\
             | part | trials | untimed | estimated trial time (min) | estimated span (min) | \
             from |\n|---|---:|---:|---:|---:|---|\n",
            self.made,
            self.machine,
            self.trials_done,
            self.sources.join(", ")
        );
        for p in &self.parts {
            let _ = writeln!(
                md,
                "| `{}` | {} | {} | {:.1} | {:.1} | {} |",
                p.part,
                p.trials,
                p.untimed,
                p.trial_seconds / 60.0,
                p.wall_seconds / 60.0,
                p.from
            );
        }
        let trials: usize = self.parts.iter().map(|p| p.trials).sum();
        let untimed: usize = self.parts.iter().map(|p| p.untimed).sum();
        let trial_seconds: f64 = self.parts.iter().map(|p| p.trial_seconds).sum();
        let _ = writeln!(
            md,
            "| all | {trials} | {untimed} | {:.1} | {:.1} | |",
            trial_seconds / 60.0,
            self.wall_seconds() / 60.0
        );
        md
    }
}

/// Refuses a `--times-from` that is neither a reproduction nor a sweep, before a plan is
/// written.
pub fn check_sources(from: &[PathBuf]) -> anyhow::Result<()> {
    sources(from).map(drop)
}

/// A sweep whose trials' times an estimate may scale.
struct Source {
    /// Its folder (a reproduction's part, or a sweep).
    dir: PathBuf,
    sweep: SweepSpec,
    /// How the estimate names it.
    name: String,
}

/// The sweeps of `--times-from`: each of a reproduction's parts, or a sweep itself.
fn sources(paths: &[PathBuf]) -> anyhow::Result<(Vec<Source>, Vec<String>)> {
    let (mut out, mut names) = (Vec::new(), Vec::new());
    for from in paths {
        if from.join("reproduce.toml").is_file() {
            let spec = ReproduceSpec::read(from).context("--times-from")?;
            names.push(format!("{} (made on {})", from.display(), spec.machine));
            for part in spec.parts(from) {
                out.push(Source {
                    dir: part.dir(from),
                    sweep: sweep_of(from, part)?,
                    name: format!("{} {}", from.display(), part.label()),
                });
            }
        } else if from.join("sweep.toml").is_file() {
            let sweep = SweepSpec::read(&from.join("sweep.toml")).context("--times-from")?;
            names.push(format!("{} (a sweep)", from.display()));
            out.push(Source {
                dir: from.clone(),
                sweep,
                name: from.display().to_string(),
            });
        } else {
            bail!(
                "--times-from {}: neither a reproduction (reproduce.toml) nor a sweep \
                 (sweep.toml)",
                from.display()
            );
        }
    }
    Ok((out, names))
}

/// What the trials of a kind cost in a source: seconds per environment step (a training
/// trial) or per grid target (a decision-time evaluation), one value per trial done.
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
    c.planet.train.threads = 1;
    c
}

fn mean(values: &[f64]) -> Option<f64> {
    (!values.is_empty()).then(|| values.iter().sum::<f64>() / values.len() as f64)
}

/// The first source's mean rate of a kind among those that ran `plan`'s config, and its name.
fn rate_of<'a>(
    sources: &'a [Source],
    rates: &[Rates],
    plan: &Config,
    kind: impl Fn(&Rates) -> &[f64],
) -> Option<(f64, &'a str)> {
    sources
        .iter()
        .zip(rates)
        .filter(|(s, _)| comparable(&s.sweep.base) == comparable(plan))
        .find_map(|(s, r)| mean(kind(r)).map(|m| (m, s.name.as_str())))
}

/// The estimate of the plan in `dir` from the trial times of `from`, part by part: each
/// training trial at a source's seconds per step times its steps, each evaluation at a
/// source's seconds per target times its targets. A part's times carry over only from a
/// source that ran the same config but for its budget, grid, seed, costs and threads (a quick
/// run's tiny networks say nothing of a full one's).
pub fn estimate(dir: &Path, spec: &ReproduceSpec, from: &[PathBuf]) -> anyhow::Result<Estimate> {
    let (sources, names) = sources(from)?;
    let rates = sources
        .iter()
        .map(|s| rates(&s.dir, &s.sweep))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut parts = Vec::new();
    let mut trials_done = 0;
    for part in spec.parts(dir) {
        let plan = sweep_of(dir, part)?;
        trials_done += Ledger::open(&part.dir(dir))?.count(State::Done);
        parts.push(part_estimate(part, &plan, &sources, &rates)?);
    }
    Ok(Estimate {
        made: crate::sweep::ledger::now(),
        machine: super::machine(),
        sources: names,
        trials_done,
        parts,
    })
}

fn part_estimate(
    part: Part,
    plan: &SweepSpec,
    sources: &[Source],
    rates: &[Rates],
) -> anyhow::Result<PartEstimate> {
    let train = rate_of(sources, rates, &plan.base, |r| r.train.as_slice());
    let evaluate = rate_of(sources, rates, &plan.base, |r| r.evaluate.as_slice());
    let (mut seconds, mut untimed) = (0.0, 0);
    let trials = plan.trials()?;
    for trial in &trials {
        let cost = match &trial.kind {
            // The paper's planner adopts its models: nothing to train.
            TrialKind::Train if part.half == Half::PaperPlanner => Some(0.0),
            TrialKind::Train => train.map(|(r, _)| r * trial.config.train.steps as f64),
            TrialKind::Evaluate { .. } => evaluate.map(|(r, _)| r * targets(&trial.config) as f64),
        };
        match cost {
            Some(s) => seconds += s,
            None => untimed += 1,
        }
    }
    let mut used: Vec<&str> = [train, evaluate]
        .into_iter()
        .flatten()
        .map(|(_, name)| name)
        .collect();
    used.dedup();
    let from = if used.is_empty() {
        "no earlier run of its config".to_owned()
    } else {
        used.join(", ")
    };
    Ok(PartEstimate {
        part: part.label(),
        trials: trials.len(),
        untimed,
        trial_seconds: seconds,
        wall_seconds: seconds / plan.parallel.max(1) as f64,
        parallel: plan.parallel,
        from,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(name: &str, trials: usize, untimed: usize, seconds: f64) -> PartEstimate {
        PartEstimate {
            part: name.into(),
            trials,
            untimed,
            trial_seconds: seconds,
            wall_seconds: seconds / 2.0,
            parallel: 2,
            from: if untimed > 0 {
                "no earlier run of its config".into()
            } else {
                "docs/results/s".into()
            },
        }
    }

    fn estimate() -> Estimate {
        Estimate {
            made: "2026-12-22T10:00:00Z".into(),
            machine: "AMD EPYC, 2 cores".into(),
            sources: vec!["docs/results/s (a sweep)".into()],
            trials_done: 0,
            parts: vec![
                part("paper/model-free", 60, 0, 60.0 * 505.0),
                part("paper/model-based", 65, 65, 0.0),
            ],
        }
    }

    #[test]
    fn an_estimate_adds_its_parts_spans_and_names_the_untimed() {
        let e = estimate();
        // 60 trials of 505 s on 2 slots: 15150 s, 4.2 h; the untimed part adds nothing.
        assert_eq!(e.wall_seconds(), 15150.0);
        let text = e.text();
        assert!(
            text.contains("  paper/model-free: 60 trials, 505.0 min of trial time, 252.5 min at --parallel 2\n"),
            "{text}"
        );
        assert!(
            text.contains("paper/model-based: 65 trials, 0.0 min of trial time, 0.0 min at --parallel 2 (65 trials untimed, left out: no earlier run of its config)"),
            "{text}"
        );
        assert!(
            text.contains("  all: 4.2 h (252 min), more for paper/model-based\n"),
            "{text}"
        );
        let md = e.markdown();
        assert!(
            md.contains("| `paper/model-free` | 60 | 0 | 505.0 | 252.5 | docs/results/s |\n"),
            "{md}"
        );
        assert!(
            md.contains("| all | 125 | 65 | 505.0 | 252.5 | |\n"),
            "{md}"
        );
    }

    #[test]
    fn a_plan_keeps_its_first_estimate() {
        let tmp = tempfile::tempdir().unwrap();
        let e = estimate();
        e.write_new(tmp.path()).unwrap();
        assert_eq!(Estimate::read(tmp.path()).unwrap(), Some(e.clone()));
        let err = e.write_new(tmp.path()).unwrap_err().to_string();
        assert!(
            err.contains("already holds the estimate made on 2026-12-22T10:00:00Z"),
            "{err}"
        );
        assert_eq!(Estimate::read(&tmp.path().join("none")).unwrap(), None);
    }
}
