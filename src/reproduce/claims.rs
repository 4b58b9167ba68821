//! The paper's claims, each tested on the reproduction's trials with its uncertainty over
//! seeds: one function per claim, each giving one [`Line`] per case (a cost, a pair of agents).
//!
//! Every number a claim rests on is a seed's grid mean (one trained agent, or one model
//! planning with one cost). Its interval is a percentile bootstrap over seeds: resample the
//! seeds with replacement, take each agent's mean over the resampled seeds, compute the
//! claim's statistic (a difference of means, a ratio), repeat. The seed is the unit resampled
//! for every agent at once, because two agents with the same seed share their initial weights
//! and evaluation episodes (and, at decision time, the very model they plan with); only seeds
//! present for every agent of a claim count. With three seeds a resample is one of ten
//! multisets, so the intervals are coarse: a claim "holds" only when its whole interval lies
//! on the claimed side. Every metric of Table 1 is better lower (SPARC is reported as a
//! positive arc length, shorter is smoother).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use armprior_common::scorecard::{Row, METRIC_HEADINGS};
use armprior_common::{COST_NAMES, METRIC_NAMES};
use rand::{Rng as _, SeedableRng as _};

use super::{Bootstrap, TABLE_WEIGHT};
use crate::sweep::results::Finished;

/// The success rate at which an agent counts as having learned the task.
const SUCCESSFUL: f64 = 0.95;

/// The metric each cost is meant to lower (docs/task.md): duration the time per unit of
/// distance, energy the actions' size, directness the distance to the straight path,
/// smoothness the change in hand velocity, continuity the change in joint velocity.
pub fn own_metric(cost: &str) -> Option<usize> {
    let name = match cost {
        "duration" => "normalised_duration",
        "energy" => "control_mean",
        "directness" => "distance_to_direct_path",
        "smoothness" => "velocity_variation",
        "continuity" => "joint_variation",
        _ => return None,
    };
    METRIC_NAMES.iter().position(|n| *n == name)
}

/// An interval: the statistic on every seed, and its bootstrap percentiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub lo: f64,
    pub hi: f64,
    /// Seeds it rests on.
    pub seeds: usize,
}

impl Interval {
    pub(super) fn text(&self) -> String {
        format!("{:+.3} [{:+.3}, {:+.3}]", self.estimate, self.lo, self.hi)
    }
}

/// The percentile bootstrap of `stat` over seeds. `groups[g][i]` is agent g's value on the
/// i-th seed (every group has the same seeds, in the same order); `stat` takes each group's
/// mean over a resample of the seeds. `None` for fewer than two seeds: nothing to resample.
pub fn interval(
    settings: &Bootstrap,
    groups: &[Vec<f64>],
    stat: impl Fn(&[f64]) -> f64,
) -> Option<Interval> {
    let n = groups.first()?.len();
    if n < 2 || groups.iter().any(|g| g.len() != n) {
        return None;
    }
    let means = |picks: &[usize]| -> Vec<f64> {
        groups
            .iter()
            .map(|g| picks.iter().map(|&i| g[i]).sum::<f64>() / picks.len() as f64)
            .collect()
    };
    let all: Vec<usize> = (0..n).collect();
    let estimate = stat(&means(&all));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed);
    let mut picks = vec![0; n];
    let mut stats: Vec<f64> = (0..settings.resamples)
        .map(|_| {
            for p in &mut picks {
                *p = rng.random_range(0..n);
            }
            stat(&means(&picks))
        })
        .collect();
    stats.sort_by(f64::total_cmp);
    let tail = (1.0 - settings.confidence) / 2.0;
    Some(Interval {
        estimate,
        lo: quantile(&stats, tail),
        hi: quantile(&stats, 1.0 - tail),
        seeds: n,
    })
}

/// The `p`-quantile of sorted `values`, interpolated linearly between order statistics
/// (Hyndman and Fan's type 7, numpy's default).
fn quantile(sorted: &[f64], p: f64) -> f64 {
    let position = p * (sorted.len() - 1) as f64;
    let (below, frac) = (position.floor() as usize, position.fract());
    match sorted.get(below + 1) {
        Some(above) => sorted[below] + frac * (above - sorted[below]),
        None => sorted[below],
    }
}

/// Whether a claim holds here.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    Holds,
    Fails,
    /// Not tested, and why (a missing trial, one seed).
    Untested(String),
}

impl Verdict {
    pub fn text(&self) -> String {
        match self {
            Self::Holds => "**yes**".into(),
            Self::Fails => "**no**".into(),
            Self::Untested(why) => format!("not tested ({why})"),
        }
    }

    /// Holds when `held`, else fails.
    pub(super) fn of(held: bool) -> Self {
        if held {
            Self::Holds
        } else {
            Self::Fails
        }
    }
}

/// One row of the claims table: a claim for one case (a cost, a metric), its verdict and the
/// numbers behind it. (claim, case) names the row in every setting, so two settings' tables
/// line up.
#[derive(Debug, Clone)]
pub struct Line {
    pub claim: &'static str,
    pub case: String,
    pub verdict: Verdict,
    pub numbers: String,
}

