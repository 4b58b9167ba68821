//! What a sweep is: its axes (costs, weights, seeds), the base config every trial starts from,
//! and the trials they make, each with a stable id. Resolved and validated once, before anything
//! runs, and written to `DIR/sweep.toml` so a resumed sweep runs exactly the same trials.

use std::fmt;

use anyhow::{bail, Context as _};
use armprior_common::config::saved;
use armprior_common::costs::{COST_NAMES, MAX_COST_WEIGHT};
use armprior_common::{Algo, Config, CostWeights};
use serde::{Deserialize, Serialize};

/// Where the trials run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Child processes of this binary on this machine.
    #[default]
    Local,
    /// A Docker stack: one replicated-job service per trial.
    Swarm,
    /// Slurm job arrays, submitted with the `sbatch` on PATH; the sweep only watches.
    Slurm,
}

impl fmt::Display for Backend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Local => "local",
            Self::Swarm => "swarm",
            Self::Slurm => "slurm",
        })
    }
}

/// The resolved spec, as `DIR/sweep.toml` holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// The cost axis: `none` (the baseline), a cost name (crossed with `weights`), or a fixed
    /// mix such as `energy=0.1+smoothness=0.1`.
    pub costs: Vec<String>,
    /// The weights each named cost is tried at.
    pub weights: Vec<f64>,
    pub seeds: Vec<u64>,
    /// Trials running at once.
    pub parallel: usize,
    pub backend: Backend,
    /// How many times a failed trial is started again before it is left failed.
    pub retries: u32,
    /// The container image of the swarm backend's trials.
    #[serde(default = "default_image")]
    pub image: String,
    /// Weights tried on fewer seeds than `seeds`: a weight listed here runs only its own
    /// seeds (some of `seeds`), every other weight, the baseline and the mixes every seed. A
    /// reproduction runs its Table 1 weight on five seeds and the others on three this way.
    // Before `base`: an array of tables must come after the plain values in TOML.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub weight_seeds: Vec<WeightSeeds>,
    /// The slurm backend's sbatch options (partition, time limit, ...), empty for the others.
    #[serde(default, skip_serializing_if = "super::slurm::SlurmOptions::is_unset")]
    pub slurm: super::slurm::SlurmOptions,
    /// The config every trial starts from (algorithm, control mode and `train.steps`
    /// included); a trial sets only its costs and seed.
    pub base: Config,
}

/// One weight's own seeds ([`SweepSpec::weight_seeds`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightSeeds {
    pub weight: f64,
    pub seeds: Vec<u64>,
}

impl WeightSeeds {
    /// `W=S,...` from the command line, e.g. `0.5=0,1,2`.
    pub fn parse(s: &str) -> anyhow::Result<Self> {
        let Some((weight, seeds)) = s.split_once('=') else {
            bail!("--weight-seeds {s:?}: give a weight and its seeds, e.g. 0.5=0,1,2");
        };
        let weight = weight
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--weight-seeds {s:?}: {weight:?} is not a weight"))?;
        Ok(Self {
            weight,
            seeds: parse_list("weight-seeds", seeds)?,
        })
    }
}

pub(crate) fn default_image() -> String {
    "armprior:latest".into()
}

/// What a trial does.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialKind {
    /// `armprior train` with the trial's config.
    Train,
    /// PlaNet's decision-time costs: `armprior eval` of the model trained by trial `model`.
    Evaluate { model: String },
}

/// One trial: one cost (or mix, or none) at one weight and one seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Trial {
    pub id: String,
    pub kind: TrialKind,
    /// The cost axis item it came from: `none`, `energy`, or the mix.
    pub cost: String,
    /// The weight for a named cost; `None` for the baseline and mixes.
    pub weight: Option<f64>,
    pub seed: u64,
    /// Its config: the base with its costs and seed.
    pub config: Config,
}

