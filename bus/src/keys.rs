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

/// How a role writes on a key expression, beyond reading (which every role may do on its
/// run's keys): what the router's access-control list grants it (`secure::acl`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Write {
    /// Put samples.
    Put,
    /// Put samples and delete them (the learner's weights cache and its own keys).
    PutAndDelete,
    /// Declare a queryable and reply to queries.
    Answer,
    /// Declare a liveliness token.
    Alive,
}

impl Keys {
    /// Every key expression `role` writes under this run's keys, and how: the one list of
    /// who may write what, which the router's ACL is made from and which each role's keys
    /// fall under (the tests hold both to it). `watch` only reads; a role not listed writes
    /// nothing.
    pub fn writes(&self, role: &str) -> Vec<(Write, Vec<String>)> {
        match role {
            // The learner role of either algorithm (`planner` is PlaNet's model trainer):
            // it alone puts weights, acknowledgements and published versions, and answers
            // for the config. zenoh-ext's late-joiner cache of the weights lives under the
            // verbatim `@adv` chunk, which `**` does not match, so it is named in each.
            "learner" | "planner" => vec![
                (
                    Write::PutAndDelete,
                    vec![
                        self.all_weights(),
                        self.weights_cache(),
                        self.all_learner(),
                        self.metrics("learner", "**"),
                    ],
                ),
                (Write::Answer, vec![self.config(), self.weights_cache()]),
                (
                    Write::Alive,
                    vec![self.alive("learner", "**"), self.weights_cache()],
                ),
            ],
            "actor" => vec![
                (
                    Write::Put,
                    vec![self.transitions("**"), self.metrics("actor", "**")],
                ),
                (Write::Alive, vec![self.alive("actor", "**")]),
            ],
            "evaluator" => vec![
                (
                    Write::Put,
                    vec![self.all_scorecards(), self.metrics("evaluator", "**")],
                ),
                (Write::Alive, vec![self.alive("evaluator", "**")]),
            ],
            // An operator sets the decision-time costs and nothing else.
            "operator" => vec![(Write::Put, vec![self.planner_costs()])],
            _ => Vec::new(),
        }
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
/// trial name): 32-bit FNV-1a (`armprior_common::hash`), stable across builds and platforms.
pub fn name_hash(s: &str) -> u32 {
    armprior_common::hash::fnv1a_32(s.as_bytes())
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

    /// A long trial's id ends in this hash of its full name, so it must keep its bits: 32-bit
    /// FNV-1a of the string, worked out in Python from the reference's definition.
    #[test]
    fn name_hash_keeps_the_bits_of_the_ids_already_written() {
        assert_eq!(name_hash("energy=0.1,duration=0.1"), 0x3067_126b);
    }

    /// The keys each role's code writes, one of each kind, as the roles build them
    /// (`learner/src/role.rs`, `actor/src/lib.rs`, `evaluator/src/worker.rs`, `bus::session`
    /// for the config, and an operator's `z_put` of the costs).
    fn written_by(keys: &Keys, role: &str) -> Vec<(Write, String)> {
        let session = "0123456789abcdef0123456789abcdef";
        let actor = format!("a0.{session}");
        match role {
            "learner" | "planner" => vec![
                (Write::Put, keys.weights(Algo::Sac)),
                (Write::Put, keys.weights(Algo::Planet)),
                (Write::Put, keys.progress()),
                (Write::Put, keys.published()),
                (Write::Put, keys.metrics("learner", "l0")),
                (Write::Answer, keys.config()),
                (Write::Alive, keys.alive("learner", session)),
            ],
            "actor" => vec![
                (Write::Put, keys.transitions(&actor)),
                (Write::Put, keys.metrics("actor", &actor)),
                (Write::Alive, keys.alive("actor", &actor)),
            ],
            "evaluator" => vec![
                (Write::Put, keys.scorecard(250)),
                (Write::Put, keys.metrics("evaluator", "e0")),
                (Write::Alive, keys.alive("evaluator", "e0")),
            ],
            "operator" => vec![(Write::Put, keys.planner_costs())],
            _ => Vec::new(),
        }
    }

    /// Whether [`Keys::writes`] lets `role` write `key` the way `how` says.
    fn allowed(keys: &Keys, role: &str, how: Write, key: &str) -> bool {
        use zenoh::key_expr::keyexpr;
        let key = keyexpr::new(key).unwrap();
        keys.writes(role).iter().any(|(grant, exprs)| {
            let covers = *grant == how || (*grant == Write::PutAndDelete && how == Write::Put);
            covers
                && exprs
                    .iter()
                    .any(|e| keyexpr::new(e.as_str()).unwrap().includes(key))
        })
    }

    #[test]
    fn every_key_a_role_writes_is_granted_to_it_and_to_no_role_whose_job_it_is_not() {
        for keys in [Keys::new("r1").unwrap(), Keys::every_run()] {
            for role in crate::secure::ROLES {
                for (how, key) in written_by(&keys, role) {
                    assert!(
                        allowed(&keys, role, how, &key),
                        "{role} may not {how:?} {key}"
                    );
                    for other in crate::secure::ROLES {
                        let its_own = written_by(&keys, other)
                            .iter()
                            .any(|(w, k)| *w == how && *k == key);
                        if !its_own {
                            assert!(
                                !allowed(&keys, other, how, &key),
                                "{other} may {how:?} {key}, {role}'s job"
                            );
                        }
                    }
                }
            }
        }
        // A run's grants reach no other run's keys.
        let r1 = Keys::new("r1").unwrap();
        let r2 = Keys::new("r2").unwrap();
        assert!(!allowed(&r1, "actor", Write::Put, &r2.transitions("a0")));
        assert!(!allowed(&r1, "learner", Write::Put, &r2.weights(Algo::Sac)));
    }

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