impl Line {
    /// Its row of a `| claim | case | holds here | numbers |` table, with its newline.
    pub fn row(&self) -> String {
        format!(
            "| {} | {} | {} | {} |\n",
            self.claim,
            self.case,
            self.verdict.text(),
            self.numbers
        )
    }
}

/// One sweep's finished trials, by (cost, weight) and seed.
pub struct Trials<'a> {
    by: BTreeMap<(String, Option<u64>), BTreeMap<u64, &'a Row>>,
}

/// A weight as a map key (weights are short decimals, so their bits are exact enough).
fn key(weight: Option<f64>) -> Option<u64> {
    weight.map(f64::to_bits)
}

impl<'a> Trials<'a> {
    pub fn new(finished: &'a [Finished]) -> Self {
        Self::of(
            finished
                .iter()
                .map(|f| (f.trial.cost.as_str(), f.trial.weight, f.trial.seed, &f.row)),
        )
    }

    /// From (cost, weight, seed, row) of each trial.
    pub fn of<'b>(rows: impl Iterator<Item = (&'b str, Option<f64>, u64, &'a Row)>) -> Self {
        let mut by: BTreeMap<_, BTreeMap<u64, &Row>> = BTreeMap::new();
        for (cost, weight, seed, row) in rows {
            by.entry((cost.to_owned(), key(weight)))
                .or_default()
                .insert(seed, row);
        }
        Self { by }
    }

    /// A cost at a weight, or the baseline (`none`, no weight): each seed's row.
    pub fn rows(&self, cost: &str, weight: Option<f64>) -> Vec<(u64, &'a Row)> {
        self.by
            .get(&(cost.to_owned(), key(weight)))
            .map(|m| m.iter().map(|(s, r)| (*s, *r)).collect())
            .unwrap_or_default()
    }

    /// Each seed's grid mean of metric `metric` (an index into [`METRIC_NAMES`]).
    pub(super) fn metric(
        &self,
        cost: &str,
        weight: Option<f64>,
        metric: usize,
    ) -> BTreeMap<u64, f64> {
        self.rows(cost, weight)
            .into_iter()
            .filter_map(|(s, r)| Some((s, r.metrics.0[metric]?.mean)))
            .collect()
    }

    pub(super) fn success(&self, cost: &str, weight: Option<f64>) -> BTreeMap<u64, f64> {
        self.rows(cost, weight)
            .into_iter()
            .filter_map(|(s, r)| Some((s, r.success_rate?)))
            .collect()
    }
}

/// The values of every series on the seeds they all have.
fn aligned(series: &[&BTreeMap<u64, f64>]) -> Vec<Vec<f64>> {
    let common: Vec<u64> = series
        .first()
        .map(|first| {
            first
                .keys()
                .filter(|s| series.iter().all(|m| m.contains_key(s)))
                .copied()
                .collect()
        })
        .unwrap_or_default();
    series
        .iter()
        .map(|m| common.iter().map(|s| m[s]).collect())
        .collect()
}

fn mean(values: &BTreeMap<u64, f64>) -> f64 {
    values.values().sum::<f64>() / values.len() as f64
}

/// Why a comparison has no interval.
fn untested(groups: &[Vec<f64>]) -> Verdict {
    match groups.first().map_or(0, Vec::len) {
        0 => Verdict::Untested("a trial is missing".into()),
        1 => Verdict::Untested("one seed in common; an interval needs two".into()),
        _ => Verdict::Untested("no metric that both have on two seeds".into()),
    }
}

/// What the claims are tested on: both halves of one setting, and the weights its model-free
/// sweep tried (any number, in increasing order).
pub struct Evidence<'a> {
    pub free: Trials<'a>,
    pub based: Trials<'a>,
    pub weights: Vec<f64>,
}

/// Every claim the paper makes, in the report's order.
pub fn claims(settings: &Bootstrap, e: &Evidence) -> Vec<Line> {
    let mut lines = learns_the_task(&e.free, &e.weights);
    lines.extend(own_metric_improves(
        settings,
        OWN_METRIC_MODEL_FREE,
        "model-free",
        &e.free,
    ));
    lines.extend(improves_all_metrics(settings, &e.free));
    lines.push(energy_beats_duration(settings, &e.free));
    lines.extend(grows_with_the_weight(settings, &e.free, &e.weights));
    lines.extend(decision_time_own_metric(settings, "model-based", &e.based));
    lines.extend(decision_time_less_than_model_free(
        settings, &e.free, &e.based,
    ));
    lines.push(duration_at_decision_time_changes_nothing(
        settings,
        "model-based",
        &e.based,
    ));
    lines
}

/// The claims at decision time alone, for a planner run on a subset (the paper's CEM): its
/// own-metric claim and the duration claim.
pub fn decision_time_claims(settings: &Bootstrap, part: &str, based: &Trials) -> Vec<Line> {
    let mut lines = decision_time_own_metric(settings, part, based);
    lines.push(duration_at_decision_time_changes_nothing(
        settings, part, based,
    ));
    lines
}

