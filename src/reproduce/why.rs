//! "Why a claim fails here": for a paper claim that fails in both settings, an experiment
//! that tests one hypothesis for it on three seeds, and the report's section that says what
//! each found.
//!
//! An experiment is one or more *arms*, each a sweep (`armprior sweep`'s folder) in
//! `DIR/why/<experiment>/<arm>/`, made from one of the reproduction's own parts with one
//! change: its costs, weight, seeds and config as that part ran them, then the arm's overlay
//! (a vertical plane, a doubled budget, another scale). So an arm differs from the trials it is
//! compared with in what its hypothesis names, no more. `armprior reproduce --why DIR` plans
//! them; `--resume DIR` runs them after the parts; `--export` keeps their files; the report
//! tests each from whatever of it is done. Two hypotheses need no new trials (the baselines
//! beside the human and random rows) or read the arms' `episodes.csv` (the targets both
//! agents reach), which every training run writes with its final scorecard.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use armprior_common::scorecard::{Row, METRIC_HEADINGS};
use armprior_common::METRIC_NAMES;

use super::claims::{self, interval, lower, own_metric, Line, Trials, Verdict};
use super::report::{seconds_sum, wall};
use super::{Bootstrap, Half, Part, ReproduceSpec, Setting, TABLE_WEIGHT};
use crate::sweep::ledger::{Ledger, Record, State};
use crate::sweep::results::{finished, Finished};
use crate::sweep::spec::SweepSpec;

/// The folder of the experiments inside a reproduction.
pub const DIR: &str = "why";

/// How many of the reproduction's seeds (the first) an experiment runs.
const SEEDS: usize = 3;

/// One sweep of an experiment: a part of the reproduction with one change.
pub struct Arm {
    pub name: &'static str,
    /// The part whose config (as its sweep planned it) the arm starts from.
    pub from: (Setting, Half),
    /// The cost axis (`none`: the baseline), each at every one of `weights`.
    pub costs: &'static [&'static str],
    pub weights: &'static [f64],
    /// TOML laid over the part's config; each line's comment says why.
    pub overlay: &'static str,
    /// `train.steps` is the part's times this.
    pub steps_factor: u64,
}

/// One hypothesis for a failing claim, and the arms that test it.
pub struct Experiment {
    pub name: &'static str,
    /// The claim it explains, in the claims table's words.
    pub claim: &'static str,
    pub hypothesis: &'static str,
    pub arms: &'static [Arm],
    /// Its lines of the report, from the reproduction and the arms.
    test: fn(&Evidence) -> Vec<Line>,
}

const ENERGY_AGAINST_DURATION: &str =
    "the energy agent beats the duration agent on normalised duration (w = 0.1)";
const LEARNS: &str = "every cost agent learns the task (>= 95% on every seed) at every weight";

/// Twice the default torque limits, so that the joint damping's cap on each joint's speed
/// under full torque (limit / damping) is 8 rad/s, not 4.
const TWICE_TORQUE: &str = "[env]\n\
    # Twice the default limits: full torque against the damping tops out at 8 rad/s, not 4.\n\
    torque_limits = [12.0, 6.0, 2.0]\n";

/// Torque limits at which the arm holds every grid target outstretched in a vertical plane
/// (it needs [8.49, 2.60, 0.37] N m, which validation computes), the same in both planes so
/// that the energy metric compares across them. The scripted reach scores 100% with them in
/// both planes and both control modes (`armprior eval --policy scripted`, docs/results.md).
const HORIZONTAL: &str = "[env]\n\
    # Strong enough to hold the arm outstretched upright; the same in both planes.\n\
    torque_limits = [12.0, 5.0, 1.5]\n";
const VERTICAL: &str = "[env]\n\
    # Gravity in the plane of motion: holding a pose costs torque.\n\
    plane = \"vertical\"\n\
    # Strong enough to hold the arm outstretched upright; the same in both planes.\n\
    torque_limits = [12.0, 5.0, 1.5]\n";

/// The experiments, in the order they run and are reported.
pub const EXPERIMENTS: [Experiment; 8] = [
    Experiment {
        name: "both-reach",
        claim: ENERGY_AGAINST_DURATION,
        hypothesis: "a missed target counts the whole episode, so an agent that misses looks \
                     slow: on the targets both agents reach, the energy agent is the quicker",
        arms: &[
            Arm {
                name: "paper",
                from: (Setting::Paper, Half::ModelFree),
                costs: &["energy", "duration"],
                weights: &[TABLE_WEIGHT],
                overlay: "",
                steps_factor: 1,
            },
            Arm {
                name: "armprior",
                from: (Setting::Armprior, Half::ModelFree),
                costs: &["energy", "duration"],
                weights: &[TABLE_WEIGHT],
                overlay: "",
                steps_factor: 1,
            },
        ],
        test: both_reach,
    },
    Experiment {
        name: "vertical-plane",
        claim: ENERGY_AGAINST_DURATION,
        hypothesis: "the paper's arm moved in a vertical plane, where holding still costs \
                     torque and a quicker reach saves energy: there, the energy agent is the \
                     quicker",
        arms: &[
            Arm {
                name: "horizontal",
                from: (Setting::Armprior, Half::ModelFree),
                costs: &["none", "energy", "duration"],
                weights: &[TABLE_WEIGHT],
                overlay: HORIZONTAL,
                steps_factor: 1,
            },
            Arm {
                name: "vertical",
                from: (Setting::Armprior, Half::ModelFree),
                costs: &["none", "energy", "duration"],
                weights: &[TABLE_WEIGHT],
                overlay: VERTICAL,
                steps_factor: 1,
            },
        ],
        test: vertical_plane,
    },
    Experiment {
        name: "baselines",
        claim: "every cost agent improves over the baseline on all metrics (w = 0.1)",
        hypothesis: "the baseline already moves like the human row (or better) on some \
                     metrics, leaving a cost nothing to improve there",
        arms: &[],
        test: baselines,
    },
    Experiment {
        name: "longer-budget",
        claim: LEARNS,
        hypothesis: "the agents that fall short at w = 0.5 learn the task given twice the budget",
        arms: &[Arm {
            name: "twice",
            from: (Setting::Armprior, Half::ModelFree),
            costs: &["energy", "directness", "smoothness"],
            weights: &[0.5],
            overlay: "",
            steps_factor: 2,
        }],
        test: longer_budget,
    },
    Experiment {
        name: "continuity-scale",
        claim: "every cost agent improves its own metric over the baseline (w = 0.1)",
        hypothesis: "SPEC.md's continuity scale (0.2 rad/s) saturates the cost on most steps, \
                     leaving no gradient: with armprior's joint scale (0.5 rad/s) continuity \
                     lowers joint variation in the paper's setting too",
        arms: &[Arm {
            name: "joint-scale",
            from: (Setting::Paper, Half::ModelFree),
            costs: &["continuity"],
            weights: &[TABLE_WEIGHT],
            overlay: "[env]\n\
                # armprior's joint scale of the continuity cost (docs/design.md).\n\
                joint_velocity_tolerance = 0.5\n",
            steps_factor: 1,
        }],
        test: continuity_scale,
    },
    Experiment {
        name: "planet-updates",
        claim: "decision-time costs improve their own metric over the planning baseline \
                (w = 0.1), on models that have learned the task",
        hypothesis: "the paper setting's models (12% grid success) have too few updates: at \
                     armprior's 0.5 training steps per environment step (5x) they learn to reach",
        arms: &[Arm {
            name: "ratio-0.5",
            from: (Setting::Paper, Half::ModelBased),
            costs: &["none"],
            weights: &[TABLE_WEIGHT],
            overlay: "[planet.train]\n\
                # armprior's ratio, five times the paper setting's.\n\
                update_to_data_ratio = 0.5\n",
            steps_factor: 1,
        }],
        test: planet_updates,
    },
    Experiment {
        name: "rougher-planner",
        claim: "decision-time costs improve their own metric less than model-free ones \
                (w = 0.1), for continuity",
        hypothesis: "the claim compares shares of each baseline, and the planning baseline's \
                     joints move more roughly than the model-free baseline's, so the same \
                     cost takes a larger share of a larger number: the decision-time \
                     continuity agent ends no smoother than the model-free one",
        arms: &[],
        test: rougher_planner,
    },
    Experiment {
        name: "top-speed",
        claim: claims::GROWS,
        hypothesis: "the duration agents already move the arm as fast as it goes (the joint \
                     damping caps every joint at 4 rad/s under full torque), so a larger \
                     weight has nothing left to buy: with twice the torque limits (8 rad/s), \
                     normalised duration falls from each weight to the next",
        arms: &[Arm {
            name: "twice-torque",
            from: (Setting::Armprior, Half::ModelFree),
            costs: &["none", "duration"],
            weights: &[0.01, TABLE_WEIGHT, 0.5],
            overlay: TWICE_TORQUE,
            steps_factor: 1,
        }],
        test: top_speed,
    },
];

