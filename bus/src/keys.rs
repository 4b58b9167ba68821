//! The key expressions of one run, defined once; every role builds its keys here.

use armprior_common::config::Algo;

use crate::{Error, Result};

/// The key expressions of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    run: String,
}

impl Keys {
    /// Keys for run `run`: letters, digits, `-`, `_` and `.` only, so it is one key chunk.
    pub fn new(run: &str) -> Result<Self> {
        chunk("run name", run)?;
        Ok(Self {
            run: run.to_owned(),
        })
    }

    pub fn run(&self) -> &str {
        &self.run
    }

    /// Everything of this run: `armprior/<run>/**`.
    pub fn all(&self) -> String {
        format!("armprior/{}/**", self.run)
    }

    pub fn transitions(&self, actor: &str) -> String {
        format!("armprior/{}/transitions/{actor}", self.run)
    }

    pub fn all_transitions(&self) -> String {
        format!("armprior/{}/transitions/*", self.run)
    }

    /// Where the learner of `algo` publishes: `weights/sac` (the policy) or `weights/planet`
    /// (the world model).
    pub fn weights(&self, algo: Algo) -> String {
        format!("armprior/{}/weights/{algo}", self.run)
    }

    /// Decision-time cost weights (JSON, a `CostWeights`) for every planning actor and
    /// evaluator of the run.
    pub fn planner_costs(&self) -> String {
        format!("armprior/{}/planner/costs", self.run)
    }

    pub fn progress(&self) -> String {
        format!("armprior/{}/learner/progress", self.run)
    }

    /// The learner's latest published versions ([`crate::published::PublishedVersions`]):
    /// what scorecards are checked against.
    pub fn published(&self) -> String {
        format!("armprior/{}/learner/published", self.run)
    }

    /// Everything the learner role puts under `learner/` (progress, published versions).
    pub fn all_learner(&self) -> String {
        format!("armprior/{}/learner/*", self.run)
    }

    /// Both algorithms' weights keys, `armprior/<run>/weights/*`.
    pub fn all_weights(&self) -> String {
        format!("armprior/{}/weights/*", self.run)
    }

    /// Where zenoh-ext keeps the weights' late-joiner cache and publisher detection: a
    /// verbatim chunk (`@adv`) that `**` does not match, so an ACL names it apart.
    pub fn weights_cache(&self) -> String {
        format!("armprior/{}/weights/*/@adv/**", self.run)
    }

    pub fn metrics(&self, role: &str, id: &str) -> String {
        format!("armprior/{}/metrics/{role}/{id}", self.run)
    }

    pub fn all_metrics(&self) -> String {
        format!("armprior/{}/metrics/**", self.run)
    }

    pub fn scorecard(&self, policy_version: u64) -> String {
        format!("armprior/{}/scorecards/{policy_version}", self.run)
    }

    pub fn all_scorecards(&self) -> String {
        format!("armprior/{}/scorecards/*", self.run)
    }

    /// The learner's resolved config (TOML), answered by a queryable: actors and evaluators
    /// take it from there, so every role of a run uses the same numbers.
    pub fn config(&self) -> String {
        format!("armprior/{}/config", self.run)
    }

    pub fn alive(&self, role: &str, id: &str) -> String {
        format!("armprior/{}/alive/{role}/{id}", self.run)
    }

    pub fn all_alive(&self) -> String {
        format!("armprior/{}/alive/**", self.run)
    }
}

/// Every run's scorecards, `armprior/*/scorecards/*`: what a sweep collects from its trials.
pub const EVERY_RUNS_SCORECARDS: &str = "armprior/*/scorecards/*";
/// Every run's published versions: what a sweep checks its trials' scorecards against.
pub const EVERY_RUNS_PUBLISHED: &str = "armprior/*/learner/published";

impl Keys {
    /// The keys of every run (`armprior/*/...`): patterns for an access-control list that is
    /// not scoped to runs, never keys to put on.
    pub fn every_run() -> Self {
        Self { run: "*".into() }
    }
}

/// The live table of sweep `name`, `armprior-sweep/<name>/table`: apart from the runs'
/// `armprior/<run>/**`, so no run name can collide with it.
pub fn sweep_table(name: &str) -> Result<String> {
    chunk("sweep name", name)?;
    Ok(format!("armprior-sweep/{name}/table"))
}

/// A short hash that names what is too long for one key chunk (a long cost mix in a run or
/// trial name): FNV-1a, stable across builds and platforms (std's hasher is not).
pub fn name_hash(s: &str) -> u32 {
    s.bytes().fold(0x811c_9dc5u32, |h, b| {
        (h ^ u32::from(b)).wrapping_mul(0x0100_0193)
    })
}

/// Checks that `s` can stand as one key chunk (run names, actor ids) and as one folder name:
/// a run's name is also its folder's (`runs/<run>`), so `.` and `..`, which are key chunks
/// but name the folder itself or the one above, are refused with every name holding `/`.
pub fn chunk(what: &str, s: &str) -> Result<()> {
    let ok = !s.is_empty()
        && s.len() <= 64
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if !ok {
        return Err(Error::Invalid(format!(
            "{what} {s:?}: use 1 to 64 letters, digits, '-', '_' or '.'"
        )));
    }
    if s.chars().all(|c| c == '.') {
        return Err(Error::Invalid(format!(
            "{what} {s:?}: a name of dots alone names a folder of the path, not a run; \
             give it a letter or digit"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_refuse_names_that_are_not_one_chunk() {
        assert!(Keys::new("exp-1.a_b").is_ok());
        // Dots beside a letter stay a plain folder name.
        assert!(Keys::new(".hidden").is_ok() && Keys::new("a..b").is_ok());
        for bad in [
            "",
            "a/b",
            "a*",
            "x y",
            &"r".repeat(65),
            ".",
            "..",
            "...",
            "../x",
        ] {
            assert!(Keys::new(bad).is_err(), "{bad:?}");
        }
        let keys = Keys::new("r1").unwrap();
        assert_eq!(keys.transitions("a3"), "armprior/r1/transitions/a3");
        assert_eq!(sweep_table("s1").unwrap(), "armprior-sweep/s1/table");
        assert!(sweep_table("a/b").is_err());
        assert_eq!(keys.scorecard(250), "armprior/r1/scorecards/250");
        assert_eq!(keys.weights(Algo::Planet), "armprior/r1/weights/planet");
    }
}