const OWN_METRIC_MODEL_FREE: &str =
    "every cost agent improves its own metric over the baseline (w = 0.1)";

/// Section 3.2, "all agents learned successful policies": every seed of each cost at each
/// weight at >= 95% grid success.
pub fn learns_the_task(free: &Trials, weights: &[f64]) -> Vec<Line> {
    COST_NAMES
        .iter()
        .map(|cost| {
            let rates: Vec<(f64, BTreeMap<u64, f64>)> = weights
                .iter()
                .map(|&weight| (weight, free.success(cost, Some(weight))))
                .collect();
            let verdict = if rates.is_empty() || rates.iter().any(|(_, r)| r.is_empty()) {
                Verdict::Untested("a trial is missing".into())
            } else {
                Verdict::of(
                    rates
                        .iter()
                        .all(|(_, r)| r.values().all(|&s| s >= SUCCESSFUL)),
                )
            };
            let numbers = rates
                .iter()
                .map(|(weight, r)| {
                    let seeds: Vec<String> =
                        r.values().map(|s| format!("{:.0}%", 100.0 * s)).collect();
                    format!("w = {weight}: {}", seeds.join(", "))
                })
                .collect::<Vec<_>>()
                .join("; ");
            Line {
                claim: "every cost agent learns the task (>= 95% on every seed) at every weight",
                case: format!("model-free {cost}"),
                verdict,
                numbers,
            }
        })
        .collect()
}

/// Per cost at the table's weight: the cost lowers its own metric against the baseline
/// ("some agents outperformed others on their corresponding metrics", 3.2; at decision
/// time, 3.3).
pub fn own_metric_improves(
    settings: &Bootstrap,
    claim: &'static str,
    part: &str,
    trials: &Trials,
) -> Vec<Line> {
    COST_NAMES
        .iter()
        .map(|cost| {
            let m = own_metric(cost).expect("every cost has its metric");
            lower(
                settings,
                claim,
                format!("{part} {cost}: {}", METRIC_HEADINGS[m]),
                &trials.metric("none", None, m),
                &trials.metric(cost, Some(TABLE_WEIGHT), m),
            )
        })
        .collect()
}

/// Section 3.3: "every cost added in the planner shows improvement over the baseline on the
/// metrics related to the cost it is optimising".
pub fn decision_time_own_metric(settings: &Bootstrap, part: &str, based: &Trials) -> Vec<Line> {
    own_metric_improves(
        settings,
        "decision-time costs improve their own metric over the planning baseline (w = 0.1)",
        part,
        based,
    )
}

/// Section 3.2: "all agents trained with additive costs improve over the baseline on all
/// performance measures".
pub fn improves_all_metrics(settings: &Bootstrap, free: &Trials) -> Vec<Line> {
    let w = Some(TABLE_WEIGHT);
    COST_NAMES
        .iter()
        .map(|cost| {
            let (mut improved, mut not, mut skipped) = (Vec::new(), Vec::new(), Vec::new());
            for (m, heading) in METRIC_HEADINGS.iter().enumerate() {
                let groups = aligned(&[&free.metric("none", None, m), &free.metric(cost, w, m)]);
                match interval(settings, &groups, |g| g[1] - g[0]) {
                    Some(iv) if iv.hi < 0.0 => improved.push(*heading),
                    Some(iv) => not.push(format!("{heading} {}", iv.text())),
                    // A metric that fewer than two seeds of both agents have (velocity peaks
                    // of an agent that never moved, say).
                    None => skipped.push(*heading),
                }
            }
            let compared = improved.len() + not.len();
            let verdict = if compared == 0 {
                untested(&aligned(&[
                    &free.success("none", None),
                    &free.success(cost, w),
                ]))
            } else {
                Verdict::of(not.is_empty())
            };
            let mut numbers = if compared == 0 {
                String::new()
            } else if not.is_empty() {
                format!("improves all {compared} metrics")
            } else {
                format!(
                    "improves {} of {compared} metrics; not: {}",
                    improved.len(),
                    not.join("; ")
                )
            };
            if !skipped.is_empty() && compared > 0 {
                let _ = write!(
                    numbers,
                    " ({} not compared: too few seeds have it)",
                    skipped.join(", ")
                );
            }
            Line {
                claim: "every cost agent improves over the baseline on all metrics (w = 0.1)",
                case: format!("model-free {cost}"),
                verdict,
                numbers,
            }
        })
        .collect()
}

/// Section 3.2: "the agents trained to minimise the energy ... outperformed the
/// duration-cost agent on the normalised duration metric".
pub fn energy_beats_duration(settings: &Bootstrap, free: &Trials) -> Line {
    let w = Some(TABLE_WEIGHT);
    let duration = own_metric("duration").expect("duration's metric");
    lower(
        settings,
        "the energy agent beats the duration agent on normalised duration (w = 0.1)",
        "model-free energy against duration".into(),
        &free.metric("duration", w, duration),
        &free.metric("energy", w, duration),
    )
}