impl Arm {
    pub fn dir(&self, root: &Path, experiment: &Experiment) -> PathBuf {
        root.join(DIR).join(experiment.name).join(self.name)
    }

    /// `why/vertical-plane/vertical`.
    pub fn label(&self, experiment: &Experiment) -> String {
        format!("{DIR}/{}/{}", experiment.name, self.name)
    }

    /// Its sweep: the part's, with the arm's costs, weight, seeds and change.
    fn sweep(&self, part: &SweepSpec, seeds: &[u64]) -> anyhow::Result<SweepSpec> {
        let mut base = part.base.clone();
        if !self.overlay.is_empty() {
            base = base.overlay(self.overlay).context("the arm's overlay")?;
        }
        base.train.steps *= self.steps_factor;
        Ok(SweepSpec {
            costs: self.costs.iter().map(|c| (*c).to_owned()).collect(),
            weights: self.weights.to_vec(),
            seeds: seeds.iter().copied().take(SEEDS).collect(),
            weight_seeds: Vec::new(),
            base,
            ..part.clone()
        })
    }
}

/// The arms planned in `dir` (those with a `sweep.toml`), with their experiment, in order.
pub fn planned(dir: &Path) -> Vec<(&'static Experiment, &'static Arm)> {
    EXPERIMENTS
        .iter()
        .flat_map(|e| e.arms.iter().map(move |a| (e, a)))
        .filter(|(e, a)| a.dir(dir, e).join("sweep.toml").is_file())
        .collect()
}

/// `--why DIR`: plans every arm not planned yet whose part the reproduction has; returns
/// what it planned, as (label, trials, estimated seconds of trial time where its part has
/// finished trials to estimate from).
pub fn plan(dir: &Path, spec: &ReproduceSpec) -> anyhow::Result<Vec<(String, usize, Option<f64>)>> {
    let mut made = Vec::new();
    for experiment in &EXPERIMENTS {
        for arm in experiment.arms {
            let sub = arm.dir(dir, experiment);
            if sub.join("sweep.toml").is_file() {
                continue;
            }
            let (setting, half) = arm.from;
            let part = Part { setting, half };
            if !spec.parts(dir).contains(&part) {
                eprintln!(
                    "{}: not planned, the reproduction has no {} part",
                    arm.label(experiment),
                    part.label()
                );
                continue;
            }
            let from = super::sweep_of(dir, part)?;
            let sweep = arm
                .sweep(&from, &spec.seeds)
                .and_then(|s| s.validate().map(|()| s))
                .with_context(|| format!("the {} sweep", arm.label(experiment)))?;
            let trials = crate::sweep::create(&sub, &sweep)?;
            let seconds = estimate(&part.dir(dir), &from, &trials, arm.steps_factor)?;
            made.push((arm.label(experiment), trials.len(), seconds));
        }
    }
    Ok(made)
}

/// The trial time of `trials`: the mean wall time of the part's finished trials of the same
/// kind (a model or a policy trained, an evaluation), times the budget's factor for those
/// trained; `None` where the part has no finished trial of a kind `trials` needs.
fn estimate(
    sub: &Path,
    part: &SweepSpec,
    trials: &[crate::sweep::spec::Trial],
    factor: u64,
) -> anyhow::Result<Option<f64>> {
    use crate::sweep::spec::TrialKind;
    let done = finished(sub, part, &Ledger::open(sub)?)?;
    let mean_of = |train: bool| {
        let walls: Vec<f64> = done
            .iter()
            .filter(|f| (f.trial.kind == TrialKind::Train) == train)
            .filter_map(|f| f.wall_seconds)
            .collect();
        (!walls.is_empty()).then(|| walls.iter().sum::<f64>() / walls.len() as f64)
    };
    let (train, evaluate) = (mean_of(true), mean_of(false));
    Ok(trials
        .iter()
        .map(|t| match t.kind {
            TrialKind::Train => train.map(|s| s * factor as f64),
            TrialKind::Evaluate { .. } => evaluate,
        })
        .sum())
}

/// What an experiment is tested on: the reproduction's parts and the experiment's arms,
/// each as finished trials, and every finished arm trial's episodes.
pub struct Evidence<'a> {
    pub bootstrap: &'a Bootstrap,
    parts: BTreeMap<(Setting, &'static str), &'a [Finished]>,
    /// By label (`why/vertical-plane/vertical`).
    arms: BTreeMap<String, ArmData>,
}

