//! The ten movement metrics of SPEC.md, computed on a whole recorded trajectory, in the plane
//! of motion or (for motion capture) in space: [`Point`].
//!
//! Conventions (k indexes samples 0..N):
//! - T_move = t_N - t_0 and D = |x_target - x_0|;
//! - the per-step variations (velocity, joint, control) average over consecutive pairs;
//! - the control metrics read the actions of rows 1..N (row 0 holds the reset's zero action);
//! - a metric whose column is missing is `None` (null in JSON).

use serde::{Deserialize, Serialize};

use crate::config::MetricsConfig;
use crate::costs::distance_to_direct_path;
use crate::kinematics::{norm2, sub2, Vec2};
use crate::sparc::spectral_arc_length;
use crate::trajectory::Trajectory;
use crate::{Error, Result};

/// The metric names, as in `scorecard.json` and `armprior metrics`, in the paper's order.
pub const METRIC_NAMES: [&str; 10] = [
    "normalised_duration",
    "distance_to_direct_path",
    "normalised_path_length",
    "velocity_variation",
    "velocity_peaks",
    "jerk_variation",
    "spectral_arc_length",
    "joint_variation",
    "control_mean",
    "control_variation",
];

/// The metrics of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// T_move / D (s/m).
    pub normalised_duration: Option<f64>,
    /// mean_k of the distance from the straight line x_0 -> x_target (m).
    pub distance_to_direct_path: Option<f64>,
    /// sum_k |x_k - x_{k-1}| / D.
    pub normalised_path_length: Option<f64>,
    /// mean_k |v_k - v_{k-1}| (m/s).
    pub velocity_variation: Option<f64>,
    /// Local maxima of the speed between movement onset and offset.
    pub velocity_peaks: Option<f64>,
    /// T_move^2 / max|v| * integral of |d^2 v / dt^2| dt (dimensionless).
    pub jerk_variation: Option<f64>,
    /// -SPARC of the speed profile (positive; larger is less smooth).
    pub spectral_arc_length: Option<f64>,
    /// mean_k sum_j |qdot_k - qdot_{k-1}| (rad/s).
    pub joint_variation: Option<f64>,
    /// mean_k |a_k|.
    pub control_mean: Option<f64>,
    /// mean_k |a_k - a_{k-1}|.
    pub control_variation: Option<f64>,
}

impl Metrics {
    /// The values in [`METRIC_NAMES`] order.
    pub fn as_array(&self) -> [Option<f64>; 10] {
        [
            self.normalised_duration,
            self.distance_to_direct_path,
            self.normalised_path_length,
            self.velocity_variation,
            self.velocity_peaks,
            self.jerk_variation,
            self.spectral_arc_length,
            self.joint_variation,
            self.control_mean,
            self.control_variation,
        ]
    }
}

/// A hand position or velocity: in the plane of motion (`[f64; 2]`, the simulator's) or in
/// space (`[f64; 3]`, a motion-capture recording). Every metric generalises to 3-D (lengths,
/// speeds and the distance from a line are Euclidean in any dimension), so the one
/// implementation below serves both. The plane's operations are the ones the costs use
/// (`hypot`, the 2-D cross product), so planar metrics are the same to the bit as when only
/// the plane was accepted.
pub trait Point: Copy + std::fmt::Debug {
    fn sub(self, other: Self) -> Self;
    /// Each component divided by `k` (a division, not a multiplication by 1 / k, so finite
    /// differences round as they always have).
    fn div(self, k: f64) -> Self;
    fn norm(self) -> f64;
    /// Perpendicular distance from the straight line through `start` and `end`; the distance
    /// to `start` when the line is degenerate.
    fn distance_to_line(self, start: Self, end: Self) -> f64;
    fn is_finite(self) -> bool;
}

impl Point for Vec2 {
    fn sub(self, other: Self) -> Self {
        sub2(self, other)
    }
    fn div(self, k: f64) -> Self {
        [self[0] / k, self[1] / k]
    }
    fn norm(self) -> f64 {
        norm2(self)
    }
    fn distance_to_line(self, start: Self, end: Self) -> f64 {
        distance_to_direct_path(self, start, end)
    }
    fn is_finite(self) -> bool {
        self.iter().all(|c| c.is_finite())
    }
}