impl SweepSpec {
    /// Checks every axis and every trial's config; the error names what to fix.
    pub fn validate(&self) -> anyhow::Result<()> {
        if self.costs.is_empty() {
            bail!("the cost axis is empty: give --costs, e.g. none,energy");
        }
        if self.seeds.is_empty() {
            bail!("the seed axis is empty: give --seeds, e.g. 1,2,3");
        }
        let named = self.costs.iter().any(|c| COST_NAMES.contains(&c.as_str()));
        if named && self.weights.is_empty() {
            bail!("the weight axis is empty: give --weights, e.g. 0.01,0.1,0.5");
        }
        for &w in &self.weights {
            if !(w.is_finite() && w > 0.0 && w <= MAX_COST_WEIGHT) {
                bail!(
                    "weight {w}: each weight must be > 0 and <= {MAX_COST_WEIGHT} \
                     (the baseline is the cost `none`)"
                );
            }
        }
        if self.parallel == 0 {
            bail!("--parallel 0: at least one trial must run at a time");
        }
        self.slurm.validate()?;
        duplicates("cost", &self.costs)?;
        duplicates("weight", &self.weights)?;
        duplicates("seed", &self.seeds)?;
        for ws in &self.weight_seeds {
            if !self.weights.contains(&ws.weight) {
                bail!(
                    "weight_seeds names the weight {}, which is not on the weight axis ({:?})",
                    ws.weight,
                    self.weights
                );
            }
            if ws.seeds.is_empty() {
                bail!("weight_seeds gives the weight {} no seeds", ws.weight);
            }
            duplicates(&format!("weight {}'s seed", ws.weight), &ws.seeds)?;
            if let Some(s) = ws.seeds.iter().find(|s| !self.seeds.contains(s)) {
                // A PlaNet sweep trains its models on `seeds`: an evaluation needs its model.
                bail!(
                    "weight_seeds gives the weight {} the seed {s}, which is not on the seed \
                     axis ({:?}): a weight's own seeds are some of the sweep's",
                    ws.weight,
                    self.seeds
                );
            }
        }
        let listed: Vec<f64> = self.weight_seeds.iter().map(|ws| ws.weight).collect();
        duplicates("weight_seeds weight", &listed)?;
        self.base
            .clone()
            .validated()
            .context("the base config does not validate")?;
        let trials = self.trials()?;
        let mut ids: Vec<&str> = trials.iter().map(|t| t.id.as_str()).collect();
        ids.sort_unstable();
        if let Some(w) = ids.windows(2).find(|w| w[0] == w[1]) {
            bail!("two trials would share the id {}", w[0]);
        }
        for trial in &trials {
            trial
                .config
                .clone()
                .validated()
                .with_context(|| format!("trial {}'s config does not validate", trial.id))?;
        }
        Ok(())
    }

    /// Every trial, seed by seed. For PlaNet, one model per seed (task reward only) comes
    /// first, and each cost is an evaluation of it at decision time.
    pub fn trials(&self) -> anyhow::Result<Vec<Trial>> {
        let algo = self.base.train.algo;
        let control = self.base.env.control;
        let mut trials = Vec::new();
        for &seed in &self.seeds {
            let mut base = self.base.clone();
            base.train.seed = seed;
            base.costs = CostWeights::default();
            let id = |label: &str| trial_id(&format!("{algo}-{control}-{label}-seed{seed}"));
            let model = (algo == Algo::Planet).then(|| id("model"));
            if let Some(model) = &model {
                trials.push(Trial {
                    id: model.clone(),
                    kind: TrialKind::Train,
                    cost: "model".into(),
                    weight: None,
                    seed,
                    config: base.clone(),
                });
            }
            for item in &self.costs {
                for (costs, weight) in expand(item, &self.weights)? {
                    if !self.runs_seed(weight, seed) {
                        continue;
                    }
                    let mut config = base.clone();
                    config.costs = costs;
                    trials.push(Trial {
                        id: id(&cost_label(&costs)),
                        kind: model
                            .clone()
                            .map_or(TrialKind::Train, |model| TrialKind::Evaluate { model }),
                        cost: item.clone(),
                        weight,
                        seed,
                        config,
                    });
                }
            }
        }
        Ok(trials)
    }