/// An arm's finished trials and their episodes (by trial id; absent where a trial's run
/// wrote none).
struct ArmData {
    finished: Vec<Finished>,
    episodes: BTreeMap<String, Vec<EpisodeRow>>,
    /// (done, planned) trials.
    progress: (usize, usize),
    /// The finished trials' ledger records, for the arm's wall time.
    records: Vec<Record>,
}

impl ArmData {
    /// The finished trials' trial time, summed (s).
    fn trial_seconds(&self) -> f64 {
        let walls: Vec<f64> = self
            .finished
            .iter()
            .filter_map(|f| f.wall_seconds)
            .collect();
        seconds_sum(&walls)
    }
}

/// One trained agent's episode of a final evaluation, as `episodes.csv` holds it.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRow {
    pub success: bool,
    pub metrics: Vec<Option<f64>>,
}

/// The trained agent's rows of an `episodes.csv` (not the random policy's), in episode order.
pub fn read_episodes(path: &Path) -> anyhow::Result<Vec<EpisodeRow>> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header = reader
        .headers()
        .with_context(|| format!("reading {}", path.display()))?
        .clone();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{} has no column {name}", path.display()))
    };
    let (agent, success) = (column("agent")?, column("success")?);
    let metrics: Vec<usize> = METRIC_NAMES
        .iter()
        .map(|m| column(m))
        .collect::<anyhow::Result<_>>()?;
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("reading {}", path.display()))?;
        if &record[agent] == "random" {
            continue;
        }
        let bad = |what: &str| format!("{} row {}: {what}", path.display(), i + 1);
        let success = match &record[success] {
            "true" => true,
            "false" => false,
            other => bail!(bad(&format!("success {other:?} is neither true nor false"))),
        };
        let metrics = metrics
            .iter()
            .map(|&c| match &record[c] {
                "" => Ok(None),
                cell => cell
                    .parse::<f64>()
                    .map(Some)
                    .map_err(|_| anyhow::anyhow!(bad(&format!("{cell:?} is not a number")))),
            })
            .collect::<anyhow::Result<_>>()?;
        rows.push(EpisodeRow { success, metrics });
    }
    Ok(rows)
}

impl<'a> Evidence<'a> {
    /// The arms of `dir`, read, beside the reproduction's parts.
    pub fn read(
        dir: &Path,
        bootstrap: &'a Bootstrap,
        parts: BTreeMap<(Setting, &'static str), &'a [Finished]>,
    ) -> anyhow::Result<Self> {
        let mut arms = BTreeMap::new();
        for (experiment, arm) in planned(dir) {
            let sub = arm.dir(dir, experiment);
            let sweep = SweepSpec::read(&sub.join("sweep.toml"))?;
            let ledger = Ledger::open(&sub)?;
            let done = finished(&sub, &sweep, &ledger)?;
            let mut episodes = BTreeMap::new();
            for f in &done {
                let path = sub.join("runs").join(&f.trial.id).join("episodes.csv");
                if path.is_file() {
                    episodes.insert(f.trial.id.clone(), read_episodes(&path)?);
                }
            }
            let records = ledger
                .records
                .iter()
                .filter(|r| done.iter().any(|f| f.trial.id == r.id))
                .cloned()
                .collect();
            arms.insert(
                arm.label(experiment),
                ArmData {
                    finished: done,
                    episodes,
                    progress: (ledger.count(State::Done), ledger.records.len()),
                    records,
                },
            );
        }
        Ok(Self {
            bootstrap,
            parts,
            arms,
        })
    }

    fn part(&self, setting: Setting, half: Half) -> Trials<'_> {
        Trials::new(
            self.parts
                .get(&(setting, half.dir_name()))
                .copied()
                .unwrap_or(&[]),
        )
    }

    fn arm(&self, experiment: &str, arm: &str) -> Option<&ArmData> {
        self.arms.get(&format!("{DIR}/{experiment}/{arm}"))
    }

    fn arm_trials(&self, experiment: &str, arm: &str) -> Trials<'_> {
        Trials::new(self.arm(experiment, arm).map_or(&[][..], |a| &a.finished))
    }
}

