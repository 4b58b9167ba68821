//! SVG plots of an evaluation: the end-effector paths over the arm's workspace, like the
//! paper's Fig. 1b (the target annulus, the arm at its home pose, each grid target, filled
//! when reached, and the path the hand took toward it), and the hand's speed profiles, one
//! panel per agent, where a bell shape or a jagged trace shows what the smoothness metrics
//! count.

use armprior_common::config::EnvConfig;
use armprior_common::kinematics::joint_positions;

use crate::evaluate::Evaluation;

const SIZE: f64 = 640.0;
const MARGIN: f64 = 40.0;
/// One colour per evaluation, in order.
const COLOURS: [&str; 4] = ["#1f77b4", "#9a9a9a", "#d62728", "#2ca02c"];

/// Paths of every evaluation over the workspace, one colour each, the first on top.
pub fn trajectories_svg(env: &EnvConfig, evaluations: &[&Evaluation], title: &str) -> String {
    let reach = env.reach();
    // The view: the full reach left, right and above; below the base, room for wild paths.
    let (x_min, x_max, y_min, y_max) = (-1.05 * reach, 1.05 * reach, -0.6 * reach, 1.05 * reach);
    let scale = (SIZE - 2.0 * MARGIN) / (x_max - x_min);
    let height = (y_max - y_min) * scale + 2.0 * MARGIN;
    let px = |x: f64| MARGIN + (x - x_min) * scale;
    let py = |y: f64| MARGIN + (y_max - y) * scale;

    let mut svg = String::new();
    let w = |svg: &mut String, s: String| svg.push_str(&s);
    w(
        &mut svg,
        format!(
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{SIZE}\" height=\"{height:.0}\" \
             viewBox=\"0 0 {SIZE} {height:.0}\" font-family=\"sans-serif\" font-size=\"13\">\n\
             <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n"
        ),
    );
    w(
        &mut svg,
        format!(
            "<text x=\"{MARGIN}\" y=\"24\" font-size=\"15\">{}</text>\n",
            escape(title)
        ),
    );

    // The target region: the annular sector, shaded.
    let [r_in, r_out] = env.target_radii();
    let [a0, a1] = env.target_angle_deg.map(f64::to_radians);
    let point = |r: f64, a: f64| (px(r * a.cos()), py(r * a.sin()));
    let (o0, o1, i1, i0) = (
        point(r_out, a0),
        point(r_out, a1),
        point(r_in, a1),
        point(r_in, a0),
    );
    let large = if a1 - a0 > std::f64::consts::PI { 1 } else { 0 };
    let (ro, ri) = (r_out * scale, r_in * scale);
    w(
        &mut svg,
        format!(
            "<path d=\"M {:.1} {:.1} A {ro:.1} {ro:.1} 0 {large} 0 {:.1} {:.1} L {:.1} {:.1} \
             A {ri:.1} {ri:.1} 0 {large} 1 {:.1} {:.1} Z\" fill=\"#f2f2f2\" stroke=\"#cccccc\"/>\n",
            o0.0, o0.1, o1.0, o1.1, i1.0, i1.1, i0.0, i0.1
        ),
    );
    // Full reach, dashed.
    w(
        &mut svg,
        format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"none\" stroke=\"#bbbbbb\" \
             stroke-dasharray=\"4 4\"/>\n",
            px(0.0),
            py(0.0),
            reach * scale
        ),
    );
    // The arm at home.
    let joints = joint_positions(&env.link_lengths, &env.home_pose);
    let arm: Vec<String> = joints
        .iter()
        .map(|p| format!("{:.1},{:.1}", px(p[0]), py(p[1])))
        .collect();
    w(
        &mut svg,
        format!(
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#444444\" stroke-width=\"6\" \
             stroke-linecap=\"round\" stroke-linejoin=\"round\" opacity=\"0.35\"/>\n",
            arm.join(" ")
        ),
    );

    // Paths, the first evaluation drawn last so it lies on top.
    for (k, evaluation) in evaluations.iter().enumerate().rev() {
        let colour = COLOURS[k % COLOURS.len()];
        for episode in &evaluation.episodes {
            let points: Vec<String> = episode
                .trajectory
                .position
                .iter()
                .map(|p| format!("{:.1},{:.1}", px(p[0]), py(p[1])))
                .collect();
            w(
                &mut svg,
                format!(
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" \
                     stroke-width=\"1.5\" opacity=\"0.85\"/>\n",
                    points.join(" ")
                ),
            );
        }
    }
    // Targets: a circle of radius d_target, filled where the first evaluation reached it.
    if let Some(first) = evaluations.first() {
        for episode in &first.episodes {
            let fill = if episode.success { "#2ca02c" } else { "none" };
            w(
                &mut svg,
                format!(
                    "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"{fill}\" \
                     fill-opacity=\"0.4\" stroke=\"#2ca02c\"/>\n",
                    px(episode.target[0]),
                    py(episode.target[1]),
                    env.target_tolerance * scale
                ),
            );
        }
    }
    // The start position.
    let hand = joints[joints.len() - 1];
    w(
        &mut svg,
        format!(
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"4\" fill=\"black\"/>\n",
            px(hand[0]),
            py(hand[1])
        ),
    );
    // Legend.
    for (k, evaluation) in evaluations.iter().enumerate() {
        let y = height - MARGIN / 2.0 - 18.0 * (evaluations.len() - 1 - k) as f64;
        let reached = evaluation.episodes.iter().filter(|e| e.success).count();
        w(
            &mut svg,
            format!(
            "<line x1=\"{MARGIN}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{}\" \
             stroke-width=\"3\"/><text x=\"{:.1}\" y=\"{:.1}\">{}: {reached}/{} targets reached</text>\n",
            MARGIN + 24.0,
            COLOURS[k % COLOURS.len()],
            MARGIN + 30.0,
            y + 4.0,
            escape(&evaluation.agent),
            evaluation.episodes.len()
            ),
        );
    }
    svg.push_str("</svg>\n");
    svg
}

