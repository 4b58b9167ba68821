//! The check every command that writes a run folder makes before it writes anything: a folder
//! that holds a run (a checkpoint, a trained policy or model, a final scorecard) is continued
//! only with `--resume` and replaced only with `--overwrite`, so a typo in `--out` cannot
//! lose a finished run.
//!
//! What may still write into a folder that holds a run, and why it is safe: `--resume` and
//! `--auto-resume` continue the run the checkpoint holds; a sweep's trial that failed before
//! its first checkpoint starts over in a folder that holds none of these (only its
//! `trial.toml` and a partial curve); and an evaluator writes beside its learner only when
//! the folder's `config.toml` is the config that learner serves (the compose evaluator
//! shares the learner's folder).

use std::path::Path;

use anyhow::{bail, Context as _};
use armprior_common::Config;

/// The config the run in `dir` was saved with (read with the meaning it had when saved, see
/// `Config::read_saved`), its budget set to `steps` where given: what `--resume` continues,
/// for `train` and the learner roles alike.
#[cfg(feature = "torch")]
pub fn resumed_config(
    dir: &Path,
    steps: Option<u64>,
) -> anyhow::Result<armprior_common::Validated<Config>> {
    let mut config = Config::read_saved(&dir.join("config.toml"))
        .with_context(|| format!("{} is not a run folder to resume", dir.display()))?;
    if let Some(steps) = steps {
        config.train.steps = steps;
    }
    Ok(config.validated()?)
}

/// What makes a folder a run's, each with the words an error names it by.
const RUN_PARTS: [(&str, &str); 5] = [
    ("checkpoint/counters.json", "a checkpoint (checkpoint/)"),
    ("checkpoint.old", "a checkpoint (checkpoint.old/)"),
    ("policy.json", "a trained policy (policy.json)"),
    ("model.safetensors", "a trained model (model.safetensors)"),
    ("scorecard.json", "a final scorecard (scorecard.json)"),
];

/// The files and folders a run writes, removed by `--overwrite` so nothing of the old run
/// (its curve, its scorecards) mixes with the new one. `config.toml` is rewritten, and a
/// sweep's `trial.toml` is the sweep's, so both stay.
const RUN_OUTPUTS: [&str; 16] = [
    "checkpoint",
    "checkpoint.old",
    "checkpoint.tmp",
    "policy.json",
    "model.safetensors",
    "model.tmp.safetensors",
    "scorecard.json",
    "scorecard.md",
    "scorecards",
    "metrics.csv",
    "learning_curve.svg",
    "tb",
    "trajectories",
    "trajectories.svg",
    "speed_profiles.svg",
    "episodes.csv",
];

/// What `dir` holds of a run, in words (empty: not a run's folder, or no folder yet).
pub fn run_parts(dir: &Path) -> Vec<&'static str> {
    RUN_PARTS
        .iter()
        .filter(|(path, _)| dir.join(path).exists())
        .map(|(_, words)| *words)
        .collect()
}

/// How a command means to use its output folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Claim {
    /// A new run: the folder must not hold one.
    Fresh,
    /// Continue the run the folder holds (`--resume`, `--auto-resume` with a checkpoint).
    /// Only the commands that train take it, and they need libtorch.
    #[cfg_attr(not(feature = "torch"), allow(dead_code))]
    Resume,
    /// Replace whatever run the folder holds (`--overwrite`): its outputs are removed first.
    Overwrite,
}

impl Claim {
    /// The claim of a command's `--resume` (or a resumable checkpoint under
    /// `--auto-resume`) and `--overwrite`: resuming wins, since it writes over nothing.
    pub fn from_flags(resume: bool, overwrite: bool) -> Self {
        match (resume, overwrite) {
            (true, _) => Self::Resume,
            (false, true) => Self::Overwrite,
            (false, false) => Self::Fresh,
        }
    }
}

/// Checks `dir` for `claim` before anything is written into it; with [`Claim::Overwrite`],
/// removes the old run's outputs. `flag` names the option that chose the folder (`--out`).
pub fn claim(dir: &Path, claim: Claim, flag: &str) -> anyhow::Result<()> {
    match claim {
        Claim::Resume => Ok(()),
        Claim::Fresh => {
            let parts = run_parts(dir);
            if parts.is_empty() {
                return Ok(());
            }
            bail!(
                "{flag} {} already holds a run ({}): pass --resume to continue it, --overwrite \
                 to replace it (its checkpoint, curve and scorecards are deleted), or choose \
                 another {flag}",
                dir.display(),
                parts.join(", ")
            )
        }
        Claim::Overwrite => {
            for name in RUN_OUTPUTS {
                let path = dir.join(name);
                let Ok(meta) = std::fs::symlink_metadata(&path) else {
                    continue;
                };
                let removed = if meta.is_dir() {
                    std::fs::remove_dir_all(&path)
                } else {
                    std::fs::remove_file(&path)
                };
                removed.with_context(|| format!("--overwrite: removing {}", path.display()))?;
            }
            Ok(())
        }
    }
}

