//! A sweep's SVG plots: each metric against the cost weight (log axis), one colour per cost,
//! every seed a point and the seed means joined, the baseline's seed means as a grey band;
//! and, per cost, the learning curves (grid success against environment steps) of all its
//! trials overlaid.

use std::path::Path;

use anyhow::Context as _;
use armprior_common::scorecard::METRIC_HEADINGS;
use armprior_common::{COST_NAMES, METRIC_NAMES};
use plotters::prelude::*;

use super::results::{by_cost, mean_std, Finished};
use super::spec::SweepSpec;

const COLOURS: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x8c, 0x56, 0x4b),
];

fn plot_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("drawing a plot: {e}")
}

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
    let costs: Vec<&str> = COST_NAMES
        .iter()
        .copied()
        .filter(|c| spec.costs.iter().any(|s| s == c))
        .collect();
    let points: Vec<Vec<(f64, f64)>> = costs
        .iter()
        .map(|c| {
            finished
                .iter()
                .filter(|f| f.trial.cost == *c)
                .filter_map(|f| Some((f.trial.weight?, value(f)?)))
                .collect()
        })
        .collect();
    let baseline: Vec<f64> = finished
        .iter()
        .filter(|f| f.trial.cost == "none")
        .filter_map(value)
        .collect();
    let all_y = points
        .iter()
        .flatten()
        .map(|p| p.1)
        .chain(baseline.iter().copied());
    let (lo, hi) = all_y.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    // Room above the data for the legend.
    let (lo, hi) = if lo.is_finite() {
        let pad = ((hi - lo) * 0.1).max(1e-3 * hi.abs().max(1.0));
        (lo - pad, hi + 4.0 * pad)
    } else {
        (0.0, 1.0)
    };
    let w_min = spec.weights.iter().copied().fold(f64::INFINITY, f64::min);
    let w_max = spec.weights.iter().copied().fold(0.0, f64::max);
    let (x0, x1) = (w_min / 2.0, w_max * 2.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!("{} against cost weight", METRIC_HEADINGS[i]),
                ("sans-serif", 16),
            )
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(spec.weights.clone()),
                lo..hi,
            )
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .x_desc("cost weight w (log scale)")
            .y_desc(METRIC_HEADINGS[i])
            .draw()
            .map_err(plot_error)?;
        if !baseline.is_empty() {
            let (m, s) = mean_std(&baseline);
            let band = RGBColor(0x80, 0x80, 0x80);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, m - s.max(1e-9)), (x1, m + s.max(1e-9))],
                    band.mix(0.25).filled(),
                )))
                .map_err(plot_error)?
                .label(format!("baseline (mean ± std of {} seeds)", baseline.len()))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 4), (x + 16, y + 4)], band.mix(0.4).filled())
                });
        }
        for (k, (cost, pts)) in costs.iter().zip(&points).enumerate() {
            let c = COLOURS[k % COLOURS.len()];
            let mut means: Vec<(f64, f64)> = spec
                .weights
                .iter()
                .filter_map(|&w| {
                    let ys: Vec<f64> = pts.iter().filter(|p| p.0 == w).map(|p| p.1).collect();
                    (!ys.is_empty()).then(|| (w, mean_std(&ys).0))
                })
                .collect();
            means.sort_by(|a, b| a.0.total_cmp(&b.0));
            chart
                .draw_series(LineSeries::new(means, c.stroke_width(2)))
                .map_err(plot_error)?
                .label(*cost)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(plot_error)?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Grid success against environment steps for every trial of one cost.
fn learning_curves(cost: &str, trials: &[&Finished]) -> anyhow::Result<String> {
    let x_max = trials
        .iter()
        .flat_map(|f| f.curve.iter())
        .map(|p| p.0 as f64)
        .fold(1.0, f64::max);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (640, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(format!("Learning curves, cost {cost}"), ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..x_max, 0.0..1.02)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .x_desc("environment steps")
            .y_desc("grid success rate")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .draw()
            .map_err(plot_error)?;
        let mut weights: Vec<Option<f64>> = trials.iter().map(|f| f.trial.weight).collect();
        weights.sort_by(|a, b| a.unwrap_or(0.0).total_cmp(&b.unwrap_or(0.0)));
        weights.dedup();
        for f in trials {
            let k = weights
                .iter()
                .position(|w| *w == f.trial.weight)
                .unwrap_or(0);
            let c = COLOURS[k % COLOURS.len()];
            let label = match f.trial.weight {
                Some(w) => format!("w = {w}, seed {}", f.trial.seed),
                None => format!("seed {}", f.trial.seed),
            };
            chart
                .draw_series(LineSeries::new(
                    f.curve.iter().map(|&(s, r)| (s as f64, r)),
                    c.stroke_width(2),
                ))
                .map_err(plot_error)?
                .label(label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(plot_error)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}