/// Section 3.2: "the effects of the costs proportional to their weights": the own metric's
/// seed mean falls from each weight to the next, and the interval of (largest weight) -
/// (smallest weight) lies below 0. Needs two weights at least.
pub fn grows_with_the_weight(settings: &Bootstrap, free: &Trials, weights: &[f64]) -> Vec<Line> {
    COST_NAMES
        .iter()
        .map(|cost| grows_for(settings, free, weights, cost))
        .collect()
}

pub(super) const GROWS: &str =
    "the effect grows with the weight (own metric falls from each weight to the next)";

/// [`grows_with_the_weight`] for one cost.
pub(super) fn grows_for(settings: &Bootstrap, free: &Trials, weights: &[f64], cost: &str) -> Line {
    let claim = GROWS;
    let m = own_metric(cost).expect("every cost has its metric");
    let case = format!("model-free {cost}: {}", METRIC_HEADINGS[m]);
    let (Some(&first), Some(&last)) = (weights.first(), weights.last()) else {
        return Line {
            claim,
            case,
            verdict: Verdict::Untested("no weights".into()),
            numbers: String::new(),
        };
    };
    if weights.len() < 2 {
        return Line {
            claim,
            case,
            verdict: Verdict::Untested("one weight; the claim compares two".into()),
            numbers: String::new(),
        };
    }
    let at: Vec<BTreeMap<u64, f64>> = weights
        .iter()
        .map(|&weight| free.metric(cost, Some(weight), m))
        .collect();
    let groups = aligned(&[&at[0], &at[at.len() - 1]]);
    match interval(settings, &groups, |g| g[1] - g[0]) {
        Some(iv) if at.iter().all(|a| !a.is_empty()) => {
            let means: Vec<f64> = at.iter().map(mean).collect();
            let monotone = means.windows(2).all(|p| p[1] < p[0]);
            Line {
                claim,
                case,
                verdict: Verdict::of(monotone && iv.hi < 0.0),
                numbers: format!(
                    "{}; {last} - {first}: {} ({} seeds)",
                    weights
                        .iter()
                        .zip(&means)
                        .map(|(w, m)| format!("w = {w}: {m:.3}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    iv.text(),
                    iv.seeds
                ),
            }
        }
        Some(_) => Line {
            claim,
            case,
            verdict: Verdict::Untested("a trial is missing".into()),
            numbers: String::new(),
        },
        None => Line {
            claim,
            case,
            verdict: untested(&groups),
            numbers: String::new(),
        },
    }
}

/// Section 3.3: "the effects of the costs are less pronounced than with model-free
/// integration": the model-free gain (baseline - agent) / baseline of the own metric minus the
/// model-based gain, above 0.
pub fn decision_time_less_than_model_free(
    settings: &Bootstrap,
    free: &Trials,
    based: &Trials,
) -> Vec<Line> {
    let w = Some(TABLE_WEIGHT);
    let claim = "decision-time costs improve their own metric less than model-free ones (w = 0.1)";
    COST_NAMES
        .iter()
        .map(|cost| {
            let m = own_metric(cost).expect("every cost has its metric");
            let series = [
                free.metric("none", None, m),
                free.metric(cost, w, m),
                based.metric("none", None, m),
                based.metric(cost, w, m),
            ];
            let groups = aligned(&series.iter().collect::<Vec<_>>());
            let gain = |base: f64, agent: f64| (base - agent) / base;
            let case = format!("{cost}: {}", METRIC_HEADINGS[m]);
            if groups[0].iter().chain(&groups[2]).any(|b| b.abs() < 1e-12) {
                return Line {
                    claim,
                    case,
                    verdict: Verdict::Untested("a baseline of 0".into()),
                    numbers: String::new(),
                };
            }
            match interval(settings, &groups, |g| gain(g[0], g[1]) - gain(g[2], g[3])) {
                Some(iv) => {
                    let means: Vec<f64> = groups
                        .iter()
                        .map(|g| g.iter().sum::<f64>() / g.len() as f64)
                        .collect();
                    Line {
                        claim,
                        case,
                        verdict: Verdict::of(iv.lo > 0.0),
                        numbers: format!(
                            "gain model-free {:.0}%, model-based {:.0}%; difference of gains {} \
                             ({} seeds)",
                            100.0 * gain(means[0], means[1]),
                            100.0 * gain(means[2], means[3]),
                            iv.text(),
                            iv.seeds
                        ),
                    }
                }
                None => Line {
                    claim,
                    case,
                    verdict: untested(&groups),
                    numbers: String::new(),
                },
            }
        })
        .collect()
}

/// Section 3.3: "planning with the duration cost results in exactly the same trajectories
/// and same performance as the baseline": every metric's difference has an interval holding
/// 0; the numbers say on how many seeds the scores are identical.
pub fn duration_at_decision_time_changes_nothing(
    settings: &Bootstrap,
    part: &str,
    based: &Trials,
) -> Line {
    let w = Some(TABLE_WEIGHT);
    let mut widest: Option<(f64, usize, Interval)> = None;
    let mut moved = false;
    for m in 0..METRIC_NAMES.len() {
        let groups = aligned(&[
            &based.metric("none", None, m),
            &based.metric("duration", w, m),
        ]);
        // Metrics too few seeds have are left out, as above.
        if let Some(iv) = interval(settings, &groups, |g| g[1] - g[0]) {
            moved |= !(iv.lo <= 0.0 && 0.0 <= iv.hi);
            if widest.is_none_or(|(d, _, _)| iv.estimate.abs() > d) {
                widest = Some((iv.estimate.abs(), m, iv));
            }
        }
    }
    let base_rows = based.rows("none", None);
    let (mut identical, mut seeds) = (0, 0);
    for (seed, row) in based.rows("duration", w) {
        if let Some((_, base)) = base_rows.iter().find(|(s, _)| *s == seed) {
            seeds += 1;
            identical += usize::from(row.metrics == base.metrics);
        }
    }
    let verdict = match widest {
        Some(_) => Verdict::of(!moved),
        None => untested(&aligned(&[
            &based.success("none", None),
            &based.success("duration", w),
        ])),
    };
    Line {
        claim:
            "the duration cost at decision time changes nothing (every metric's interval holds 0)",
        case: format!("{part} duration"),
        verdict,
        numbers: match widest {
            Some((_, m, iv)) => format!(
                "the same scores as the baseline on {identical} of {seeds} seeds; largest \
                 change {}: {}",
                METRIC_HEADINGS[m],
                iv.text()
            ),
            None if seeds > 0 => {
                format!("the same scores as the baseline on {identical} of {seeds} seeds")
            }
            None => String::new(),
        },
    }
}

/// "`agent` is lower than `baseline`": holds when the whole interval of agent - baseline is
/// below zero.
pub(super) fn lower(
    settings: &Bootstrap,
    claim: &'static str,
    case: String,
    baseline: &BTreeMap<u64, f64>,
    agent: &BTreeMap<u64, f64>,
) -> Line {
    let groups = aligned(&[baseline, agent]);
    match interval(settings, &groups, |g| g[1] - g[0]) {
        Some(iv) => Line {
            claim,
            case,
            verdict: Verdict::of(iv.hi < 0.0),
            numbers: format!(
                "{:.3} against {:.3}: {} ({} seeds)",
                mean(agent),
                mean(baseline),
                iv.text(),
                iv.seeds
            ),
        },
        None => Line {
            claim,
            case,
            verdict: untested(&groups),
            // One seed in common: its numbers, with no interval.
            numbers: if groups[0].len() == 1 {
                format!("{:.3} against {:.3} (one seed)", groups[1][0], groups[0][0])
            } else {
                String::new()
            },
        },
    }
}

#[cfg(test)]
mod tests {
    use armprior_common::scorecard::{MetricTable, Stat};

    use super::*;

    fn settings() -> Bootstrap {
        Bootstrap::default()
    }

    #[test]
    fn a_constant_difference_has_an_interval_of_one_point() {
        // Every seed 1 lower: any resample's difference of means is exactly -1.
        let groups = vec![vec![3.0, 5.0, 4.0], vec![2.0, 4.0, 3.0]];
        let iv = interval(&settings(), &groups, |m| m[1] - m[0]).unwrap();
        // Up to the rounding of a mean of thirds.
        for bound in [iv.estimate, iv.lo, iv.hi] {
            assert!((bound + 1.0).abs() < 1e-12, "{iv:?}");
        }
        assert_eq!(iv.seeds, 3);
    }

    #[test]
    fn two_seeds_resample_to_the_binomial_mixture() {
        // Seeds 0 and 2: a resample's mean is 0 (both picks seed 0, p = 1/4), 1 (p = 1/2) or
        // 2 (p = 1/4). The 2.5% and 97.5% quantiles of that are 0 and 2, the median 1.
        let groups = vec![vec![0.0, 2.0]];
        let iv = interval(&settings(), &groups, |m| m[0]).unwrap();
        assert_eq!((iv.estimate, iv.lo, iv.hi), (1.0, 0.0, 2.0));
        // At 40% confidence the 30% and 70% quantiles both fall on the middle mass, 1.
        let narrow = Bootstrap {
            confidence: 0.4,
            ..settings()
        };
        let iv = interval(&narrow, &groups, |m| m[0]).unwrap();
        assert_eq!((iv.lo, iv.hi), (1.0, 1.0));
    }

    #[test]
    fn one_seed_or_ragged_groups_have_no_interval() {
        assert!(interval(&settings(), &[vec![1.0]], |m| m[0]).is_none());
        assert!(interval(&settings(), &[vec![1.0, 2.0], vec![1.0]], |m| m[0]).is_none());
        assert!(interval(&settings(), &[], |m| m[0]).is_none());
    }

    #[test]
    fn quantiles_interpolate_between_order_statistics() {
        // 0, 10, 20, 30: p = 0.5 sits at position 1.5, halfway from 10 to 20.
        let v = [0.0, 10.0, 20.0, 30.0];
        assert_eq!(quantile(&v, 0.5), 15.0);
        assert_eq!(quantile(&v, 0.0), 0.0);
        assert_eq!(quantile(&v, 1.0), 30.0);
        // p = 0.1: position 0.3, 30% of the way from 0 to 10.
        assert!((quantile(&v, 0.1) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn only_seeds_every_series_has_are_compared() {
        let a = BTreeMap::from([(0, 1.0), (1, 2.0), (2, 3.0)]);
        let b = BTreeMap::from([(1, 20.0), (2, 30.0), (5, 50.0)]);
        assert_eq!(aligned(&[&a, &b]), vec![vec![2.0, 3.0], vec![20.0, 30.0]]);
    }

    #[test]
    fn every_cost_has_its_own_metric() {
        assert_eq!(
            own_metric("energy").map(|m| METRIC_NAMES[m]),
            Some("control_mean")
        );
        assert!(COST_NAMES.iter().all(|c| own_metric(c).is_some()));
        assert_eq!(own_metric("none"), None);
    }

    /// Hand-built trials: (cost, weight, seed) and the row's success and every metric's mean.
    #[derive(Default)]
    struct Made(Vec<(String, Option<f64>, u64, Row)>);

    impl Made {
        /// A trial whose every metric is `all`, except those named in `metrics`.
        fn add(
            &mut self,
            cost: &str,
            weight: Option<f64>,
            seed: u64,
            success: f64,
            all: f64,
            metrics: &[(&str, f64)],
        ) -> &mut Self {
            let mut table = MetricTable([Some(Stat::exact(all)); 10]);
            for (name, value) in metrics {
                let i = METRIC_NAMES.iter().position(|n| n == name).unwrap();
                table.0[i] = Some(Stat::exact(*value));
            }
            let row = Row {
                agent: cost.into(),
                episodes: 32,
                success_rate: Some(success),
                metrics: table,
            };
            self.0.push((cost.into(), weight, seed, row));
            self
        }

        fn trials(&self) -> Trials<'_> {
            Trials::of(self.0.iter().map(|(c, w, s, r)| (c.as_str(), *w, *s, r)))
        }
    }

    fn verdict_of<'a>(lines: &'a [Line], case: &str) -> &'a Verdict {
        &lines
            .iter()
            .find(|l| l.case.starts_with(case))
            .unwrap_or_else(|| panic!("no case {case} in {lines:#?}"))
            .verdict
    }

    #[test]
    fn learning_the_task_holds_fails_below_95_percent_and_is_untested_without_a_trial() {
        let weights = [0.01, 0.5];
        let mut made = Made::default();
        for cost in COST_NAMES {
            for w in weights {
                for seed in [0, 1] {
                    // Energy at 0.5 on seed 1 reaches 90%: short of 95%.
                    let s = if cost == "energy" && w == 0.5 && seed == 1 {
                        0.9
                    } else {
                        0.96
                    };
                    // Smoothness at 0.01 never finished.
                    if !(cost == "smoothness" && w == 0.01) {
                        made.add(cost, Some(w), seed, s, 1.0, &[]);
                    }
                }
            }
        }
        let lines = learns_the_task(&made.trials(), &weights);
        assert_eq!(lines.len(), 5);
        assert_eq!(*verdict_of(&lines, "model-free duration"), Verdict::Holds);
        assert_eq!(*verdict_of(&lines, "model-free energy"), Verdict::Fails);
        assert_eq!(
            *verdict_of(&lines, "model-free smoothness"),
            Verdict::Untested("a trial is missing".into())
        );
        let energy = lines
            .iter()
            .find(|l| l.case == "model-free energy")
            .unwrap();
        assert_eq!(energy.numbers, "w = 0.01: 96%, 96%; w = 0.5: 96%, 90%");
    }

    #[test]
    fn the_own_metric_claim_holds_on_a_lower_metric_fails_on_a_tie_and_needs_two_seeds() {
        let mut made = Made::default();
        // Baseline control mean 1.0, 1.2, 1.1 on seeds 0-2.
        for (seed, v) in [(0, 1.0), (1, 1.2), (2, 1.1)] {
            made.add("none", None, seed, 1.0, 1.0, &[("control_mean", v)]);
        }
        // Energy 0.2 lower on every seed: the interval is the one point -0.2.
        for (seed, v) in [(0, 0.8), (1, 1.0), (2, 0.9)] {
            made.add("energy", Some(0.1), seed, 1.0, 1.0, &[("control_mean", v)]);
        }
        // Directness's distance to the path: equal on average (0, +0.1, -0.1 from the
        // baseline's 1.0): the interval holds 0.
        for (seed, v) in [(0, 1.0), (1, 1.1), (2, 0.9)] {
            made.add("directness", Some(0.1), seed, 1.0, 1.0, &[]);
            made.0.last_mut().unwrap().3.metrics.0[1] = Some(Stat::exact(v));
        }
        // Smoothness on seed 0 alone.
        made.add("smoothness", Some(0.1), 0, 1.0, 0.5, &[]);
        let lines = own_metric_improves(
            &settings(),
            OWN_METRIC_MODEL_FREE,
            "model-free",
            &made.trials(),
        );
        assert_eq!(*verdict_of(&lines, "model-free energy"), Verdict::Holds);
        let energy = lines
            .iter()
            .find(|l| l.case.starts_with("model-free energy"))
            .unwrap();
        assert_eq!(
            energy.numbers,
            "0.900 against 1.100: -0.200 [-0.200, -0.200] (3 seeds)"
        );
        assert_eq!(*verdict_of(&lines, "model-free directness"), Verdict::Fails);
        assert_eq!(
            *verdict_of(&lines, "model-free smoothness"),
            Verdict::Untested("one seed in common; an interval needs two".into())
        );
        // Continuity has no trial at all.
        assert_eq!(
            *verdict_of(&lines, "model-free continuity"),
            Verdict::Untested("a trial is missing".into())
        );
    }

    #[test]
    fn improving_all_metrics_fails_on_one_metric_not_improved() {
        let mut made = Made::default();
        for seed in [0, 1, 2] {
            let b = 1.0 + 0.1 * seed as f64;
            made.add("none", None, seed, 1.0, b, &[]);
            // Every metric 0.1 lower.
            made.add("energy", Some(0.1), seed, 1.0, b - 0.1, &[]);
            // The same, but velocity peaks 0.1 higher.
            made.add(
                "duration",
                Some(0.1),
                seed,
                1.0,
                b - 0.1,
                &[("velocity_peaks", b + 0.1)],
            );
        }
        let lines = improves_all_metrics(&settings(), &made.trials());
        let energy = lines
            .iter()
            .find(|l| l.case == "model-free energy")
            .unwrap();
        assert_eq!(
            (&energy.verdict, energy.numbers.as_str()),
            (&Verdict::Holds, "improves all 10 metrics")
        );
        let duration = lines
            .iter()
            .find(|l| l.case == "model-free duration")
            .unwrap();
        assert_eq!(duration.verdict, Verdict::Fails);
        assert!(
            duration
                .numbers
                .starts_with("improves 9 of 10 metrics; not: velocity peaks +0.100"),
            "{}",
            duration.numbers
        );
        assert_eq!(
            *verdict_of(&lines, "model-free continuity"),
            Verdict::Untested("a trial is missing".into())
        );
    }

    #[test]
    fn energy_against_duration_holds_fails_and_needs_both_agents() {
        // Each seed's (duration agent's, energy agent's) normalised duration.
        let verdict = |pairs: [(u64, f64, f64); 2]| {
            let mut made = Made::default();
            for (seed, d, e) in pairs {
                made.add(
                    "duration",
                    Some(0.1),
                    seed,
                    1.0,
                    1.0,
                    &[("normalised_duration", d)],
                );
                made.add(
                    "energy",
                    Some(0.1),
                    seed,
                    1.0,
                    1.0,
                    &[("normalised_duration", e)],
                );
            }
            energy_beats_duration(&settings(), &made.trials()).verdict
        };
        assert_eq!(verdict([(0, 2.0, 1.5), (1, 2.2, 1.7)]), Verdict::Holds);
        assert_eq!(verdict([(0, 1.5, 2.0), (1, 1.7, 2.2)]), Verdict::Fails);
        let mut alone = Made::default();
        alone.add("duration", Some(0.1), 0, 1.0, 1.0, &[]);
        assert_eq!(
            energy_beats_duration(&settings(), &alone.trials()).verdict,
            Verdict::Untested("a trial is missing".into())
        );
    }

    /// Energy's control mean at each weight, on seeds 0 and 1 (seed 1 0.1 above seed 0).
    fn by_weight(weights: &[f64], values: &[f64]) -> Made {
        let mut made = Made::default();
        for (w, v) in weights.iter().zip(values) {
            for seed in [0, 1] {
                let v = v + 0.1 * seed as f64;
                made.add("energy", Some(*w), seed, 1.0, 1.0, &[("control_mean", v)]);
            }
        }
        made
    }

    #[test]
    fn the_weight_claim_reads_any_number_of_weights() {
        let three = [0.01, 0.1, 0.5];
        let falls = by_weight(&three, &[1.0, 0.8, 0.5]);
        let lines = grows_with_the_weight(&settings(), &falls.trials(), &three);
        let energy = lines
            .iter()
            .find(|l| l.case.starts_with("model-free energy"))
            .unwrap();
        assert_eq!(energy.verdict, Verdict::Holds);
        assert_eq!(
            energy.numbers,
            "w = 0.01: 1.050, w = 0.1: 0.850, w = 0.5: 0.550; 0.5 - 0.01: -0.500 [-0.500, \
             -0.500] (2 seeds)"
        );
        // Four weights, falling from the first to the last but rising between the second and
        // third: a reading of the first three alone would miss it; this one fails.
        let four = [0.01, 0.05, 0.1, 0.5];
        let bump = by_weight(&four, &[1.0, 0.7, 0.8, 0.5]);
        let lines = grows_with_the_weight(&settings(), &bump.trials(), &four);
        assert_eq!(*verdict_of(&lines, "model-free energy"), Verdict::Fails);
        let falls4 = by_weight(&four, &[1.0, 0.9, 0.8, 0.5]);
        let lines = grows_with_the_weight(&settings(), &falls4.trials(), &four);
        assert_eq!(*verdict_of(&lines, "model-free energy"), Verdict::Holds);
        // One weight: nothing to compare.
        let one = by_weight(&[0.1], &[1.0]);
        let lines = grows_with_the_weight(&settings(), &one.trials(), &[0.1]);
        assert_eq!(
            *verdict_of(&lines, "model-free energy"),
            Verdict::Untested("one weight; the claim compares two".into())
        );
        // A middle weight missing.
        let gap = by_weight(&[0.01, 0.5], &[1.0, 0.5]);
        let lines = grows_with_the_weight(&settings(), &gap.trials(), &three);
        assert_eq!(
            *verdict_of(&lines, "model-free energy"),
            Verdict::Untested("a trial is missing".into())
        );
    }

    #[test]
    fn decision_time_gains_compare_as_fractions_of_each_baseline() {
        let cm = "control_mean";
        let make = |based_agent: [f64; 2], based_base: f64| {
            let (mut free, mut based) = (Made::default(), Made::default());
            for seed in [0u64, 1] {
                let d = 0.01 * seed as f64;
                // Model-free: 1.0 -> 0.5, a gain of 50%.
                free.add("none", None, seed, 1.0, 1.0, &[(cm, 1.0 + d)]);
                free.add("energy", Some(0.1), seed, 1.0, 1.0, &[(cm, 0.5 + d)]);
                based.add("none", None, seed, 1.0, 1.0, &[(cm, based_base + d)]);
                based.add(
                    "energy",
                    Some(0.1),
                    seed,
                    1.0,
                    1.0,
                    &[(cm, based_agent[seed as usize])],
                );
            }
            (free, based)
        };
        let verdict = |(free, based): &(Made, Made)| {
            let lines =
                decision_time_less_than_model_free(&settings(), &free.trials(), &based.trials());
            verdict_of(&lines, "energy").clone()
        };
        // Model-based 1.0 -> 0.9: a gain of about 10%, less than 50%.
        assert_eq!(verdict(&make([0.9, 0.91], 1.0)), Verdict::Holds);
        // Model-based 1.0 -> 0.4: 60%, more than the model-free 50%.
        assert_eq!(verdict(&make([0.4, 0.41], 1.0)), Verdict::Fails);
        // A planning baseline of 0 has no fraction.
        assert_eq!(
            verdict(&make([0.0, 0.0], 0.0)),
            Verdict::Untested("a baseline of 0".into())
        );
    }

    #[test]
    fn duration_at_decision_time_holds_on_identical_scores_and_fails_on_a_moved_metric() {
        let mut same = Made::default();
        for seed in [0, 1] {
            let b = 1.0 + 0.1 * seed as f64;
            same.add("none", None, seed, 1.0, b, &[]);
            same.add("duration", Some(0.1), seed, 1.0, b, &[]);
        }
        let line =
            duration_at_decision_time_changes_nothing(&settings(), "model-based", &same.trials());
        assert_eq!(line.verdict, Verdict::Holds);
        assert!(
            line.numbers
                .starts_with("the same scores as the baseline on 2 of 2 seeds"),
            "{}",
            line.numbers
        );
        let mut moved = Made::default();
        for seed in [0, 1] {
            let b = 1.0 + 0.1 * seed as f64;
            moved.add("none", None, seed, 1.0, b, &[]);
            moved.add(
                "duration",
                Some(0.1),
                seed,
                1.0,
                b,
                &[("normalised_duration", b - 0.5)],
            );
        }
        let line =
            duration_at_decision_time_changes_nothing(&settings(), "model-based", &moved.trials());
        assert_eq!(line.verdict, Verdict::Fails);
        assert!(line.numbers.contains("on 0 of 2 seeds"), "{}", line.numbers);
        // One seed (a subset run of the paper's planner): untested, its identity still said.
        let mut one = Made::default();
        one.add("none", None, 0, 1.0, 1.0, &[]);
        one.add("duration", Some(0.1), 0, 1.0, 1.0, &[]);
        let line = duration_at_decision_time_changes_nothing(&settings(), "subset", &one.trials());
        assert_eq!(
            line.verdict,
            Verdict::Untested("one seed in common; an interval needs two".into())
        );
        assert_eq!(
            line.numbers,
            "the same scores as the baseline on 1 of 1 seeds"
        );
    }
}