    /// Whether the trials at `weight` (`None`: the baseline or a mix) run `seed`.
    fn runs_seed(&self, weight: Option<f64>, seed: u64) -> bool {
        weight
            .and_then(|w| self.weight_seeds.iter().find(|ws| ws.weight == w))
            .is_none_or(|ws| ws.seeds.contains(&seed))
    }

    /// `sweep.toml`: the spec after its `config_version`, which says with what meaning its
    /// base config was saved.
    pub fn to_toml(&self) -> String {
        format!(
            "{} = {}\n{}",
            saved::VERSION_KEY,
            armprior_common::config::CONFIG_VERSION,
            toml::to_string_pretty(self).expect("a sweep spec always serialises to TOML")
        )
    }

    /// Reads `sweep.toml`; a base saved by an older build is read with the values it ran with
    /// (`armprior_common::config::saved`), so an old sweep's trials keep their meaning.
    pub fn read(path: &std::path::Path) -> anyhow::Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("{} is not a sweep spec", path.display()))
    }

    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let mut table: toml::Table = toml::from_str(text)?;
        let version = saved::take_version(&mut table)?;
        let Some(toml::Value::Table(mut base)) = table.remove("base") else {
            bail!("it has no [base] config");
        };
        base.insert(
            saved::VERSION_KEY.into(),
            toml::Value::Integer(version.into()),
        );
        let base = Config::from_saved(base).context("its base config")?;
        table.insert("base".into(), toml::Value::try_from(&base)?);
        Ok(toml::Value::Table(table).try_into()?)
    }
}

/// The cost settings one axis item makes: one per weight for a named cost, one otherwise.
fn expand(item: &str, weights: &[f64]) -> anyhow::Result<Vec<(CostWeights, Option<f64>)>> {
    if item == "none" {
        return Ok(vec![(CostWeights::default(), None)]);
    }
    if COST_NAMES.contains(&item) {
        return weights
            .iter()
            .map(|&w| Ok((CostWeights::parse(&format!("{item}={w}"))?, Some(w))))
            .collect();
    }
    if item.contains('=') {
        let mix = CostWeights::parse(&item.replace('+', ","))
            .with_context(|| format!("cost mix {item:?}"))?;
        return Ok(vec![(mix, None)]);
    }
    bail!(
        "unknown cost {item:?}: use none, one of {}, or a mix such as energy=0.1+smoothness=0.1",
        COST_NAMES.join(", ")
    )
}

/// `none`, `energy0.1`, `energy0.1_smoothness0.1`: the costs as part of a trial id.
fn cost_label(costs: &CostWeights) -> String {
    let parts: Vec<String> = COST_NAMES
        .iter()
        .zip(costs.as_array())
        .filter(|(_, w)| *w != 0.0)
        .map(|(name, w)| format!("{name}{w}"))
        .collect();
    if parts.is_empty() {
        "none".into()
    } else {
        parts.join("_")
    }
}

/// The id as given when it is one bus key chunk (at most 64 characters), else its start
/// and a hash of the whole, so that ids of long mixes stay valid and distinct.
fn trial_id(full: &str) -> String {
    if full.len() <= 64 {
        return full.to_owned();
    }
    format!("{}-{:08x}", &full[..55], armprior_bus::name_hash(full))
}

fn duplicates<T: PartialEq + fmt::Display>(axis: &str, values: &[T]) -> anyhow::Result<()> {
    for (i, v) in values.iter().enumerate() {
        if values[..i].contains(v) {
            bail!("the {axis} axis lists {v} twice");
        }
    }
    Ok(())
}

