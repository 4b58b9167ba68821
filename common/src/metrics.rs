//! The ten movement metrics of SPEC.md, computed on a whole recorded trajectory.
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

/// Compute every metric of `traj` toward `target`.
pub fn compute_metrics(traj: &Trajectory, target: Vec2, cfg: &MetricsConfig) -> Result<Metrics> {
    let n = traj.len();
    if n < 3 {
        return Err(Error::Trajectory(format!(
            "{n} samples: the metrics need at least 3"
        )));
    }
    let x0 = traj.position[0];
    let distance = norm2(sub2(target, x0));
    if distance <= 1e-9 {
        return Err(Error::Trajectory(format!(
            "the target {target:?} coincides with the start {x0:?}: give the target explicitly"
        )));
    }
    let duration = traj.time[n - 1] - traj.time[0];
    let velocity = match &traj.velocity {
        Some(v) => v.clone(),
        None => differentiate(&traj.time, &traj.position),
    };
    let speed: Vec<f64> = velocity.iter().map(|&v| norm2(v)).collect();
    let peak_speed = speed.iter().cloned().fold(0.0, f64::max);

    let path_length: f64 = traj
        .position
        .windows(2)
        .map(|w| norm2(sub2(w[1], w[0])))
        .sum();
    let mean_distance = mean(
        traj.position
            .iter()
            .map(|&x| distance_to_direct_path(x, x0, target)),
    );
    let velocity_variation = mean(velocity.windows(2).map(|w| norm2(sub2(w[1], w[0]))));
    let sample_rate = (n - 1) as f64 / duration;

    Ok(Metrics {
        normalised_duration: Some(duration / distance),
        distance_to_direct_path: Some(mean_distance),
        normalised_path_length: Some(path_length / distance),
        velocity_variation: Some(velocity_variation),
        velocity_peaks: Some(velocity_peaks(&speed, cfg.movement_threshold) as f64),
        jerk_variation: (peak_speed > 0.0)
            .then(|| duration * duration / peak_speed * integrated_jerk(&traj.time, &velocity)),
        spectral_arc_length: spectral_arc_length(
            &speed,
            sample_rate,
            cfg.sparc_cutoff_hz,
            cfg.sparc_amplitude_threshold,
            cfg.sparc_padding_level,
        )
        .map(|s| -s),
        joint_variation: traj.joint_velocity.as_ref().map(|qd| {
            mean(qd.windows(2).map(|w| {
                w[1].iter()
                    .zip(&w[0])
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>()
            }))
        }),
        control_mean: traj
            .action
            .as_ref()
            .map(|a| mean(a[1..].iter().map(|a| euclid(a)))),
        control_variation: traj.action.as_ref().map(|a| {
            mean(a[1..].windows(2).map(|w| {
                let d: Vec<f64> = w[1].iter().zip(&w[0]).map(|(x, y)| x - y).collect();
                euclid(&d)
            }))
        }),
    })
}

/// Velocity from positions by finite differences: central inside, one-sided at the ends.
pub fn differentiate(time: &[f64], position: &[Vec2]) -> Vec<Vec2> {
    let n = time.len();
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            let dt = time[b] - time[a];
            let d = sub2(position[b], position[a]);
            [d[0] / dt, d[1] / dt]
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
fn integrated_jerk(time: &[f64], velocity: &[Vec2]) -> f64 {
    let accel: Vec<Vec2> = time
        .windows(2)
        .zip(velocity.windows(2))
        .map(|(t, v)| {
            let dt = t[1] - t[0];
            [(v[1][0] - v[0][0]) / dt, (v[1][1] - v[0][1]) / dt]
        })
        .collect();
    // Each interval contributes |jerk| dt = |a_{k+1} - a_k| / dt * dt = |a_{k+1} - a_k|.
    accel.windows(2).map(|w| norm2(sub2(w[1], w[0]))).sum()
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
    fn target_at_the_start_is_an_error() {
        let traj = sampled(5, 0.1, |_| [0.2, 0.2]);
        let err = compute_metrics(&traj, [0.2, 0.2], &MetricsConfig::default()).unwrap_err();
        assert!(
            err.to_string().contains("coincides with the start"),
            "{err}"
        );
    }
}
