//! The movements of evaluated episodes: hand paths over the workspace, speed profiles and
//! joint velocities, one colour per evaluation.

use armprior_common::config::EnvConfig;
use armprior_common::kinematics::joint_positions;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use super::{draw_legend, plot_error, series, LEGEND_ROW, REFERENCE, WIDTH};
use crate::{Episode, Evaluation};
use crate::{Error, Result};

/// A grid target's circle.
const TARGET: RGBColor = super::SERIES[2];

/// Evaluation `k`'s colour: the first (the agent shown) blue, the second (what it is
/// compared with) grey, then the palette's next.
fn colour(k: usize) -> RGBColor {
    [series(0), REFERENCE, series(1), series(2)][k % 4]
}

/// Paths of every evaluation over the workspace (x, y in metres, equal scales), one colour
/// each, the first on top, with a legend of targets reached.
pub fn trajectories_svg(
    env: &EnvConfig,
    evaluations: &[&Evaluation],
    title: &str,
) -> Result<String> {
    let reach = env.reach();
    // The view: the full reach left, right and above; below the base, room for wild paths.
    let (x_range, y_range) = (-1.05 * reach..1.05 * reach, -0.6 * reach..1.05 * reach);
    let (left, bottom, top) = (60u32, 50u32, 40u32);
    let plot_width = WIDTH - left - 20;
    let plot_height = (plot_width as f64 * (y_range.end - y_range.start)
        / (x_range.end - x_range.start))
        .round() as u32;
    let legend_height = LEGEND_ROW * evaluations.len() as u32 + 10;
    let height = plot_height + bottom + top + 10 + legend_height;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let (plot, legend) = root.split_vertically(height - legend_height);
        let mut chart = ChartBuilder::on(&plot)
            .caption(title, ("sans-serif", 16))
            .margin_right(20)
            .margin_top(10)
            .x_label_area_size(bottom)
            .y_label_area_size(left)
            .build_cartesian_2d(x_range, y_range)
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc("x (m)")
            .y_desc("y (m)")
            .x_label_formatter(&|x| format!("{:.1}", x + 0.0))
            .y_label_formatter(&|y| format!("{:.1}", y + 0.0))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(plot_error)?;

        let hand = draw_workspace(&mut chart, env)?;

        // Paths, the first evaluation drawn last so it lies on top.
        for (k, evaluation) in evaluations.iter().enumerate().rev() {
            let style = colour(k).mix(0.85).stroke_width(2);
            for episode in &evaluation.episodes {
                let path = episode.trajectory.position.iter().map(|p| (p[0], p[1]));
                chart
                    .draw_series(LineSeries::new(path, style))
                    .map_err(plot_error)?;
            }
        }
        if let Some(first) = evaluations.first() {
            let radius = (env.target_tolerance / (2.1 * reach) * plot_width as f64).max(2.0);
            draw_targets(&mut chart, first, radius as i32)?;
        }
        chart
            .draw_series(std::iter::once(Circle::new(hand, 4, BLACK.filled())))
            .map_err(plot_error)?;
        draw_legend(&legend, &reached_entries(evaluations))?;
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// The workspace's chart of [`trajectories_svg`].
type Workspace<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The target region (the annular sector, shaded), the full reach as a thin circle, and the
/// arm at its home pose; returns where the hand starts.
fn draw_workspace<'a, DB: DrawingBackend + 'a>(
    chart: &mut Workspace<'a, DB>,
    env: &EnvConfig,
) -> Result<(f64, f64)> {
    let [r_in, r_out] = env.target_radii();
    let [a0, a1] = env.target_angle_deg.map(f64::to_radians);
    let arc = |r: f64, from: f64, to: f64| {
        (0..=64).map(move |i| {
            let a = from + (to - from) * i as f64 / 64.0;
            (r * a.cos(), r * a.sin())
        })
    };
    let region: Vec<(f64, f64)> = arc(r_out, a0, a1).chain(arc(r_in, a1, a0)).collect();
    let grey = RGBColor(0xf0, 0xf0, 0xf0);
    chart
        .draw_series(std::iter::once(Polygon::new(region, grey.filled())))
        .map_err(plot_error)?;
    let full = std::f64::consts::TAU;
    chart
        .draw_series(LineSeries::new(
            arc(env.reach(), 0.0, full),
            RGBColor(0xbb, 0xbb, 0xbb),
        ))
        .map_err(plot_error)?;
    let joints = joint_positions(&env.link_lengths, &env.home_pose);
    let arm: Vec<(f64, f64)> = joints.iter().map(|p| (p[0], p[1])).collect();
    let arm_style = RGBColor(0x44, 0x44, 0x44).mix(0.35).stroke_width(6);
    chart
        .draw_series(LineSeries::new(arm, arm_style))
        .map_err(plot_error)?;
    let hand = joints[joints.len() - 1];
    Ok((hand[0], hand[1]))
}

/// Each target of `evaluation` as a circle of `radius` px, filled where it was reached.
fn draw_targets<'a, DB: DrawingBackend + 'a>(
    chart: &mut Workspace<'a, DB>,
    evaluation: &Evaluation,
    radius: i32,
) -> Result<()> {
    chart
        .draw_series(evaluation.episodes.iter().map(|e| {
            let style = if e.success {
                TARGET.mix(0.4).filled()
            } else {
                TARGET.stroke_width(1)
            };
            Circle::new((e.target[0], e.target[1]), radius, style)
        }))
        .map_err(plot_error)?;
    Ok(())
}

/// The legend of [`trajectories_svg`]: each evaluation's agent and targets reached.
fn reached_entries(evaluations: &[&Evaluation]) -> Vec<(String, RGBColor)> {
    evaluations
        .iter()
        .enumerate()
        .map(|(k, evaluation)| {
            let reached = evaluation.episodes.iter().filter(|e| e.success).count();
            let label = format!(
                "{}: {reached}/{} targets reached",
                evaluation.agent,
                evaluation.episodes.len()
            );
            (label, colour(k))
        })
        .collect()
}

/// The hand's speed |v(t)| (m/s, from the velocity column) against time (s).
fn speed(e: &Episode) -> Vec<(f64, f64)> {
    let v = e.trajectory.velocity.as_deref().unwrap_or(&[]);
    e.trajectory
        .time
        .iter()
        .zip(v)
        .map(|(&t, v)| (t, v[0].hypot(v[1])))
        .collect()
}

/// Speed profiles of every episode, one panel per evaluation, on shared axes.
pub fn speed_profiles_svg(evaluations: &[&Evaluation], title: &str) -> Result<String> {
    let all = evaluations
        .iter()
        .flat_map(|ev| ev.episodes.iter().flat_map(speed));
    let (t_max, v_max) = all.fold((0.0f64, 0.0f64), |(t, v), (a, b)| (t.max(a), v.max(b)));
    let (t_max, v_max) = (t_max.max(1e-3), v_max.max(1e-3) * 1.05);
    let panels = evaluations.len().max(1) as u32;
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (40 + 320 * panels, 300)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(title, ("sans-serif", 16)).map_err(plot_error)?;
        for (k, (area, evaluation)) in root
            .split_evenly((1, panels as usize))
            .iter()
            .zip(evaluations)
            .enumerate()
        {
            let mut chart = ChartBuilder::on(area)
                .caption(&evaluation.agent, ("sans-serif", 13))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(0.0..t_max, 0.0..v_max)
                .map_err(plot_error)?;
            chart
                .configure_mesh()
                .x_desc("t (s)")
                .y_desc("|v| (m/s)")
                .x_labels(5)
                .y_labels(5)
                .light_line_style(WHITE.mix(0.0))
                .draw()
                .map_err(plot_error)?;
            let style = colour(k).mix(0.6).stroke_width(1);
            for episode in &evaluation.episodes {
                chart
                    .draw_series(LineSeries::new(speed(episode), style))
                    .map_err(plot_error)?;
            }
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

/// Joint `joint`'s velocity (rad/s) against time (s), from the joint-velocity column.
fn joint_velocity(e: &Episode, joint: usize) -> Vec<(f64, f64)> {
    let qdot = e.trajectory.joint_velocity.as_deref().unwrap_or(&[]);
    e.trajectory
        .time
        .iter()
        .zip(qdot)
        .filter_map(|(&t, q)| Some((t, *q.get(joint)?)))
        .collect()
}

/// Joint velocities of every episode, like the paper's Fig. 1c: one row of panels per
/// evaluation and one column per joint, all on shared axes, so a jagged trace against a
/// smooth one shows what the joint-variation metric counts.
pub fn joint_velocities_svg(evaluations: &[&Evaluation], title: &str) -> Result<String> {
    let joints = evaluations
        .iter()
        .flat_map(|ev| &ev.episodes)
        .filter_map(|e| e.trajectory.joint_velocity.as_ref()?.first().map(Vec::len))
        .max()
        .unwrap_or(0);
    if joints == 0 {
        return Err(Error::Plot(
            "no episode recorded joint velocities to plot".into(),
        ));
    }
    let points = || {
        evaluations.iter().flat_map(|ev| {
            ev.episodes
                .iter()
                .flat_map(move |e| (0..joints).flat_map(move |j| joint_velocity(e, j)))
        })
    };
    let t_max = points().map(|(t, _)| t).fold(1e-3, f64::max);
    let q_max = points().map(|(_, q)| q.abs()).fold(1e-3, f64::max) * 1.05;
    let (rows, cols) = (evaluations.len().max(1), joints);
    let mut svg = String::new();
    {
        let size = (40 + 300 * cols as u32, 30 + 240 * rows as u32);
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(title, ("sans-serif", 16)).map_err(plot_error)?;
        let areas = root.split_evenly((rows, cols));
        for (k, evaluation) in evaluations.iter().enumerate() {
            for joint in 0..cols {
                let mut chart = ChartBuilder::on(&areas[k * cols + joint])
                    .caption(
                        format!("{}: joint {}", evaluation.agent, joint + 1),
                        ("sans-serif", 13),
                    )
                    .margin(8)
                    .x_label_area_size(36)
                    .y_label_area_size(48)
                    .build_cartesian_2d(0.0..t_max, -q_max..q_max)
                    .map_err(plot_error)?;
                chart
                    .configure_mesh()
                    .x_desc("t (s)")
                    .y_desc("joint velocity (rad/s)")
                    .x_labels(5)
                    .y_labels(5)
                    .light_line_style(WHITE.mix(0.0))
                    .draw()
                    .map_err(plot_error)?;
                let style = colour(k).mix(0.5).stroke_width(1);
                for episode in &evaluation.episodes {
                    chart
                        .draw_series(LineSeries::new(joint_velocity(episode, joint), style))
                        .map_err(plot_error)?;
                }
            }
        }
        root.present().map_err(plot_error)?;
    }
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::{compute_metrics, Trajectory};

    fn evaluation() -> Evaluation {
        let trajectory = Trajectory {
            time: vec![0.0, 0.1, 0.2],
            position: vec![[0.0, 0.57], [0.1, 0.5], [0.2, 0.4]],
            velocity: Some(vec![[0.0, 0.0], [1.0, -0.7], [0.5, -0.5]]),
            ..Trajectory::default()
        };
        let metrics = compute_metrics(&trajectory, [0.2, 0.4], &Default::default()).unwrap();
        let episode = Episode {
            target: [0.2, 0.4],
            success: true,
            steps: 2,
            episode_return: 1.0,
            trajectory,
            metrics,
        };
        Evaluation {
            agent: "scripted <torque>".into(),
            episodes: vec![episode.clone(), episode],
        }
    }

    #[test]
    fn paths_plot_has_labelled_axes_and_a_legend() {
        let evaluation = evaluation();
        let svg = trajectories_svg(&EnvConfig::default(), &[&evaluation], "test").unwrap();
        assert!(svg.starts_with("<svg"));
        assert!(svg.contains("x (m)") && svg.contains("y (m)"), "{svg}");
        // The legend names the agent (escaped) with its count of targets reached.
        assert!(
            svg.contains("scripted &lt;torque&gt;: 2/2 targets reached"),
            "{svg}"
        );
        // Both targets reached: two filled circles of the target colour.
        assert_eq!(svg.matches("fill=\"#2CA02C\"").count(), 2, "{svg}");
    }

    #[test]
    fn speed_panels_have_axes_in_seconds_and_metres_per_second() {
        let evaluation = evaluation();
        let svg = speed_profiles_svg(&[&evaluation], "speeds").unwrap();
        assert!(svg.contains("t (s)") && svg.contains("|v| (m/s)"), "{svg}");
        // No velocity column: empty traces, not a panic.
        let mut bare = evaluation;
        bare.episodes[0].trajectory.velocity = None;
        speed_profiles_svg(&[&bare], "speeds").unwrap();
    }

    #[test]
    fn joint_velocity_panels_are_one_per_agent_and_joint() {
        let mut evaluation = evaluation();
        for episode in &mut evaluation.episodes {
            episode.trajectory.joint_velocity = Some(vec![vec![0.0, 0.0, 0.0]; 3]);
        }
        let mut smooth = evaluation.clone();
        smooth.agent = "continuity".into();
        let svg = joint_velocities_svg(&[&evaluation, &smooth], "joints").unwrap();
        assert!(svg.contains("joint velocity (rad/s)") && svg.contains("t (s)"));
        // Two agents x three joints, each panel captioned with both.
        for agent in ["scripted &lt;torque&gt;", "continuity"] {
            for joint in 1..=3 {
                assert!(svg.contains(&format!("{agent}: joint {joint}")), "{svg}");
            }
        }
        // No joint-velocity column anywhere: an error that says so, not an empty figure.
        let bare = super::tests::evaluation();
        let err = joint_velocities_svg(&[&bare], "joints").unwrap_err();
        assert!(err.to_string().contains("joint velocities"), "{err}");
    }
}