impl Point for [f64; 3] {
    fn sub(self, other: Self) -> Self {
        std::array::from_fn(|i| self[i] - other[i])
    }
    fn div(self, k: f64) -> Self {
        self.map(|c| c / k)
    }
    fn norm(self) -> f64 {
        self.iter().map(|c| c * c).sum::<f64>().sqrt()
    }
    fn distance_to_line(self, start: Self, end: Self) -> f64 {
        // |r x d| / |d|, as in the plane.
        let (d, r) = (end.sub(start), self.sub(start));
        let length = d.norm();
        if length < 1e-12 {
            return r.norm();
        }
        let cross = [
            r[1] * d[2] - r[2] * d[1],
            r[2] * d[0] - r[0] * d[2],
            r[0] * d[1] - r[1] * d[0],
        ];
        cross.norm() / length
    }
    fn is_finite(self) -> bool {
        self.iter().all(|c| c.is_finite())
    }
}

/// The columns the metrics read, borrowed from a [`Trajectory`] or from a caller's arrays
/// (the Python package's `armprior.metrics`): times (s) and hand positions (m), optional hand
/// velocities (m/s; differentiated from the positions when absent), joint velocities (rad/s)
/// and actions, one row per sample, of any width.
#[derive(Debug, Clone, Copy)]
pub struct Samples<'a, P> {
    pub time: &'a [f64],
    pub position: &'a [P],
    pub velocity: Option<&'a [P]>,
    pub joint_velocity: Option<&'a [Vec<f64>]>,
    pub action: Option<&'a [Vec<f64>]>,
}

impl<'a> Samples<'a, Vec2> {
    /// The columns of a recorded trajectory.
    pub fn of(traj: &'a Trajectory) -> Self {
        Self {
            time: &traj.time,
            position: &traj.position,
            velocity: traj.velocity.as_deref(),
            joint_velocity: traj.joint_velocity.as_deref(),
            action: traj.action.as_deref(),
        }
    }
}

/// Compute every metric of `traj` toward `target`.
pub fn compute_metrics(traj: &Trajectory, target: Vec2, cfg: &MetricsConfig) -> Result<Metrics> {
    compute_metrics_of(Samples::of(traj), target, cfg)
}

/// Every metric of `samples` toward `target`, in the plane or in space. Refuses fewer than 3
/// samples, columns of unequal length, times that are not finite and strictly increasing,
/// non-finite values, and a target at the start.
pub fn compute_metrics_of<P: Point>(
    samples: Samples<P>,
    target: P,
    cfg: &MetricsConfig,
) -> Result<Metrics> {
    check_samples(&samples, target)?;
    let Samples { time, position, .. } = samples;
    let n = time.len();
    let x0 = position[0];
    let distance = target.sub(x0).norm();
    let duration = time[n - 1] - time[0];
    let velocity = match samples.velocity {
        Some(v) => v.to_vec(),
        None => differentiate(time, position),
    };
    let speed: Vec<f64> = velocity.iter().map(|&v| v.norm()).collect();
    let peak_speed = speed.iter().cloned().fold(0.0, f64::max);

    let path_length: f64 = position.windows(2).map(|w| w[1].sub(w[0]).norm()).sum();
    let mean_distance = mean(position.iter().map(|&x| x.distance_to_line(x0, target)));
    let velocity_variation = mean(velocity.windows(2).map(|w| w[1].sub(w[0]).norm()));
    let sample_rate = (n - 1) as f64 / duration;

    Ok(Metrics {
        normalised_duration: Some(duration / distance),
        distance_to_direct_path: Some(mean_distance),
        normalised_path_length: Some(path_length / distance),
        velocity_variation: Some(velocity_variation),
        velocity_peaks: Some(velocity_peaks(&speed, cfg.movement_threshold) as f64),
        jerk_variation: (peak_speed > 0.0)
            .then(|| duration * duration / peak_speed * integrated_jerk(time, &velocity)),
        spectral_arc_length: spectral_arc_length(
            &speed,
            sample_rate,
            cfg.sparc_cutoff_hz,
            cfg.sparc_amplitude_threshold,
            cfg.sparc_padding_level,
        )
        .map(|s| -s),
        joint_variation: samples.joint_velocity.map(|qd| {
            mean(qd.windows(2).map(|w| {
                w[1].iter()
                    .zip(&w[0])
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>()
            }))
        }),
        control_mean: samples
            .action
            .map(|a| mean(a[1..].iter().map(|a| euclid(a)))),
        control_variation: samples.action.map(|a| {
            mean(a[1..].windows(2).map(|w| {
                let d: Vec<f64> = w[1].iter().zip(&w[0]).map(|(x, y)| x - y).collect();
                euclid(&d)
            }))
        }),
    })
}