/// Each seed's mean of `metric` over the targets that both `a` and `b` (costs at `weight`)
/// reached, pairing their episodes by number (one grid, one order); a seed where either has
/// no episodes file, or none reached a target in common, is left out. Returns (a's, b's, the
/// targets in common per seed).
fn on_targets_both_reach(
    arm: &ArmData,
    a: &str,
    b: &str,
    weight: f64,
    metric: usize,
) -> (BTreeMap<u64, f64>, BTreeMap<u64, f64>, BTreeMap<u64, usize>) {
    let by_seed = |cost: &str| -> BTreeMap<u64, &Vec<EpisodeRow>> {
        arm.finished
            .iter()
            .filter(|f| f.trial.cost == cost && f.trial.weight == Some(weight))
            .filter_map(|f| Some((f.trial.seed, arm.episodes.get(&f.trial.id)?)))
            .collect()
    };
    let (of_a, of_b) = (by_seed(a), by_seed(b));
    let (mut ma, mut mb, mut common) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    for (seed, ea) in &of_a {
        let Some(eb) = of_b.get(seed) else { continue };
        let pairs: Vec<(f64, f64)> = ea
            .iter()
            .zip(eb.iter())
            .filter(|(x, y)| x.success && y.success)
            .filter_map(|(x, y)| Some((x.metrics[metric]?, y.metrics[metric]?)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let n = pairs.len() as f64;
        ma.insert(*seed, pairs.iter().map(|p| p.0).sum::<f64>() / n);
        mb.insert(*seed, pairs.iter().map(|p| p.1).sum::<f64>() / n);
        common.insert(*seed, pairs.len());
    }
    (ma, mb, common)
}

fn duration_metric() -> usize {
    own_metric("duration").expect("duration has its metric")
}

/// Energy against duration on the whole grid and on the targets both reach, in one arm.
fn energy_against_duration(e: &Evidence, experiment: &str, arm: &str, case: &str) -> Vec<Line> {
    let m = duration_metric();
    let trials = e.arm_trials(experiment, arm);
    let w = Some(TABLE_WEIGHT);
    let mut lines = vec![lower(
        e.bootstrap,
        ENERGY_AGAINST_DURATION,
        format!("{case}, every target"),
        &trials.metric("duration", w, m),
        &trials.metric("energy", w, m),
    )];
    if let Some(data) = e.arm(experiment, arm) {
        let (energy, duration, common) =
            on_targets_both_reach(data, "energy", "duration", TABLE_WEIGHT, m);
        let mut line = lower(
            e.bootstrap,
            "the energy agent beats the duration agent on the targets both reach (w = 0.1)",
            format!("{case}, targets both reach"),
            &duration,
            &energy,
        );
        let finished = trials
            .metric("energy", w, m)
            .len()
            .min(trials.metric("duration", w, m).len());
        if energy.is_empty() && finished > 0 {
            // Both agents finished on some seed: say which of the files or targets is missing.
            line.verdict = Verdict::Untested(if data.episodes.is_empty() {
                "no episodes.csv: trained by a build before the experiments".into()
            } else {
                "no target that both reached on a seed".into()
            });
        }
        if !common.is_empty() {
            let counts: Vec<String> = common.values().map(usize::to_string).collect();
            let _ = write!(
                line.numbers,
                "; targets in common by seed: {}",
                counts.join(", ")
            );
        }
        lines.push(line);
    }
    lines
}

fn both_reach(e: &Evidence) -> Vec<Line> {
    let mut lines = energy_against_duration(e, "both-reach", "paper", "the paper's setting");
    lines.extend(energy_against_duration(
        e,
        "both-reach",
        "armprior",
        "armprior's setting",
    ));
    lines
}

fn vertical_plane(e: &Evidence) -> Vec<Line> {
    let energy = own_metric("energy").expect("energy has its metric");
    let mut lines = Vec::new();
    for plane in ["horizontal", "vertical"] {
        lines.extend(energy_against_duration(
            e,
            "vertical-plane",
            plane,
            &format!("{plane} plane"),
        ));
        let trials = e.arm_trials("vertical-plane", plane);
        lines.push(lower(
            e.bootstrap,
            "the energy agent lowers the control mean against the baseline (w = 0.1)",
            format!("{plane} plane"),
            &trials.metric("none", None, energy),
            &trials.metric("energy", Some(TABLE_WEIGHT), energy),
        ));
    }
    // The premise: holding still costs the baseline torque upright.
    let flat = e.arm_trials("vertical-plane", "horizontal");
    let up = e.arm_trials("vertical-plane", "vertical");
    lines.push(lower(
        e.bootstrap,
        "the baseline's control mean is higher in the vertical plane (the premise)",
        "vertical against horizontal".into(),
        &up.metric("none", None, energy),
        &flat.metric("none", None, energy),
    ));
    lines
}

/// Per setting and per metric of the human row: whether the baseline is already at or below
/// the human value (every metric is better lower), with an interval over seeds of
/// baseline - human.
fn baselines(e: &Evidence) -> Vec<Line> {
    let human = Row::human();
    let mut lines = Vec::new();
    for setting in [Setting::Paper, Setting::Armprior] {
        let trials = e.part(setting, Half::ModelFree);
        for (m, stat) in human.metrics.0.iter().enumerate() {
            let Some(stat) = stat else { continue };
            let target = stat.mean;
            let base = trials.metric("none", None, m);
            let groups = [base.values().copied().collect::<Vec<f64>>()];
            let case = format!("{}: {}", setting.title(), METRIC_HEADINGS[m]);
            let claim = "the baseline is already at or past the human row";
            lines.push(match interval(e.bootstrap, &groups, |g| g[0] - target) {
                Some(iv) => Line {
                    claim,
                    case,
                    verdict: Verdict::of(iv.hi <= 0.0),
                    numbers: format!(
                        "baseline {:.3} against the human {target}: {} ({} seeds)",
                        iv.estimate + target,
                        iv.text(),
                        iv.seeds
                    ),
                },
                None => Line {
                    claim,
                    case,
                    verdict: Verdict::Untested("fewer than two seeds of the baseline".into()),
                    numbers: String::new(),
                },
            });
        }
    }
    lines
}

/// Per cost: does each seed reach 95% at twice the budget; beside it, the same seeds at the
/// reproduction's budget, and where the longer run's curve stood at that budget.
fn longer_budget(e: &Evidence) -> Vec<Line> {
    let Some(arm) = e.arm("longer-budget", "twice") else {
        return Vec::new();
    };
    let ours = e.part(Setting::Armprior, Half::ModelFree);
    let costs = find_arm("longer-budget", "twice").map_or(&[][..], |(_, a)| a.costs);
    costs
        .iter()
        .map(|cost| {
            let runs: Vec<&Finished> = arm
                .finished
                .iter()
                .filter(|f| f.trial.cost == *cost)
                .collect();
            let before = ours.success(cost, Some(0.5));
            let pct = |s: f64| format!("{:.0}%", 100.0 * s);
            let seeds: Vec<String> = runs
                .iter()
                .map(|f| {
                    let half = f.trial.config.train.steps / 2;
                    let at_half = f
                        .curve
                        .iter()
                        .take_while(|(step, _)| *step <= half)
                        .last()
                        .map_or("-".into(), |(_, s)| pct(*s));
                    format!(
                        "seed {}: {} (at {half} steps {at_half}; the reproduction's {})",
                        f.trial.seed,
                        f.row.success_rate.map_or("-".into(), pct),
                        before.get(&f.trial.seed).map_or("-".into(), |s| pct(*s)),
                    )
                })
                .collect();
            let verdict = if runs.len() < 2 {
                Verdict::Untested("fewer than two seeds done".into())
            } else {
                Verdict::of(
                    runs.iter()
                        .all(|f| f.row.success_rate.is_some_and(|s| s >= 0.95)),
                )
            };
            Line {
                claim: "learns the task (>= 95% on every seed) at w = 0.5 with twice the budget",
                case: format!("armprior's setting, {cost}"),
                verdict,
                numbers: seeds.join("; "),
            }
        })
        .collect()
}

fn continuity_scale(e: &Evidence) -> Vec<Line> {
    let m = own_metric("continuity").expect("continuity has its metric");
    let paper = e.part(Setting::Paper, Half::ModelFree);
    let joint = e.arm_trials("continuity-scale", "joint-scale");
    let baseline = paper.metric("none", None, m);
    let claim = "continuity lowers joint variation against the baseline (w = 0.1)";
    vec![
        lower(
            e.bootstrap,
            claim,
            "the paper's setting, SPEC.md's scale (the reproduction's trials)".into(),
            &baseline,
            &paper.metric("continuity", Some(TABLE_WEIGHT), m),
        ),
        lower(
            e.bootstrap,
            claim,
            "the paper's setting, the joint scale".into(),
            &baseline,
            &joint.metric("continuity", Some(TABLE_WEIGHT), m),
        ),
    ]
}

fn planet_updates(e: &Evidence) -> Vec<Line> {
    let before = e
        .part(Setting::Paper, Half::ModelBased)
        .success("none", None);
    let after = e
        .arm_trials("planet-updates", "ratio-0.5")
        .success("none", None);
    let seeds: Vec<u64> = after
        .keys()
        .filter(|s| before.contains_key(s))
        .copied()
        .collect();
    let groups = [
        seeds.iter().map(|s| before[s]).collect::<Vec<f64>>(),
        seeds.iter().map(|s| after[s]).collect(),
    ];
    let claim = "the planning baseline reaches more of the grid with 5x the model updates";
    let case = "the paper's setting, 0.5 against 0.1 training steps per step".to_owned();
    let pct = |v: &[f64]| {
        v.iter()
            .map(|s| format!("{:.0}%", 100.0 * s))
            .collect::<Vec<_>>()
            .join(", ")
    };
    vec![match interval(e.bootstrap, &groups, |g| g[1] - g[0]) {
        Some(iv) => Line {
            claim,
            case,
            verdict: Verdict::of(iv.lo > 0.0),
            numbers: format!(
                "grid success by seed {} against {}: {} ({} seeds); every seed at >= 95%: {}",
                pct(&groups[1]),
                pct(&groups[0]),
                iv.text(),
                iv.seeds,
                if groups[1].iter().all(|&s| s >= 0.95) {
                    "yes"
                } else {
                    "no"
                }
            ),
        },
        None => Line {
            claim,
            case,
            verdict: Verdict::Untested("fewer than two seeds of both".into()),
            numbers: String::new(),
        },
    }]
}

/// Per setting: the premise (the planning baseline's joint variation above the model-free
/// baseline's) and the prediction (the decision-time continuity agent's joint variation not
/// shown below the model-free agent's: the interval of decision-time - model-free holds 0 or
/// lies above it).
fn rougher_planner(e: &Evidence) -> Vec<Line> {
    let m = own_metric("continuity").expect("continuity has its metric");
    let w = Some(TABLE_WEIGHT);
    let mut lines = Vec::new();
    for setting in [Setting::Paper, Setting::Armprior] {
        let (free, based) = (
            e.part(setting, Half::ModelFree),
            e.part(setting, Half::ModelBased),
        );
        lines.push(lower(
            e.bootstrap,
            "the model-free baseline's joint variation is below the planning baseline's (the \
             premise)",
            setting.title().to_owned(),
            &based.metric("none", None, m),
            &free.metric("none", None, m),
        ));
        // `lower` tests "decision-time below model-free"; the prediction is its negation.
        let mut line = lower(
            e.bootstrap,
            "the decision-time continuity agent is not shown smoother than the model-free one \
             (w = 0.1; the interval of decision-time - model-free holds 0 or lies above it)",
            setting.title().to_owned(),
            &free.metric("continuity", w, m),
            &based.metric("continuity", w, m),
        );
        line.verdict = match line.verdict {
            Verdict::Holds => Verdict::Fails,
            Verdict::Fails => Verdict::Holds,
            untested => untested,
        };
        lines.push(line);
    }
    lines
}

/// Duration's weights with twice the torque, beside the reproduction's at the default limits;
/// the premise (more torque makes the baseline quicker) and duration at 0.1 against the
/// baseline with it.
fn top_speed(e: &Evidence) -> Vec<Line> {
    let m = duration_metric();
    let Some((_, arm)) = find_arm("top-speed", "twice-torque") else {
        return Vec::new();
    };
    let ours = e.part(Setting::Armprior, Half::ModelFree);
    let twice = e.arm_trials("top-speed", "twice-torque");
    let duration_line = |trials: &Trials, case: &str| Line {
        case: case.to_owned(),
        ..claims::grows_for(e.bootstrap, trials, arm.weights, "duration")
    };
    let mut lines = vec![
        duration_line(
            &ours,
            "armprior's setting, the default limits (the reproduction's trials)",
        ),
        duration_line(&twice, "armprior's setting, twice the torque limits"),
    ];
    lines.push(lower(
        e.bootstrap,
        "duration lowers normalised duration against the baseline (w = 0.1)",
        "armprior's setting, twice the torque limits".into(),
        &twice.metric("none", None, m),
        &twice.metric("duration", Some(TABLE_WEIGHT), m),
    ));
    lines.push(lower(
        e.bootstrap,
        "the baseline is quicker with twice the torque limits (the premise)",
        "twice against the default limits".into(),
        &ours.metric("none", None, m),
        &twice.metric("none", None, m),
    ));
    lines
}

/// An experiment and one of its arms, by name.
fn find_arm(experiment: &str, arm: &str) -> Option<(&'static Experiment, &'static Arm)> {
    let e = EXPERIMENTS.iter().find(|e| e.name == experiment)?;
    Some((e, e.arms.iter().find(|a| a.name == arm)?))
}

/// The fields an overlay sets, as `section.field = value`.
fn changes(overlay: &str) -> Vec<String> {
    let mut section = "";
    let mut out = Vec::new();
    for line in overlay.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name;
        } else if !line.is_empty() && !line.starts_with('#') {
            out.push(format!("{section}.{line}"));
        }
    }
    out
}

