//! Learning curves and sweep results: a run's curve (success rates and return on axes of
//! their own), a sweep's curves overlaid, and a metric against the cost weight.

use plotters::prelude::*;

use super::{draw_legend, plot_error, series, BAND, LEGEND_ROW, WIDTH};
use crate::Result;

/// (x, y) points of one line.
type Series = [(f64, f64)];

/// A training run's learning curve: (env steps, value) series, each possibly empty. Success
/// rates (training episodes and grid evaluations, 0 to 1) on the upper axes, the mean episode
/// return on the lower.
pub struct Curve<'a> {
    pub train_success: &'a Series,
    pub eval_success: &'a Series,
    pub episode_return: &'a Series,
}

pub fn learning_curve_svg(curve: &Curve<'_>, title: &str) -> Result<String> {
    let all = [
        curve.train_success,
        curve.eval_success,
        curve.episode_return,
    ];
    let x_max = all
        .iter()
        .flat_map(|s| s.iter())
        .map(|p| p.0)
        .fold(1.0, f64::max);
    let (r_min, r_max) = curve
        .episode_return
        .iter()
        .fold((0.0f64, 1.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let mut svg = String::new();
    {
        let height = 520 + 2 * LEGEND_ROW + 10;
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(title, ("sans-serif", 16)).map_err(plot_error)?;
        let (upper, legend) = root.split_vertically(root.dim_in_pixel().1 - 2 * LEGEND_ROW - 10);
        let panels = upper.split_evenly((2, 1));
        let rates: [(&str, &Series, RGBColor); 2] = [
            ("training episodes", curve.train_success, series(0)),
            ("grid evaluation", curve.eval_success, series(1)),
        ];
        let mut chart = ChartBuilder::on(&panels[0])
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..x_max, 0.0..1.0)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("success rate")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .draw()
            .map_err(plot_error)?;
        let mut entries = Vec::new();
        for (label, points, c) in rates {
            if points.is_empty() {
                continue;
            }
            chart
                .draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))
                .map_err(plot_error)?;
            entries.push((format!("success rate, {label}"), c));
        }
        draw_legend(&legend, &entries)?;

        let mut chart = ChartBuilder::on(&panels[1])
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..x_max, r_min..r_max)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("mean episode return")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .draw()
            .map_err(plot_error)?;
        if !curve.episode_return.is_empty() {
            chart
                .draw_series(LineSeries::new(
                    curve.episode_return.iter().copied(),
                    series(2).stroke_width(2),
                ))
                .map_err(plot_error)?;
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// One line of an overlay: its legend label, its palette index and its points.
pub struct Line {
    pub label: String,
    pub colour: usize,
    pub points: Vec<(f64, f64)>,
}

/// Grid success rates against environment steps, every line on the same axes, the legend at
/// the lower right (where a rising curve leaves room).
pub fn overlaid_curves_svg(title: &str, lines: &[Line]) -> Result<String> {
    let x_max = lines
        .iter()
        .flat_map(|line| &line.points)
        .map(|p| p.0)
        .fold(1.0, f64::max);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 16))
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
        for line in lines {
            let c = series(line.colour);
            chart
                .draw_series(LineSeries::new(
                    line.points.iter().copied(),
                    c.stroke_width(2),
                ))
                .map_err(plot_error)?
                .label(line.label.as_str())
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2)));
        }
        series_labels(&mut chart, SeriesLabelPosition::LowerRight)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// One cost's values of a metric against its weight.
pub struct WeightSeries<'a> {
    pub label: &'a str,
    /// Every seed's value: (weight, value).
    pub points: Vec<(f64, f64)>,
    /// The seed means, joined in weight order.
    pub means: Vec<(f64, f64)>,
}

/// The baseline's seed values, drawn as a band across the plot.
pub struct Baseline {
    pub values: Vec<f64>,
    pub mean: f64,
    pub std: f64,
}

/// A metric against the cost weight, on a log axis whose labels are the weights tried.
pub struct AgainstWeight<'a> {
    pub title: &'a str,
    pub metric: &'a str,
    pub weights: &'a [f64],
    pub baseline: Option<Baseline>,
    pub series: &'a [WeightSeries<'a>],
}