/// What [`compute_metrics_of`] refuses, each with what to fix.
fn check_samples<P: Point>(samples: &Samples<P>, target: P) -> Result<()> {
    let bad = |why: String| Err(Error::Trajectory(why));
    let n = samples.time.len();
    if n < 3 {
        return bad(format!("{n} samples: the metrics need at least 3"));
    }
    let rows = |name: &str, len: usize| {
        if len == n {
            Ok(())
        } else {
            bad(format!("{len} rows of {name} for {n} sample times"))
        }
    };
    rows("positions", samples.position.len())?;
    if let Some(v) = samples.velocity {
        rows("velocities", v.len())?;
    }
    for (name, column) in [
        ("joint velocities", samples.joint_velocity),
        ("actions", samples.action),
    ] {
        let Some(column) = column else { continue };
        rows(name, column.len())?;
        let width = column[0].len();
        if column.iter().any(|row| row.len() != width) {
            return bad(format!("the rows of {name} differ in length"));
        }
        if column.iter().flatten().any(|v| !v.is_finite()) {
            return bad(format!("{name} hold a non-finite value"));
        }
    }
    if samples.time.iter().any(|t| !t.is_finite()) || samples.time.windows(2).any(|w| w[1] <= w[0])
    {
        return bad("sample times must be finite and strictly increasing".into());
    }
    let finite = |points: &[P]| points.iter().all(|p| p.is_finite());
    if !finite(samples.position) || !samples.velocity.is_none_or(finite) || !target.is_finite() {
        return bad("positions, velocities and the target must be finite".into());
    }
    let start = samples.position[0];
    if target.sub(start).norm() <= 1e-9 {
        return bad(format!(
            "the target {target:?} coincides with the start {start:?}: give the target explicitly"
        ));
    }
    Ok(())
}

/// Velocity from positions by finite differences: central inside, one-sided at the ends.
pub fn differentiate<P: Point>(time: &[f64], position: &[P]) -> Vec<P> {
    let n = time.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            position[b].sub(position[a]).div(time[b] - time[a])
        })
        .collect()
}

/// Number of local maxima of `speed` between movement onset and offset: the first and last
/// samples whose speed reaches `threshold` times the peak. A sample is a maximum when it
/// rises above the one before and does not fall below the one after; the two ends of the
/// record are never counted, since the profile beyond them is unknown.
pub fn velocity_peaks(speed: &[f64], threshold: f64) -> usize {
    let peak = speed.iter().cloned().fold(0.0, f64::max);
    if peak <= 0.0 {
        return 0;
    }
    let level = threshold * peak;
    let (Some(onset), Some(offset)) = (
        speed.iter().position(|&s| s >= level),
        speed.iter().rposition(|&s| s >= level),
    ) else {
        return 0;
    };
    (onset.max(1)..=offset.min(speed.len() - 2))
        .filter(|&k| speed[k] > speed[k - 1] && speed[k] >= speed[k + 1])
        .count()
}

/// integral |d^2 v / dt^2| dt by finite differences on possibly uneven samples.
fn integrated_jerk<P: Point>(time: &[f64], velocity: &[P]) -> f64 {
    let accel: Vec<P> = time
        .windows(2)
        .zip(velocity.windows(2))
        .map(|(t, v)| v[1].sub(v[0]).div(t[1] - t[0]))
        .collect();
    // Each interval contributes |jerk| dt = |a_{k+1} - a_k| / dt * dt = |a_{k+1} - a_k|.
    accel.windows(2).map(|w| w[1].sub(w[0]).norm()).sum()
}

