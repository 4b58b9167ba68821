//! The paper's claims, each tested on the reproduction's trials with its uncertainty over
//! seeds.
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

use super::{Bootstrap, PAPER_WEIGHTS, TABLE_WEIGHT};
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
    fn text(&self) -> String {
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
}

/// One row of the claims table: a claim for one case (a cost, a metric), its verdict and the
/// numbers behind it.
#[derive(Debug, Clone)]
pub struct Line {
    pub claim: &'static str,
    pub case: String,
    pub verdict: Verdict,
    pub numbers: String,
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
        let mut by: BTreeMap<_, BTreeMap<u64, &Row>> = BTreeMap::new();
        for f in finished {
            by.entry((f.trial.cost.clone(), key(f.trial.weight)))
                .or_default()
                .insert(f.trial.seed, &f.row);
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
    fn metric(&self, cost: &str, weight: Option<f64>, metric: usize) -> BTreeMap<u64, f64> {
        self.rows(cost, weight)
            .into_iter()
            .filter_map(|(s, r)| Some((s, r.metrics.0[metric]?.mean)))
            .collect()
    }

    fn success(&self, cost: &str, weight: Option<f64>) -> BTreeMap<u64, f64> {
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

/// The claims the paper makes, tested on the model-free and model-based trials.
pub fn claims(settings: &Bootstrap, free: &Trials, based: &Trials) -> Vec<Line> {
    let w = Some(TABLE_WEIGHT);
    let diff = |m: &[f64]| m[1] - m[0];
    let mut lines = Vec::new();

    // "All agents learned successful policies" (section 3.2).
    for cost in COST_NAMES {
        let rates: Vec<(f64, BTreeMap<u64, f64>)> = PAPER_WEIGHTS
            .iter()
            .map(|&weight| (weight, free.success(cost, Some(weight))))
            .collect();
        let verdict = if rates.iter().any(|(_, r)| r.is_empty()) {
            Verdict::Untested("a trial is missing".into())
        } else if rates
            .iter()
            .all(|(_, r)| r.values().all(|&s| s >= SUCCESSFUL))
        {
            Verdict::Holds
        } else {
            Verdict::Fails
        };
        let numbers = rates
            .iter()
            .map(|(weight, r)| {
                let seeds: Vec<String> = r.values().map(|s| format!("{:.0}%", 100.0 * s)).collect();
                format!("w = {weight}: {}", seeds.join(", "))
            })
            .collect::<Vec<_>>()
            .join("; ");
        lines.push(Line {
            claim: "every cost agent learns the task (>= 95% on every seed) at every weight",
            case: format!("model-free {cost}"),
            verdict,
            numbers,
        });
    }

    // "Some agents outperformed others on their corresponding metrics" and, first,
    // each cost lowers the metric it is about.
    own_metric_lines(
        &mut lines,
        settings,
        "every cost agent improves its own metric over the baseline (w = 0.1)",
        "model-free",
        free,
    );

    // "All agents trained with additive costs improve over the baseline on all performance
    // measures."
    for cost in COST_NAMES {
        let (mut improved, mut not, mut skipped) = (Vec::new(), Vec::new(), Vec::new());
        for (m, heading) in METRIC_HEADINGS.iter().enumerate() {
            let groups = aligned(&[&free.metric("none", None, m), &free.metric(cost, w, m)]);
            match interval(settings, &groups, diff) {
                Some(iv) if iv.hi < 0.0 => improved.push(*heading),
                Some(iv) => not.push(format!("{heading} {}", iv.text())),
                // A metric that fewer than two seeds of both agents have (velocity peaks of
                // an agent that never moved, say).
                None => skipped.push(*heading),
            }
        }
        let compared = improved.len() + not.len();
        let verdict = if compared == 0 {
            untested(&aligned(&[
                &free.success("none", None),
                &free.success(cost, w),
            ]))
        } else if not.is_empty() {
            Verdict::Holds
        } else {
            Verdict::Fails
        };
        let mut numbers = if not.is_empty() {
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
        lines.push(Line {
            claim: "every cost agent improves over the baseline on all metrics (w = 0.1)",
            case: format!("model-free {cost}"),
            verdict,
            numbers,
        });
    }

    // "The agents trained to minimise the energy ... outperformed the duration-cost agent on
    // the normalised duration metric."
    let duration = own_metric("duration").expect("duration's metric");
    lines.push(compare(
        settings,
        "the energy agent beats the duration agent on normalised duration (w = 0.1)",
        "model-free energy against duration".into(),
        &free.metric("duration", w, duration),
        &free.metric("energy", w, duration),
    ));

    // "The effects of the costs proportional to their weights."
    for cost in COST_NAMES {
        let m = own_metric(cost).expect("every cost has its metric");
        let at: Vec<BTreeMap<u64, f64>> = PAPER_WEIGHTS
            .iter()
            .map(|&weight| free.metric(cost, Some(weight), m))
            .collect();
        let groups = aligned(&[&at[0], &at[2]]);
        let line = match interval(settings, &groups, diff) {
            Some(iv) => {
                let means: Vec<f64> = at.iter().map(mean).collect();
                let monotone = means.windows(2).all(|p| p[1] < p[0]);
                Line {
                    claim: "the effect grows with the weight (own metric falls from w = 0.01 to 0.1 to 0.5)",
                    case: format!("model-free {cost}: {}", METRIC_HEADINGS[m]),
                    verdict: if monotone && iv.hi < 0.0 {
                        Verdict::Holds
                    } else {
                        Verdict::Fails
                    },
                    numbers: format!(
                        "{}; 0.5 - 0.01: {} ({} seeds)",
                        PAPER_WEIGHTS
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
            None => Line {
                claim: "the effect grows with the weight (own metric falls from w = 0.01 to 0.1 to 0.5)",
                case: format!("model-free {cost}"),
                verdict: untested(&groups),
                numbers: String::new(),
            },
        };
        lines.push(line);
    }

    // Section 3.3: "every cost added in the planner shows improvement over the baseline on
    // the metrics related to the cost it is optimising", and "the effects of the costs are
    // less pronounced than with model-free integration".
    own_metric_lines(
        &mut lines,
        settings,
        "decision-time costs improve their own metric over the planning baseline (w = 0.1)",
        "model-based",
        based,
    );
    for cost in COST_NAMES {
        let m = own_metric(cost).expect("every cost has its metric");
        let series = [
            free.metric("none", None, m),
            free.metric(cost, w, m),
            based.metric("none", None, m),
            based.metric(cost, w, m),
        ];
        let groups = aligned(&series.iter().collect::<Vec<_>>());
        // The improvement as a fraction of the baseline: (baseline - agent) / baseline.
        let gain = |base: f64, agent: f64| (base - agent) / base;
        let claim =
            "decision-time costs improve their own metric less than model-free ones (w = 0.1)";
        let case = format!("{cost}: {}", METRIC_HEADINGS[m]);
        let line = if groups[0].iter().chain(&groups[2]).any(|b| b.abs() < 1e-12) {
            Line {
                claim,
                case,
                verdict: Verdict::Untested("a baseline of 0".into()),
                numbers: String::new(),
            }
        } else {
            match interval(settings, &groups, |g| gain(g[0], g[1]) - gain(g[2], g[3])) {
                Some(iv) => {
                    let means: Vec<f64> = groups
                        .iter()
                        .map(|g| g.iter().sum::<f64>() / g.len() as f64)
                        .collect();
                    Line {
                        claim,
                        case,
                        verdict: if iv.lo > 0.0 {
                            Verdict::Holds
                        } else {
                            Verdict::Fails
                        },
                        numbers: format!(
                            "gain model-free {:.0}%, model-based {:.0}%; difference of gains {} ({} seeds)",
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
        };
        lines.push(line);
    }

    // "Planning with the duration cost results in exactly the same trajectories and same
    // performance as the baseline."
    let mut widest: Option<(f64, usize, Interval)> = None;
    let mut verdict = Verdict::Holds;
    let (mut identical, mut seeds) = (0, 0);
    for m in 0..METRIC_NAMES.len() {
        let groups = aligned(&[
            &based.metric("none", None, m),
            &based.metric("duration", w, m),
        ]);
        // Metrics too few seeds have are left out, as above.
        if let Some(iv) = interval(settings, &groups, diff) {
            if !(iv.lo <= 0.0 && 0.0 <= iv.hi) {
                verdict = Verdict::Fails;
            }
            if widest.is_none_or(|(d, _, _)| iv.estimate.abs() > d) {
                widest = Some((iv.estimate.abs(), m, iv));
            }
        }
    }
    let base_rows = based.rows("none", None);
    for (seed, row) in based.rows("duration", w) {
        if let Some((_, base)) = base_rows.iter().find(|(s, _)| *s == seed) {
            seeds += 1;
            identical += usize::from(row.metrics == base.metrics);
        }
    }
    if widest.is_none() {
        verdict = untested(&aligned(&[
            &based.success("none", None),
            &based.success("duration", w),
        ]));
    }
    lines.push(Line {
        claim: "the duration cost at decision time changes nothing (every metric's interval holds 0)",
        case: "model-based duration".into(),
        verdict,
        numbers: match widest {
            Some((_, m, iv)) => format!(
                "the same scores as the baseline on {identical} of {seeds} seeds; largest change {}: {}",
                METRIC_HEADINGS[m],
                iv.text()
            ),
            None => String::new(),
        },
    });
    lines
}

/// Per cost at the table's weight: the cost lowers its own metric against the baseline.
fn own_metric_lines(
    lines: &mut Vec<Line>,
    settings: &Bootstrap,
    claim: &'static str,
    part: &str,
    trials: &Trials,
) {
    for cost in COST_NAMES {
        let m = own_metric(cost).expect("every cost has its metric");
        lines.push(compare(
            settings,
            claim,
            format!("{part} {cost}: {}", METRIC_HEADINGS[m]),
            &trials.metric("none", None, m),
            &trials.metric(cost, Some(TABLE_WEIGHT), m),
        ));
    }
}

/// "`agent` is lower than `baseline`": holds when the whole interval of agent - baseline is
/// below zero.
fn compare(
    settings: &Bootstrap,
    claim: &'static str,
    case: String,
    baseline: &BTreeMap<u64, f64>,
    agent: &BTreeMap<u64, f64>,
) -> Line {
    let groups = aligned(&[baseline, agent]);
    match interval(settings, &groups, |m| m[1] - m[0]) {
        Some(iv) => Line {
            claim,
            case,
            verdict: if iv.hi < 0.0 {
                Verdict::Holds
            } else {
                Verdict::Fails
            },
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
            numbers: String::new(),
        },
    }
}

#[cfg(test)]
mod tests {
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
}