/// The seeds as points and their means joined, one colour per cost, over the baseline's
/// band; the y axis leaves room above the data for the legend.
pub fn against_weight_svg(plot: &AgainstWeight<'_>) -> Result<String> {
    let baseline_values = plot.baseline.iter().flat_map(|b| b.values.iter().copied());
    let all_y = plot
        .series
        .iter()
        .flat_map(|s| &s.points)
        .map(|p| p.1)
        .chain(baseline_values);
    let (lo, hi) = all_y.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        let pad = ((hi - lo) * 0.1).max(1e-3 * hi.abs().max(1.0));
        (lo - pad, hi + 4.0 * pad)
    } else {
        (0.0, 1.0)
    };
    let w_min = plot.weights.iter().copied().fold(f64::INFINITY, f64::min);
    let w_max = plot.weights.iter().copied().fold(0.0, f64::max);
    let (x0, x1) = (w_min / 2.0, w_max * 2.0);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(plot.title, ("sans-serif", 16))
            .margin(12)
            .x_label_area_size(40)
            .y_label_area_size(64)
            .build_cartesian_2d(
                (x0..x1).log_scale().with_key_points(plot.weights.to_vec()),
                lo..hi,
            )
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .x_desc("cost weight w (log scale)")
            .y_desc(plot.metric)
            .draw()
            .map_err(plot_error)?;
        if let Some(b) = &plot.baseline {
            let (m, s) = (b.mean, b.std);
            chart
                .draw_series(std::iter::once(Rectangle::new(
                    [(x0, m - s.max(1e-9)), (x1, m + s.max(1e-9))],
                    BAND.mix(0.25).filled(),
                )))
                .map_err(plot_error)?
                .label(format!("baseline (mean ± std of {} seeds)", b.values.len()))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 4), (x + 16, y + 4)], BAND.mix(0.4).filled())
                });
        }
        for (k, cost) in plot.series.iter().enumerate() {
            let c = series(k);
            chart
                .draw_series(LineSeries::new(
                    cost.means.iter().copied(),
                    c.stroke_width(2),
                ))
                .map_err(plot_error)?
                .label(cost.label)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], c.stroke_width(2)));
            chart
                .draw_series(cost.points.iter().map(|&p| Circle::new(p, 3, c.filled())))
                .map_err(plot_error)?;
        }
        series_labels(&mut chart, SeriesLabelPosition::UpperRight)?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The legend of a chart's labelled series, boxed, at `position`.
fn series_labels<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(position)
        .draw()
        .map_err(plot_error)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn learning_curve_puts_rates_and_return_on_separate_axes() {
        let curve = Curve {
            train_success: &[(1000.0, 0.1), (2000.0, 0.5)],
            eval_success: &[(2000.0, 0.4)],
            episode_return: &[],
        };
        let svg = learning_curve_svg(&curve, "t").unwrap();
        assert!(svg.contains("success rate") && svg.contains("mean episode return"));
        assert!(svg.contains("training episodes") && svg.contains("grid evaluation"));
    }

    #[test]
    fn overlaid_curves_label_every_line_on_success_axes() {
        let lines = [
            Line {
                label: "w = 0.1, seed 0".into(),
                colour: 0,
                points: vec![(1000.0, 0.2), (2000.0, 0.9)],
            },
            Line {
                label: "w = 0.5, seed 0".into(),
                colour: 1,
                points: vec![(1000.0, 0.1)],
            },
        ];
        let svg = overlaid_curves_svg("Learning curves, cost energy", &lines).unwrap();
        for text in [
            "Learning curves, cost energy",
            "environment steps",
            "grid success rate",
            "w = 0.1, seed 0",
            "w = 0.5, seed 0",
        ] {
            assert!(svg.contains(text), "{text}: {svg}");
        }
        // The second line in the palette's second colour.
        assert!(svg.contains("#D62728"), "{svg}");
    }

    #[test]
    fn a_metric_against_weight_has_a_log_axis_of_the_weights_and_the_baseline_band() {
        let series = [WeightSeries {
            label: "energy",
            points: vec![(0.01, 2.0), (0.01, 2.2), (0.1, 1.5)],
            means: vec![(0.01, 2.1), (0.1, 1.5)],
        }];
        let svg = against_weight_svg(&AgainstWeight {
            title: "jerk against cost weight",
            metric: "jerk",
            weights: &[0.01, 0.1],
            baseline: Some(Baseline {
                values: vec![2.4, 2.6, 2.5],
                mean: 2.5,
                std: 0.1,
            }),
            series: &series,
        })
        .unwrap();
        for text in [
            "cost weight w (log scale)",
            "baseline (mean ± std of 3 seeds)",
            "energy",
            // The weights tried label the axis (plotters writes a text on its own line).
            "\n0.01\n</text>",
            "\n0.1\n</text>",
        ] {
            assert!(svg.contains(text), "{text}: {svg}");
        }
        // Three seeds, three points.
        assert_eq!(svg.matches("<circle").count(), 3, "{svg}");
    }
}