fn euclid(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, count) = values.fold((0.0, 0usize), |(s, c), v| (s + v, c + 1));
    if count == 0 {
        0.0
    } else {
        sum / count as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sampled(n: usize, dt: f64, x: impl Fn(f64) -> Vec2) -> Trajectory {
        let time: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let position = time.iter().map(|&t| x(t)).collect();
        Trajectory {
            time,
            position,
            ..Trajectory::default()
        }
    }

    #[test]
    fn straight_line_at_constant_speed() {
        // From (0, 0) to (1, 0) at 0.5 m/s, sampled every 0.1 s for 2 s: 21 samples.
        let traj = sampled(21, 0.1, |t| [0.5 * t, 0.0]);
        let m = compute_metrics(&traj, [1.0, 0.0], &MetricsConfig::default()).unwrap();
        assert_eq!(m.distance_to_direct_path, Some(0.0));
        assert!((m.normalised_path_length.unwrap() - 1.0).abs() < 1e-12);
        // T_move / D = 2 s / 1 m.
        assert!((m.normalised_duration.unwrap() - 2.0).abs() < 1e-12);
        // Constant velocity: no variation and no jerk.
        assert!(m.velocity_variation.unwrap() < 1e-12);
        assert!(m.jerk_variation.unwrap() < 1e-9);
        // Columns that were not recorded give null metrics.
        assert_eq!(m.joint_variation, None);
        assert_eq!(m.control_mean, None);
    }

    #[test]
    fn detour_has_the_path_length_and_distance_worked_out_by_hand() {
        // (0,0) -> (0.5,0.5) -> (1,0): two legs of sqrt(0.5) each, so the path is
        // sqrt(2) = 1.41421 times D = 1. Distances to the x axis: 0, 0.5, 0 -> mean 1/6.
        let traj = Trajectory {
            time: vec![0.0, 1.0, 2.0],
            position: vec![[0.0, 0.0], [0.5, 0.5], [1.0, 0.0]],
            ..Trajectory::default()
        };
        let m = compute_metrics(&traj, [1.0, 0.0], &MetricsConfig::default()).unwrap();
        assert!((m.normalised_path_length.unwrap() - 2f64.sqrt()).abs() < 1e-12);
        assert!((m.distance_to_direct_path.unwrap() - 1.0 / 6.0).abs() < 1e-12);
    }

    #[test]
    fn minimum_jerk_profile_has_one_velocity_peak() {
        // x(t) = 10 t^3 - 15 t^4 + 6 t^5 for a unit move in 1 s, 100 Hz.
        let traj = sampled(101, 0.01, |t| {
            [10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5), 0.0]
        });
        let m = compute_metrics(&traj, [1.0, 0.0], &MetricsConfig::default()).unwrap();
        assert_eq!(m.velocity_peaks, Some(1.0));
        assert!((m.normalised_path_length.unwrap() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn velocity_peaks_counts_each_bump_once() {
        // Two bumps with a dip that stays above the 5% onset level, and a plateau top.
        let speed = [0.0, 0.5, 1.0, 0.6, 0.8, 0.8, 0.3, 0.0];
        assert_eq!(velocity_peaks(&speed, 0.05), 2);
        assert_eq!(velocity_peaks(&[0.0; 5], 0.05), 0);
    }

    #[test]
    fn control_metrics_skip_the_reset_row() {
        // Rows 1..: actions (0.6, 0.8) and (0, 0): |a| = 1 and 0, mean 0.5; change |(-0.6, -0.8)| = 1.
        let traj = Trajectory {
            time: vec![0.0, 1.0, 2.0],
            position: vec![[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]],
            action: Some(vec![vec![0.0, 0.0], vec![0.6, 0.8], vec![0.0, 0.0]]),
            joint_velocity: Some(vec![vec![0.0, 0.0], vec![1.0, -1.0], vec![1.5, -1.0]]),
            ..Trajectory::default()
        };
        let m = compute_metrics(&traj, [1.0, 0.0], &MetricsConfig::default()).unwrap();
        assert!((m.control_mean.unwrap() - 0.5).abs() < 1e-12);
        assert!((m.control_variation.unwrap() - 1.0).abs() < 1e-12);
        // Joint changes: |1| + |-1| = 2, then |0.5| + 0 = 0.5: mean 1.25.
        assert!((m.joint_variation.unwrap() - 1.25).abs() < 1e-12);
    }

    #[test]
    fn a_detour_in_space_has_the_path_length_and_distance_worked_out_by_hand() {
        // The planar detour above stood up in the x-z plane: (0,0,0) -> (0.5,0,0.5) -> (1,0,0),
        // two legs of sqrt(0.5), distances to the x axis 0, 0.5, 0.
        let (time, position) = (
            [0.0, 1.0, 2.0],
            [[0.0, 0.0, 0.0], [0.5, 0.0, 0.5], [1.0, 0.0, 0.0]],
        );
        let samples = Samples {
            time: &time,
            position: &position,
            velocity: None,
            joint_velocity: None,
            action: None,
        };
        let m = compute_metrics_of(samples, [1.0, 0.0, 0.0], &MetricsConfig::default()).unwrap();
        assert!((m.normalised_path_length.unwrap() - 2f64.sqrt()).abs() < 1e-12);
        assert!((m.distance_to_direct_path.unwrap() - 1.0 / 6.0).abs() < 1e-12);
        assert!((m.normalised_duration.unwrap() - 2.0).abs() < 1e-12);
    }

    #[test]
    fn a_planar_reach_lifted_into_space_keeps_every_metric() {
        // The minimum-jerk reach along a diagonal, then the same path at z = 0.7 in space: the
        // 3-D metrics equal the planar ones (to rounding: hypot against a square root).
        let path = |t: f64| {
            let s = 10.0 * t.powi(3) - 15.0 * t.powi(4) + 6.0 * t.powi(5);
            [0.3 * s, 0.4 * s + 0.05 * (std::f64::consts::PI * s).sin()]
        };
        let planar = sampled(101, 0.01, path);
        let lifted: Vec<[f64; 3]> = planar.position.iter().map(|p| [p[0], p[1], 0.7]).collect();
        let cfg = MetricsConfig::default();
        let flat = compute_metrics(&planar, [0.3, 0.4], &cfg).unwrap();
        let samples = Samples {
            time: &planar.time,
            position: &lifted,
            velocity: None,
            joint_velocity: None,
            action: None,
        };
        let space = compute_metrics_of(samples, [0.3, 0.4, 0.7], &cfg).unwrap();
        for (name, (a, b)) in METRIC_NAMES
            .iter()
            .zip(flat.as_array().into_iter().zip(space.as_array()))
        {
            // The joint and control metrics are absent in both: no such columns here.
            let (Some(a), Some(b)) = (a, b) else {
                assert_eq!(a, b, "{name}");
                continue;
            };
            assert!(
                (a - b).abs() <= 1e-9 * a.abs().max(1.0),
                "{name}: {a} vs {b}"
            );
        }
        assert!(flat.spectral_arc_length.is_some() && flat.joint_variation.is_none());
    }

    #[test]
    fn samples_the_metrics_cannot_read_are_refused_with_what_to_fix() {
        let cfg = MetricsConfig::default();
        let refusal = |time: &[f64], position: &[Vec2], action: Option<&[Vec<f64>]>| {
            let samples = Samples {
                time,
                position,
                velocity: None,
                joint_velocity: None,
                action,
            };
            compute_metrics_of(samples, [1.0, 0.0], &cfg)
                .unwrap_err()
                .to_string()
        };
        let line = [[0.0, 0.0], [0.5, 0.0], [1.0, 0.0]];
        let err = refusal(&[0.0, 1.0, 2.0], &line[..2], None);
        assert!(err.contains("2 rows of positions for 3"), "{err}");
        let err = refusal(&[0.0, 1.0, 1.0], &line, None);
        assert!(err.contains("strictly increasing"), "{err}");
        let err = refusal(
            &[0.0, 1.0, 2.0],
            &[[0.0, 0.0], [f64::NAN, 0.0], [1.0, 0.0]],
            None,
        );
        assert!(err.contains("must be finite"), "{err}");
        let ragged = [vec![0.0], vec![0.0, 1.0], vec![0.0]];
        let err = refusal(&[0.0, 1.0, 2.0], &line, Some(&ragged));
        assert!(err.contains("differ in length"), "{err}");
    }

    #[test]
    fn target_at_the_start_is_an_error() {
        let traj = sampled(5, 0.1, |_| [0.2, 0.2]);
        let err = compute_metrics(&traj, [0.2, 0.2], &MetricsConfig::default()).unwrap_err();
        assert!(
            err.to_string().contains("coincides with the start"),
            "{err}"
        );
    }
}
