//! A sweep's SVG plots: each metric against the cost weight (log axis), one colour per cost,
//! every seed a point and the seed means joined, the baseline's seed means as a grey band;
//! and, per cost, the learning curves (grid success against environment steps) of all its
//! trials overlaid. Which trials go where is decided here; how a plot looks, in
//! `armprior_evaluator::plot`.

use std::path::Path;

use anyhow::Context as _;
use armprior_common::scorecard::METRIC_HEADINGS;
use armprior_common::{COST_NAMES, METRIC_NAMES};
use armprior_evaluator::plot::{self, AgainstWeight, Baseline, Line, WeightSeries};

use super::results::{by_cost, mean_std, Finished};
use super::spec::SweepSpec;

/// Writes `plots/<metric>.svg` for every metric and `plots/curves-<cost>.svg` for every cost.
pub fn write(dir: &Path, spec: &SweepSpec, finished: &[Finished]) -> anyhow::Result<()> {
    if finished.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if !spec.weights.is_empty() {
        for (i, name) in METRIC_NAMES.iter().enumerate() {
            let svg = metric_against_weight(spec, finished, i)?;
            std::fs::write(dir.join(format!("{name}.svg")), svg)?;
        }
    }
    for (cost, trials) in by_cost(finished) {
        if trials.iter().all(|f| f.curve.is_empty()) {
            continue;
        }
        let file = format!("curves-{}.svg", cost.replace(['=', '+'], "_"));
        std::fs::write(dir.join(file), learning_curves(&cost, &trials)?)?;
    }
    Ok(())
}

/// Metric `i` against the weight: seeds as points, their means joined, per named cost.
fn metric_against_weight(
    spec: &SweepSpec,
    finished: &[Finished],
    i: usize,
) -> anyhow::Result<String> {
    let value = |f: &Finished| f.row.metrics.0[i].map(|s| s.mean);
    let series: Vec<WeightSeries> = COST_NAMES
        .iter()
        .copied()
        .filter(|c| spec.costs.iter().any(|s| s == c))
        .map(|cost| {
            let points: Vec<(f64, f64)> = finished
                .iter()
                .filter(|f| f.trial.cost == cost)
                .filter_map(|f| Some((f.trial.weight?, value(f)?)))
                .collect();
            let mut means: Vec<(f64, f64)> = spec
                .weights
                .iter()
                .filter_map(|&w| {
                    let ys: Vec<f64> = points.iter().filter(|p| p.0 == w).map(|p| p.1).collect();
                    (!ys.is_empty()).then(|| (w, mean_std(&ys).0))
                })
                .collect();
            means.sort_by(|a, b| a.0.total_cmp(&b.0));
            WeightSeries {
                label: cost,
                points,
                means,
            }
        })
        .collect();
    let values: Vec<f64> = finished
        .iter()
        .filter(|f| f.trial.cost == "none")
        .filter_map(value)
        .collect();
    let baseline = (!values.is_empty()).then(|| {
        let (mean, std) = mean_std(&values);
        Baseline { values, mean, std }
    });
    let title = format!("{} against cost weight", METRIC_HEADINGS[i]);
    Ok(plot::against_weight_svg(&AgainstWeight {
        title: &title,
        metric: METRIC_HEADINGS[i],
        weights: &spec.weights,
        baseline,
        series: &series,
    })?)
}

/// Grid success against environment steps for every trial of one cost, a colour per weight.
fn learning_curves(cost: &str, trials: &[&Finished]) -> anyhow::Result<String> {
    let mut weights: Vec<Option<f64>> = trials.iter().map(|f| f.trial.weight).collect();
    weights.sort_by(|a, b| a.unwrap_or(0.0).total_cmp(&b.unwrap_or(0.0)));
    weights.dedup();
    let lines: Vec<Line> = trials
        .iter()
        .map(|f| Line {
            label: match f.trial.weight {
                Some(w) => format!("w = {w}, seed {}", f.trial.seed),
                None => format!("seed {}", f.trial.seed),
            },
            colour: weights
                .iter()
                .position(|w| *w == f.trial.weight)
                .unwrap_or(0),
            points: f.curve.iter().map(|&(s, r)| (s as f64, r)).collect(),
        })
        .collect();
    let title = format!("Learning curves, cost {cost}");
    Ok(plot::overlaid_curves_svg(&title, &lines)?)
}