/// ", N min of wall time" for `records` (the time any of them was running, as the report's
/// "Where the time went" counts it), or nothing before any has ended.
fn wall_text<'a>(records: impl Iterator<Item = &'a Record>) -> String {
    wall(records).map_or(String::new(), |m| format!(", {m:.0} min of wall time"))
}

/// `## Why a claim fails here`, where any arm is planned: per experiment its claim,
/// hypothesis, arms (with their progress and command) and lines.
pub fn section(md: &mut String, e: &Evidence) {
    if e.arms.is_empty() {
        return;
    }
    md.push_str(
        "\n## Why a claim fails here\n\n\
         For the claims that fail in both settings, one hypothesis each, tested on the first \
         three seeds. An arm is one of the reproduction's parts (its config as it ran) with \
         one change, in `why/EXPERIMENT/ARM/` (`armprior reproduce --why DIR` plans them, \
         `--resume DIR` runs them). **yes**: the hypothesis's prediction holds, with the \
         same bootstrap as the claims.\n",
    );
    let arms = e.arms.values();
    let (done, planned) = arms
        .clone()
        .fold((0, 0), |(d, p), a| (d + a.progress.0, p + a.progress.1));
    let _ = writeln!(
        md,
        "\nThe experiments' trials: {done} of {planned} done, {:.0} min of trial time{}.",
        arms.clone().map(ArmData::trial_seconds).sum::<f64>() / 60.0,
        wall_text(arms.flat_map(|a| a.records.iter()))
    );
    for experiment in &EXPERIMENTS {
        let planned: Vec<_> = experiment
            .arms
            .iter()
            .filter_map(|a| Some((a, e.arm(experiment.name, a.name)?)))
            .collect();
        if planned.len() < experiment.arms.len() {
            continue;
        }
        let _ = write!(
            md,
            "\n### {}\n\nThe claim: {}. The hypothesis: {}.\n\n",
            experiment.name, experiment.claim, experiment.hypothesis
        );
        if planned.is_empty() {
            md.push_str("No new trials: the reproduction's own.\n");
        }
        for (arm, data) in &planned {
            let (setting, half) = arm.from;
            let change = changes(arm.overlay)
                .iter()
                .map(|c| format!("`{c}`"))
                .collect::<Vec<_>>()
                .join(", ");
            let costs: Vec<&str> = arm
                .costs
                .iter()
                .map(|c| if *c == "none" { "the baseline" } else { c })
                .collect();
            let _ = writeln!(
                md,
                "- `{}`: {}/{}'s config{}{}, {}{}: {} of {} trials done, {:.0} min of trial \
                 time{}.",
                arm.label(experiment),
                setting.name(),
                half.dir_name(),
                if change.is_empty() {
                    String::new()
                } else {
                    format!(" with {change}")
                },
                if arm.steps_factor > 1 {
                    format!(", {}x its steps", arm.steps_factor)
                } else {
                    String::new()
                },
                costs.join(", "),
                if arm.costs.iter().any(|c| *c != "none") {
                    let weights: Vec<String> = arm.weights.iter().map(f64::to_string).collect();
                    format!(" at w = {}", weights.join(", "))
                } else {
                    String::new()
                },
                data.progress.0,
                data.progress.1,
                data.trial_seconds() / 60.0,
                wall_text(data.records.iter()),
            );
        }
        md.push_str("\n| test | case | holds here | numbers |\n|---|---|---|---|\n");
        for line in (experiment.test)(e) {
            md.push_str(&line.row());
        }
    }
}