/// A comma-separated axis from the command line.
pub fn parse_list<T: std::str::FromStr>(axis: &str, s: &str) -> anyhow::Result<Vec<T>> {
    s.split(',')
        .map(str::trim)
        .filter(|v| !v.is_empty())
        .map(|v| {
            v.parse()
                .map_err(|_| anyhow::anyhow!("--{axis}: {v:?} is not a valid {axis} value"))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(costs: &[&str], weights: &[f64], seeds: &[u64]) -> SweepSpec {
        SweepSpec {
            costs: costs.iter().map(|s| (*s).to_owned()).collect(),
            weights: weights.to_vec(),
            seeds: seeds.to_vec(),
            weight_seeds: Vec::new(),
            parallel: 1,
            backend: Backend::Local,
            retries: 0,
            image: default_image(),
            slurm: Default::default(),
            base: Config::default(),
        }
    }

    #[test]
    fn a_weight_with_its_own_seeds_runs_only_those() {
        let mut s = spec(&["none", "energy"], &[0.1, 0.5], &[0, 1, 2]);
        s.weight_seeds = vec![WeightSeeds::parse("0.5=0,2").unwrap()];
        s.validate().unwrap();
        let ids: Vec<String> = s.trials().unwrap().into_iter().map(|t| t.id).collect();
        // Per seed the baseline and energy at 0.1 (3 x 2), energy at 0.5 on seeds 0 and 2: 8.
        assert_eq!(
            ids,
            [
                "sac-torque-none-seed0",
                "sac-torque-energy0.1-seed0",
                "sac-torque-energy0.5-seed0",
                "sac-torque-none-seed1",
                "sac-torque-energy0.1-seed1",
                "sac-torque-none-seed2",
                "sac-torque-energy0.1-seed2",
                "sac-torque-energy0.5-seed2",
            ]
        );
        // PlaNet: every seed's model is trained; the evaluations at 0.5 skip seed 1.
        s.base.train.algo = Algo::Planet;
        let trials = s.trials().unwrap();
        assert_eq!(trials.len(), 3 + 8);
        assert!(trials.iter().any(|t| t.id == "planet-torque-model-seed1"));
        assert!(!trials
            .iter()
            .any(|t| t.id == "planet-torque-energy0.5-seed1"));
        let back = SweepSpec::parse(&s.to_toml()).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn bad_weight_seeds_are_refused_naming_the_problem() {
        let with = |text: &str| {
            let mut s = spec(&["energy"], &[0.1, 0.5], &[0, 1, 2]);
            s.weight_seeds = vec![WeightSeeds::parse(text).unwrap()];
            format!("{:#}", s.validate().unwrap_err())
        };
        assert!(with("0.2=0").contains("not on the weight axis"));
        assert!(with("0.5=3").contains("the seed 3, which is not on the seed axis"));
        assert!(with("0.5=").contains("no seeds"));
        assert!(with("0.5=1,1").contains("lists 1 twice"));
        let e = format!("{:#}", WeightSeeds::parse("0.5").unwrap_err());
        assert!(e.contains("e.g. 0.5=0,1,2"), "{e}");
        let e = format!("{:#}", WeightSeeds::parse("half=0").unwrap_err());
        assert!(e.contains("\"half\" is not a weight"), "{e}");
    }

    #[test]
    fn a_sac_sweep_crosses_named_costs_with_weights_and_keeps_none_and_mixes_single() {
        let s = spec(
            &["none", "energy", "energy=0.1+smoothness=0.2"],
            &[0.01, 0.5],
            &[2],
        );
        s.validate().unwrap();
        let ids: Vec<String> = s.trials().unwrap().into_iter().map(|t| t.id).collect();
        // 1 baseline + 2 weights + 1 mix = 4 trials for the one seed.
        assert_eq!(
            ids,
            [
                "sac-torque-none-seed2",
                "sac-torque-energy0.01-seed2",
                "sac-torque-energy0.5-seed2",
                "sac-torque-energy0.1_smoothness0.2-seed2",
            ]
        );
        let trials = s.trials().unwrap();
        assert_eq!(trials[2].config.costs.energy, 0.5);
        assert_eq!(trials[2].config.train.seed, 2);
        assert_eq!(trials[3].config.costs.smoothness, 0.2);
        assert_eq!(trials[3].weight, None);
    }

    #[test]
    fn a_planet_sweep_trains_one_model_per_seed_and_evaluates_each_cost_on_it() {
        let mut s = spec(&["none", "duration"], &[0.1], &[1, 2]);
        s.base.train.algo = Algo::Planet;
        s.validate().unwrap();
        let trials = s.trials().unwrap();
        // Per seed: the model, then none and duration=0.1 evaluated on it: 3 x 2 = 6.
        assert_eq!(trials.len(), 6);
        assert_eq!(trials[0].id, "planet-torque-model-seed1");
        assert_eq!(trials[0].kind, TrialKind::Train);
        assert_eq!(trials[0].config.costs, CostWeights::default());
        assert_eq!(
            trials[2].kind,
            TrialKind::Evaluate {
                model: "planet-torque-model-seed1".into()
            }
        );
        assert_eq!(trials[5].id, "planet-torque-duration0.1-seed2");
    }

    #[test]
    fn bad_specs_are_refused_naming_the_problem() {
        let cases: [(SweepSpec, &str); 7] = [
            (spec(&["enrgy"], &[0.1], &[1]), "unknown cost \"enrgy\""),
            (spec(&["energy"], &[-0.1], &[1]), "weight -0.1"),
            (
                spec(&["energy"], &[0.0], &[1]),
                "the baseline is the cost `none`",
            ),
            (spec(&[], &[0.1], &[1]), "cost axis is empty"),
            (spec(&["energy"], &[], &[1]), "weight axis is empty"),
            (spec(&["none"], &[0.1], &[]), "seed axis is empty"),
            (spec(&["none"], &[0.1], &[1, 1]), "lists 1 twice"),
        ];
        for (s, expected) in cases {
            let e = format!("{:#}", s.validate().unwrap_err());
            assert!(e.contains(expected), "{e:?} should say {expected:?}");
        }
        let mut s = spec(&["none"], &[0.1], &[1]);
        s.base.sac.batch_size = 0;
        let e = format!("{:#}", s.validate().unwrap_err());
        assert!(e.contains("base config") && e.contains("batch_size"), "{e}");
    }

    #[test]
    fn long_mix_ids_stay_one_key_chunk_and_distinct() {
        let mix = "duration=0.125+energy=0.125+directness=0.125+smoothness=0.125+continuity=0.125";
        let s = spec(
            &[mix, &mix.replace("continuity=0.125", "continuity=0.25")],
            &[],
            &[1],
        );
        s.validate().unwrap();
        let trials = s.trials().unwrap();
        for t in &trials {
            armprior_bus::chunk("trial id", &t.id).unwrap();
        }
        assert_ne!(trials[0].id, trials[1].id);
    }

    #[test]
    fn the_spec_round_trips_through_sweep_toml() {
        let s = spec(&["none", "energy"], &[0.1], &[1, 2]);
        let back = SweepSpec::parse(&s.to_toml()).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn an_old_sweep_toml_keeps_the_meaning_its_base_ran_with() {
        // A sweep.toml from before config versions: no config_version, and a base without the
        // fields added since (here the cost warm-up, added with a default of 0.4).
        let s = spec(&["none"], &[0.1], &[1]);
        let mut table: toml::Table = toml::from_str(&s.to_toml()).unwrap();
        table.remove(saved::VERSION_KEY);
        table
            .get_mut("base")
            .and_then(|b| b.get_mut("sac"))
            .and_then(toml::Value::as_table_mut)
            .unwrap()
            .remove("cost_warmup");
        let back = SweepSpec::parse(&toml::to_string(&table).unwrap()).unwrap();
        assert_eq!(back.base.sac.cost_warmup, 0.0);
        assert_eq!(s.base.sac.cost_warmup, 0.4);
    }
}