/// Speed |v(t)| of every episode, one panel per evaluation, on shared axes.
pub fn speed_profiles_svg(evaluations: &[&Evaluation], title: &str) -> String {
    const PANEL_W: f64 = 300.0;
    const PANEL_H: f64 = 200.0;
    let speed = |e: &crate::evaluate::Episode| -> Vec<(f64, f64)> {
        let v = e.trajectory.velocity.as_deref().unwrap_or(&[]);
        e.trajectory
            .time
            .iter()
            .zip(v)
            .map(|(&t, v)| (t, v[0].hypot(v[1])))
            .collect()
    };
    let all = evaluations
        .iter()
        .flat_map(|ev| ev.episodes.iter().flat_map(speed));
    let (t_max, v_max) = all.fold((0.0f64, 0.0f64), |(t, v), (a, b)| (t.max(a), v.max(b)));
    let (t_max, v_max) = (t_max.max(1e-9), v_max.max(1e-9) * 1.05);
    let width = MARGIN + evaluations.len() as f64 * (PANEL_W + MARGIN);
    let height = PANEL_H + 3.0 * MARGIN;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" \
         viewBox=\"0 0 {width:.0} {height:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{MARGIN}\" y=\"22\" font-size=\"15\">{}</text>\n",
        escape(title)
    );
    for (k, evaluation) in evaluations.iter().enumerate() {
        let (x0, y0) = (MARGIN + k as f64 * (PANEL_W + MARGIN), 1.5 * MARGIN);
        let px = |t: f64| x0 + t / t_max * PANEL_W;
        let py = |v: f64| y0 + PANEL_H - v / v_max * PANEL_H;
        svg.push_str(&format!(
            "<rect x=\"{x0:.1}\" y=\"{y0:.1}\" width=\"{PANEL_W}\" height=\"{PANEL_H}\" \
             fill=\"none\" stroke=\"#999999\"/>\n\
             <text x=\"{x0:.1}\" y=\"{:.1}\">{}</text>\n\
             <text x=\"{x0:.1}\" y=\"{:.1}\">0</text>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{t_max:.2} s</text>\n\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"start\">{v_max:.2} m/s</text>\n",
            y0 - 6.0,
            escape(&evaluation.agent),
            y0 + PANEL_H + 14.0,
            x0 + PANEL_W,
            y0 + PANEL_H + 14.0,
            x0 + 4.0,
            y0 + 14.0,
        ));
        let colour = COLOURS[k % COLOURS.len()];
        for episode in &evaluation.episodes {
            let points: Vec<String> = speed(episode)
                .iter()
                .map(|&(t, v)| format!("{:.1},{:.1}", px(t), py(v)))
                .collect();
            svg.push_str(&format!(
                "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1\" \
                 opacity=\"0.6\"/>\n",
                points.join(" ")
            ));
        }
    }
    svg.push_str("</svg>\n");
    svg
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::evaluate::Episode;
    use armprior_common::{compute_metrics, Trajectory};

    #[test]
    fn svg_draws_one_path_per_episode_and_a_legend() {
        let env = EnvConfig::default();
        let trajectory = Trajectory {
            time: vec![0.0, 0.1, 0.2],
            position: vec![[0.0, 0.57], [0.1, 0.5], [0.2, 0.4]],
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
        let evaluation = Evaluation {
            agent: "scripted <torque>".into(),
            episodes: vec![episode.clone(), episode],
        };
        let svg = trajectories_svg(&env, &[&evaluation], "test");
        assert!(svg.starts_with("<svg"));
        // Two episode paths plus the arm itself.
        assert_eq!(svg.matches("<polyline").count(), 3);
        assert!(svg.contains("scripted &lt;torque&gt;: 2/2 targets reached"));
        // No velocity column: the speed panel is drawn with empty traces, not a panic.
        let speeds = speed_profiles_svg(&[&evaluation], "speeds");
        assert_eq!(speeds.matches("<polyline").count(), 2);
    }
}