/// The failed trials of the planned arms, as `why/EXPERIMENT/ARM/id`.
pub fn failed_trials(dir: &Path) -> anyhow::Result<Vec<String>> {
    let mut failed = Vec::new();
    for (experiment, arm) in planned(dir) {
        failed.extend(super::failed_in(
            &arm.dir(dir, experiment),
            &arm.label(experiment),
        )?);
    }
    Ok(failed)
}

#[cfg(test)]
mod tests {
    use armprior_common::config::Plane;
    use armprior_common::scorecard::{MetricTable, Stat};
    use armprior_common::{Algo, Config};

    use super::*;
    use crate::sweep::spec::{Trial, TrialKind};

    fn find(experiment: &str, arm: &str) -> (&'static Experiment, &'static Arm) {
        find_arm(experiment, arm).unwrap()
    }

    fn part_sweep(algo: Algo) -> SweepSpec {
        let mut base = Config::defaults_for(algo);
        base.train.algo = algo;
        SweepSpec {
            costs: vec!["none".into(), "energy".into()],
            weights: vec![0.01, 0.1, 0.5],
            seeds: vec![0, 1, 2, 3, 4],
            parallel: 2,
            backend: Default::default(),
            retries: 1,
            image: "armprior:latest".into(),
            weight_seeds: vec![crate::sweep::spec::WeightSeeds {
                weight: 0.5,
                seeds: vec![0, 1, 2],
            }],
            slurm: Default::default(),
            base,
        }
    }

    #[test]
    fn an_arm_is_its_part_with_its_costs_seeds_and_one_change() {
        let part = part_sweep(Algo::Sac);
        let (_, vertical) = find("vertical-plane", "vertical");
        let sweep = vertical.sweep(&part, &[0, 1, 2, 3, 4]).unwrap();
        sweep.validate().unwrap();
        // The baseline, energy and duration at 0.1 on the first three seeds: 9 trials.
        assert_eq!(sweep.trials().unwrap().len(), 3 * 3);
        assert_eq!(sweep.seeds, [0, 1, 2]);
        assert_eq!(sweep.weights, [0.1]);
        assert_eq!(
            (sweep.parallel, sweep.retries),
            (part.parallel, part.retries)
        );
        // The change: upright, strong enough to hold itself (common's scripted-reach test
        // pins these limits: it reaches in both control modes).
        assert_eq!(sweep.base.env.plane, Plane::Vertical);
        assert_eq!(sweep.base.env.torque_limits, [12.0, 5.0, 1.5]);
        let mut rest = sweep.base.clone();
        rest.env.plane = part.base.env.plane;
        rest.env.torque_limits = part.base.env.torque_limits;
        assert_eq!(rest, part.base, "nothing else changes");
        // The horizontal arm has the same limits, flat.
        let (_, flat) = find("vertical-plane", "horizontal");
        let flat = flat.sweep(&part, &[0, 1, 2]).unwrap();
        assert_eq!(flat.base.env.plane, Plane::Horizontal);
        assert_eq!(flat.base.env.torque_limits, [12.0, 5.0, 1.5]);
        // Twice the budget.
        let (_, twice) = find("longer-budget", "twice");
        let longer = twice.sweep(&part, &[0, 1, 2]).unwrap();
        assert_eq!(longer.base.train.steps, 2 * part.base.train.steps);
        assert_eq!(longer.trials().unwrap().len(), 3 * 3);
        // A PlaNet arm: a model per seed and its baseline evaluation.
        let (_, ratio) = find("planet-updates", "ratio-0.5");
        let planet = ratio.sweep(&part_sweep(Algo::Planet), &[0, 1, 2, 3, 4]);
        let planet = planet.unwrap();
        assert_eq!(planet.base.planet.train.update_to_data_ratio, 0.5);
        assert_eq!(planet.trials().unwrap().len(), 3 * 2);
        // Duration's three weights and the baseline with twice the torque: 12 trials, and the
        // damping's cap on each joint's speed (limit / damping) doubles from 6 / 1.5 = 3 / 0.75
        // = 1 / 0.25 = 4 rad/s to 8.
        let (_, torque) = find("top-speed", "twice-torque");
        let faster = torque.sweep(&part, &[0, 1, 2, 3, 4]).unwrap();
        assert_eq!(faster.trials().unwrap().len(), 3 * (1 + 3));
        assert_eq!(faster.weights, [0.01, 0.1, 0.5]);
        let caps: Vec<f64> = (0..3)
            .map(|j| faster.base.env.torque_limits[j] / faster.base.env.joint_damping[j])
            .collect();
        assert_eq!(caps, [8.0, 8.0, 8.0]);
        let mut rest = faster.base.clone();
        rest.env.torque_limits = part.base.env.torque_limits;
        assert_eq!(rest, part.base, "nothing else changes");
        // Fewer seeds than three: all of them.
        assert_eq!(flat_seeds(&part, &[0, 1]), [0, 1]);
    }

    fn flat_seeds(part: &SweepSpec, seeds: &[u64]) -> Vec<u64> {
        find("both-reach", "armprior")
            .1
            .sweep(part, seeds)
            .unwrap()
            .seeds
    }

