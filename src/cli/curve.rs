//! The learning-curve plot of a training run, drawn from its `metrics.csv`: success rate
//! (training episodes and grid evaluations) and mean episode return against env steps.

/// An SVG of `metrics.csv`; columns it cannot find are left out of the plot.
pub fn learning_curve_svg(csv: &str, title: &str) -> String {
    const W: f64 = 640.0;
    const H: f64 = 340.0;
    const M: f64 = 48.0;
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    let column = |name: &str| -> Vec<(f64, f64)> {
        let Some(c) = header.iter().position(|h| *h == name) else {
            return Vec::new();
        };
        rows.iter()
            .filter_map(|r| Some((r.first()?.parse().ok()?, r.get(c)?.parse().ok()?)))
            .collect()
    };
    let series = [
        (
            "train/success_rate",
            "#1f77b4",
            "training episodes: success rate",
        ),
        (
            "eval/success_rate",
            "#d62728",
            "grid evaluation: success rate",
        ),
        (
            "train/episode_return",
            "#2ca02c",
            "training episodes: mean return",
        ),
    ];
    let data: Vec<_> = series.iter().map(|(name, ..)| column(name)).collect();
    let x_max = data.iter().flatten().map(|p| p.0).fold(1.0f64, f64::max);
    let (y_min, y_max) = data
        .iter()
        .flatten()
        .fold((0.0f64, 1.0f64), |(lo, hi), p| (lo.min(p.1), hi.max(p.1)));
    let px = |x: f64| M + x / x_max * (W - 2.0 * M);
    let py = |y: f64| H - M - 20.0 - (y - y_min) / (y_max - y_min) * (H - 2.0 * M - 20.0);
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{W}\" height=\"{H}\" \
         viewBox=\"0 0 {W} {H}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{M}\" y=\"22\" font-size=\"15\">{title}</text>\n\
         <rect x=\"{M}\" y=\"{M}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#999\"/>\n\
         <text x=\"{M}\" y=\"{}\">0</text>\
         <text x=\"{}\" y=\"{}\" text-anchor=\"end\">{x_max:.0} env steps</text>\n\
         <text x=\"{}\" y=\"{}\" text-anchor=\"end\">{y_max:.2}</text>\
         <text x=\"{}\" y=\"{}\" text-anchor=\"end\">{y_min:.2}</text>\n",
        W - 2.0 * M,
        H - 2.0 * M - 20.0,
        H - M - 4.0,
        W - M,
        H - M - 4.0,
        M - 4.0,
        M + 10.0,
        M - 4.0,
        H - M - 20.0,
    );
    for (k, ((_, colour, label), points)) in series.iter().zip(&data).enumerate() {
        if points.is_empty() {
            continue;
        }
        let path: Vec<String> = points
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", px(x), py(y)))
            .collect();
        svg.push_str(&format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"2\"/>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" fill=\"{colour}\">{label}</text>\n",
            path.join(" "),
            M + 200.0 * k as f64,
            H - 10.0
        ));
    }
    svg.push_str("</svg>\n");
    svg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn draws_one_line_per_present_series() {
        let csv = "env_steps,train/success_rate,eval/success_rate\n1000,0.1,\n2000,0.5,0.4\n";
        let svg = learning_curve_svg(csv, "t");
        // Training success has 2 points, evaluation 1 (the empty cell is skipped), no return.
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(!svg.contains("mean return"));
    }
}
