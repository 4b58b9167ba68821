//! Every SVG plot armprior draws, with plotters' SVG backend (text stays `<text>`, so no font
//! files are needed), on one palette, one legend and one error:
//! - [`movement`]: the end-effector paths over the arm's workspace, like the paper's Fig. 1b
//!   (the target region, the arm at its home pose, each grid target, filled when reached, and
//!   the path the hand took toward it); the hand's speed profiles, one panel per agent, where a
//!   bell shape or a jagged trace shows what the smoothness metrics count; each joint's
//!   velocity, like the paper's Fig. 1c;
//! - [`curves`]: a training run's learning curve, success rates and return on axes of their
//!   own; a sweep's learning curves overlaid; a metric against the cost weight.
//!
//! The callers (`armprior eval`, `train`, `sweep`, `reproduce`) shape their data and name the
//! file; how a plot looks is decided here.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use crate::{Error, Result};

pub mod curves;
pub mod movement;

pub use curves::{
    against_weight_svg, learning_curve_svg, overlaid_curves_svg, AgainstWeight, Baseline, Curve,
    Line, WeightSeries,
};
pub use movement::{joint_velocities_svg, speed_profiles_svg, trajectories_svg};

/// The one palette: series `k` of a plot takes `SERIES[k % 6]`.
pub const SERIES: [RGBColor; 6] = [
    RGBColor(0x1f, 0x77, 0xb4),
    RGBColor(0xd6, 0x27, 0x28),
    RGBColor(0x2c, 0xa0, 0x2c),
    RGBColor(0x94, 0x67, 0xbd),
    RGBColor(0xff, 0x7f, 0x0e),
    RGBColor(0x8c, 0x56, 0x4b),
];
/// What the others are compared with: the second evaluation of a movement plot (the
/// baseline beside a trained agent).
const REFERENCE: RGBColor = RGBColor(0x9a, 0x9a, 0x9a);
/// A sweep's baseline band (mean ± std of its seeds), drawn translucent.
const BAND: RGBColor = RGBColor(0x80, 0x80, 0x80);
/// The width of the single-panel plots (px).
const WIDTH: u32 = 640;

/// Series `k` of a plot.
pub fn series(k: usize) -> RGBColor {
    SERIES[k % SERIES.len()]
}

fn plot_error(e: impl std::fmt::Display) -> Error {
    Error::Plot(e.to_string())
}

/// Height of one legend row (px).
const LEGEND_ROW: u32 = 18;

/// A legend in its own strip below a plot, one row per entry, so it never covers data.
fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    entries: &[(String, RGBColor)],
) -> Result<()> {
    for (row, (label, c)) in entries.iter().enumerate() {
        let y = (row as u32 * LEGEND_ROW + LEGEND_ROW / 2) as i32;
        area.draw(&PathElement::new([(60, y), (84, y)], c.stroke_width(3)))
            .map_err(plot_error)?;
        let font =
            TextStyle::from(("sans-serif", 13).into_font()).pos(Pos::new(HPos::Left, VPos::Center));
        area.draw(&Text::new(label.clone(), (92, y), font))
            .map_err(plot_error)?;
    }
    Ok(())
}