    #[test]
    fn an_overlays_changes_are_named_by_their_dotted_fields() {
        assert_eq!(
            changes(VERTICAL),
            [
                "env.plane = \"vertical\"",
                "env.torque_limits = [12.0, 5.0, 1.5]"
            ]
        );
        assert!(changes("").is_empty());
    }

    #[test]
    fn every_arm_has_a_unique_folder_and_every_overlay_reads() {
        let mut labels = Vec::new();
        for e in &EXPERIMENTS {
            for a in e.arms {
                labels.push(a.label(e));
                let algo = match a.from.1 {
                    Half::ModelFree => Algo::Sac,
                    _ => Algo::Planet,
                };
                a.sweep(&part_sweep(algo), &[0, 1, 2])
                    .unwrap()
                    .validate()
                    .unwrap_or_else(|err| panic!("{}: {err:#}", a.label(e)));
            }
        }
        let mut unique = labels.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), labels.len(), "{labels:?}");
    }

    const EPISODES: &str = "agent,episode,target_x,target_y,success,steps,return,\
        normalised_duration,distance_to_direct_path,normalised_path_length,velocity_variation,\
        velocity_peaks,jerk_variation,spectral_arc_length,joint_variation,control_mean,\
        control_variation\n\
        sac (energy=0.1),0,0.1,0.5,true,30,1,2.5,0.01,1,0.1,1,5,1.6,0.3,0.2,0.05\n\
        sac (energy=0.1),1,0.2,0.5,false,75,0.5,8,0.02,1.1,0.2,2,6,1.7,0.4,0.3,0.06\n\
        random,0,0.1,0.5,false,75,0,7,0.2,4,0.4,20,7000,3.3,3.6,0.9,1.3\n\
        sac (energy=0.1),2,0.3,0.5,true,40,1,3,,1,0.1,1,5,1.6,0.3,0.2,0.05\n";

    #[test]
    fn episodes_are_the_trained_agents_rows_in_order_with_empty_cells_absent() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("episodes.csv");
        std::fs::write(&path, EPISODES).unwrap();
        let rows = read_episodes(&path).unwrap();
        assert_eq!(rows.len(), 3, "the random policy's row is left out");
        let d = duration_metric();
        assert_eq!(
            rows.iter()
                .map(|r| (r.success, r.metrics[d]))
                .collect::<Vec<_>>(),
            [(true, Some(2.5)), (false, Some(8.0)), (true, Some(3.0))]
        );
        let direct = METRIC_NAMES
            .iter()
            .position(|m| *m == "distance_to_direct_path")
            .unwrap();
        assert_eq!(rows[2].metrics[direct], None);
        // A cell that is not a number is refused with its row.
        std::fs::write(&path, EPISODES.replace("2.5", "fast")).unwrap();
        let err = format!("{:#}", read_episodes(&path).unwrap_err());
        assert!(err.contains("row 1") && err.contains("\"fast\""), "{err}");
    }

    fn finished(cost: &str, seed: u64) -> Finished {
        let row = Row {
            agent: cost.into(),
            episodes: 3,
            success_rate: Some(1.0),
            metrics: MetricTable([Some(Stat::exact(1.0)); 10]),
        };
        Finished {
            trial: Trial {
                id: format!("{cost}-seed{seed}"),
                kind: TrialKind::Train,
                cost: cost.into(),
                weight: Some(TABLE_WEIGHT),
                seed,
                config: Config::default(),
            },
            row,
            random: None,
            solved_at: None,
            env_steps: None,
            wall_seconds: None,
            curve: Vec::new(),
        }
    }

    /// Episodes with these (success, normalised duration).
    fn episodes(rows: &[(bool, f64)]) -> Vec<EpisodeRow> {
        rows.iter()
            .map(|&(success, duration)| {
                let mut metrics = vec![None; METRIC_NAMES.len()];
                metrics[duration_metric()] = Some(duration);
                EpisodeRow { success, metrics }
            })
            .collect()
    }

    #[test]
    fn targets_both_reach_pair_episodes_by_number_and_skip_a_seed_without_a_file() {
        let mut arm = ArmData {
            finished: vec![
                finished("energy", 0),
                finished("duration", 0),
                finished("energy", 1),
                finished("duration", 1),
                finished("energy", 2),
            ],
            episodes: BTreeMap::new(),
            progress: (5, 6),
            records: Vec::new(),
        };
        // Seed 0: both reach episodes 0 and 2 (energy misses 1, duration misses 3), so
        // energy's mean is (2 + 4) / 2 = 3 and duration's (1 + 3) / 2 = 2.
        arm.episodes.insert(
            "energy-seed0".into(),
            episodes(&[(true, 2.0), (false, 9.0), (true, 4.0), (true, 6.0)]),
        );
        arm.episodes.insert(
            "duration-seed0".into(),
            episodes(&[(true, 1.0), (true, 1.5), (true, 3.0), (false, 8.0)]),
        );
        // Seed 1: no target in common; seed 2: duration never finished.
        arm.episodes.insert(
            "energy-seed1".into(),
            episodes(&[(true, 2.0), (false, 9.0)]),
        );
        arm.episodes.insert(
            "duration-seed1".into(),
            episodes(&[(false, 8.0), (true, 1.0)]),
        );
        arm.episodes
            .insert("energy-seed2".into(), episodes(&[(true, 2.0)]));
        let (energy, duration, common) =
            on_targets_both_reach(&arm, "energy", "duration", TABLE_WEIGHT, duration_metric());
        assert_eq!(energy, BTreeMap::from([(0, 3.0)]));
        assert_eq!(duration, BTreeMap::from([(0, 2.0)]));
        assert_eq!(common, BTreeMap::from([(0, 2)]));
    }

    /// Three finished trials, seeds 0, 1 and 2, whose grid means are all 1 but `metric`'s: its
    /// `mean` and each seed off it by -0.01, 0, +0.01.
    fn series(cost: &str, weight: Option<f64>, metric: usize, mean: f64) -> Vec<Finished> {
        (0..3)
            .map(|s| {
                let mut f = finished(cost, s);
                f.trial.weight = weight;
                f.row.metrics.0[metric] = Some(Stat::exact(mean + 0.01 * (s as f64 - 1.0)));
                f
            })
            .collect()
    }

    #[test]
    fn top_speed_tests_durations_weights_at_both_limits_and_its_premise() {
        // Normalised duration by seed 0, 1, 2.
        let series = |cost: &str, weight: Option<f64>, mean: f64| {
            series(cost, weight, duration_metric(), mean)
        };
        // The default limits: flat past 0.01 (0.80, 0.84, 0.83), as the reproduction found.
        let part: Vec<Finished> = [
            series("none", None, 0.87),
            series("duration", Some(0.01), 0.80),
            series("duration", Some(0.1), 0.84),
            series("duration", Some(0.5), 0.83),
        ]
        .concat();
        // Twice the torque: quicker, and falling with the weight.
        let twice: Vec<Finished> = [
            series("none", None, 0.70),
            series("duration", Some(0.01), 0.68),
            series("duration", Some(0.1), 0.60),
            series("duration", Some(0.5), 0.50),
        ]
        .concat();
        let bootstrap = Bootstrap::default();
        let mut e = Evidence {
            bootstrap: &bootstrap,
            parts: BTreeMap::from([((Setting::Armprior, Half::ModelFree.dir_name()), &part[..])]),
            arms: BTreeMap::new(),
        };
        e.arms.insert(
            "why/top-speed/twice-torque".into(),
            ArmData {
                finished: twice,
                episodes: BTreeMap::new(),
                progress: (12, 12),
                records: Vec::new(),
            },
        );
        let lines = top_speed(&e);
        let verdicts: Vec<(&str, bool)> = lines
            .iter()
            .map(|l| (l.case.as_str(), l.verdict == Verdict::Holds))
            .collect();
        assert_eq!(
            verdicts,
            [
                (
                    "armprior's setting, the default limits (the reproduction's trials)",
                    false
                ),
                ("armprior's setting, twice the torque limits", true),
                ("armprior's setting, twice the torque limits", true),
                ("twice against the default limits", true),
            ]
        );
        // Every seed's 0.5 - 0.01 is -0.18 exactly: the interval is that one point.
        assert!(lines[1]
            .numbers
            .contains("w = 0.01: 0.680, w = 0.1: 0.600, w = 0.5: 0.500"));
        assert!(
            lines[3].numbers.starts_with("0.700 against 0.870"),
            "{}",
            lines[3].numbers
        );
    }

    #[test]
    fn rougher_planner_tests_its_premise_and_negates_smoother() {
        // Joint variation by seed 0, 1, 2.
        let joint = own_metric("continuity").unwrap();
        let series = |cost: &str, weight: Option<f64>, mean: f64| series(cost, weight, joint, mean);
        let w = Some(TABLE_WEIGHT);
        // The paper's setting: the planner ends rougher (1.9 against 1.7); armprior's: it ends
        // smoother on every seed (1.1 against 1.2, every seed 0.1 lower).
        let paper_free = [series("none", None, 1.6), series("continuity", w, 1.7)].concat();
        let paper_based = [series("none", None, 2.0), series("continuity", w, 1.9)].concat();
        let ours_free = [series("none", None, 1.6), series("continuity", w, 1.2)].concat();
        let ours_based = [series("none", None, 2.5), series("continuity", w, 1.1)].concat();
        let bootstrap = Bootstrap::default();
        let free = Half::ModelFree.dir_name();
        let based = Half::ModelBased.dir_name();
        let e = Evidence {
            bootstrap: &bootstrap,
            parts: BTreeMap::from([
                ((Setting::Paper, free), &paper_free[..]),
                ((Setting::Paper, based), &paper_based[..]),
                ((Setting::Armprior, free), &ours_free[..]),
                ((Setting::Armprior, based), &ours_based[..]),
            ]),
            arms: BTreeMap::new(),
        };
        let verdicts: Vec<Verdict> = rougher_planner(&e).into_iter().map(|l| l.verdict).collect();
        assert_eq!(
            verdicts,
            [
                Verdict::Holds, // 1.6 below 2.0
                Verdict::Holds, // 1.9 - 1.7 = +0.2: not smoother
                Verdict::Holds, // 1.6 below 2.5
                Verdict::Fails, // 1.1 - 1.2 = -0.1 on every seed: smoother
            ]
        );
        // Without the planning half there is no interval, and no verdict either way.
        let e = Evidence {
            parts: BTreeMap::from([((Setting::Paper, free), &paper_free[..])]),
            ..e
        };
        assert!(matches!(
            rougher_planner(&e)[1].verdict,
            Verdict::Untested(_)
        ));
    }

    /// An arm of these trials, each finished with `wall_seconds` and run from `started` to
    /// `ended` (hh:mm on one day).
    fn arm_of(trials: &[(&str, &str, &str)], planned: usize) -> ArmData {
        let finished = trials
            .iter()
            .map(|&(id, started, ended)| {
                let mut f = finished("none", 0);
                f.trial.id = id.into();
                let minutes = |t: &str| {
                    let (h, m) = t.split_once(':').unwrap();
                    h.parse::<f64>().unwrap() * 60.0 + m.parse::<f64>().unwrap()
                };
                f.wall_seconds = Some(60.0 * (minutes(ended) - minutes(started)));
                f
            })
            .collect();
        let records = trials
            .iter()
            .map(|&(id, started, ended)| Record {
                id: id.into(),
                state: State::Done,
                attempts: 1,
                started: format!("2026-12-24T{started}:00Z"),
                ended: format!("2026-12-24T{ended}:00Z"),
                reason: String::new(),
                requeues: 0,
            })
            .collect();
        ArmData {
            finished,
            episodes: BTreeMap::new(),
            progress: (trials.len(), planned),
            records,
        }
    }

    #[test]
    fn the_experiments_section_gives_each_arms_wall_time_and_all_arms_union() {
        // planet-updates: two models side by side, 10:00-11:00 each: 120 min of trial time,
        // 60 of wall time. continuity-scale: one trial 10:30-11:30 (60 and 60), one of its
        // three still to run. Together 180 min of trial time, 10:00-11:30: 90 of wall time.
        let bootstrap = Bootstrap::default();
        let mut e = Evidence {
            bootstrap: &bootstrap,
            parts: BTreeMap::new(),
            arms: BTreeMap::new(),
        };
        e.arms.insert(
            "why/planet-updates/ratio-0.5".into(),
            arm_of(&[("m0", "10:00", "11:00"), ("m1", "10:00", "11:00")], 2),
        );
        e.arms.insert(
            "why/continuity-scale/joint-scale".into(),
            arm_of(&[("c0", "10:30", "11:30")], 3),
        );
        let mut md = String::new();
        section(&mut md, &e);
        for text in [
            "\nThe experiments' trials: 3 of 5 done, 180 min of trial time, 90 min of wall time.\n",
            ": 2 of 2 trials done, 120 min of trial time, 60 min of wall time.\n",
            ": 1 of 3 trials done, 60 min of trial time, 60 min of wall time.\n",
        ] {
            assert!(md.contains(text), "no {text:?} in:\n{md}");
        }
        // Before any trial has ended an arm shows no wall time.
        e.arms
            .insert("why/continuity-scale/joint-scale".into(), arm_of(&[], 3));
        let mut md = String::new();
        section(&mut md, &e);
        assert!(
            md.contains(": 0 of 3 trials done, 0 min of trial time.\n"),
            "{md}"
        );
    }
}