/// An evaluator's `--out`: a folder that holds a run takes its scorecards only when it is the
/// folder of the run being scored, i.e. its `config.toml` is the config the run's learner
/// serves (the learner writes one and serves the other); else as [`claim`].
pub fn claim_for_scores(
    dir: &Path,
    config: &Config,
    overwrite: bool,
    flag: &str,
) -> anyhow::Result<()> {
    if overwrite {
        return claim(dir, Claim::Overwrite, flag);
    }
    // Both sides through the same parse and print, so the comparison does not hang on how
    // a number was written.
    let same_run = std::fs::read_to_string(dir.join("config.toml"))
        .ok()
        .and_then(|text| Config::parse_saved(&text).ok())
        .is_some_and(|theirs| theirs.to_toml() == config.to_toml());
    if same_run || run_parts(dir).is_empty() {
        return Ok(());
    }
    bail!(
        "{flag} {} holds another run ({}; its config.toml is not this run's config): choose \
         another {flag}, or pass --overwrite to replace it",
        dir.display(),
        run_parts(dir).join(", ")
    )
}

/// `armprior eval --out`: never a trained run's folder (the evaluation's `config.toml` and
/// scorecard would replace the run's, and `--resume` would then read the wrong config); an
/// earlier evaluation's folder only with `--overwrite`, which removes that evaluation's
/// outputs.
pub fn claim_for_evaluation(dir: &Path, overwrite: bool, flag: &str) -> anyhow::Result<()> {
    let trained: Vec<&str> = run_parts(dir)
        .into_iter()
        .filter(|part| !part.contains("scorecard"))
        .collect();
    if !trained.is_empty() {
        bail!(
            "{flag} {} is a trained run's folder ({}): an evaluation would replace its \
             config.toml and final scorecard; choose another {flag}",
            dir.display(),
            trained.join(", ")
        );
    }
    claim(dir, Claim::from_flags(false, overwrite), flag)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_folder_holding_a_run_is_refused_unless_resumed_or_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        // An empty folder, or one with only a sweep's trial.toml and a partial curve (a trial
        // that failed before its first checkpoint), is free.
        std::fs::write(run.join("trial.toml"), "").unwrap();
        std::fs::write(run.join("metrics.csv"), "env_steps\n1000\n").unwrap();
        claim(run, Claim::Fresh, "--out").unwrap();
        std::fs::write(run.join("policy.json"), "{}").unwrap();
        std::fs::write(run.join("scorecard.json"), "{}").unwrap();
        let err = claim(run, Claim::Fresh, "--out").unwrap_err().to_string();
        assert!(
            err.contains("policy.json")
                && err.contains("scorecard.json")
                && err.contains("--resume"),
            "{err}"
        );
        // Nothing was removed by the refusal; resuming touches nothing either.
        claim(run, Claim::Resume, "--out").unwrap();
        assert!(run.join("policy.json").is_file() && run.join("metrics.csv").is_file());
        // Overwriting removes the old run's outputs and keeps the sweep's trial.toml.
        std::fs::create_dir_all(run.join("scorecards")).unwrap();
        std::fs::write(run.join("scorecards/5.json"), "{}").unwrap();
        claim(run, Claim::Overwrite, "--out").unwrap();
        assert!(run_parts(run).is_empty());
        assert!(!run.join("scorecards").exists() && !run.join("metrics.csv").exists());
        assert!(run.join("trial.toml").is_file());
    }

    #[test]
    fn an_evaluator_writes_beside_its_own_learner_but_not_into_another_run() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        let config = Config::default();
        std::fs::create_dir_all(run.join("checkpoint")).unwrap();
        std::fs::write(run.join("checkpoint/counters.json"), "{}").unwrap();
        // The learner's folder: its config.toml is the served config.
        std::fs::write(run.join("config.toml"), config.to_toml()).unwrap();
        claim_for_scores(run, &config, false, "--out").unwrap();
        // Another run's folder.
        let mut other = Config::default();
        other.train.seed = 7;
        let err = claim_for_scores(run, &other, false, "--out")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("another run") && err.contains("checkpoint"),
            "{err}"
        );
    }

    #[test]
    fn an_evaluation_never_writes_into_a_trained_run_even_with_overwrite() {
        let dir = tempfile::tempdir().unwrap();
        let run = dir.path();
        std::fs::write(run.join("scorecard.json"), "{}").unwrap();
        // An earlier evaluation: refused, then replaced when asked.
        assert!(claim_for_evaluation(run, false, "--out").is_err());
        claim_for_evaluation(run, true, "--out").unwrap();
        assert!(!run.join("scorecard.json").exists());
        // A trained run: refused either way, and its policy kept.
        std::fs::write(run.join("policy.json"), "{}").unwrap();
        for overwrite in [false, true] {
            let err = claim_for_evaluation(run, overwrite, "--out")
                .unwrap_err()
                .to_string();
            assert!(err.contains("trained run"), "{err}");
        }
        assert!(run.join("policy.json").is_file());
    }
}
