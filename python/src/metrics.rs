//! The movement metrics for any recorded trajectory, SPARC and the velocity peaks on a speed
//! profile alone: `armprior_common::metrics` on numpy arrays.

use armprior_common::metrics::{compute_metrics_of, Point, Samples};
use armprior_common::{Metrics, METRIC_NAMES};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{config, value_error};

/// Rows of a 2-D array as vectors (joint velocities, actions: any width).
fn rows_of(array: &PyReadonlyArray2<'_, f64>) -> Vec<Vec<f64>> {
    array
        .as_array()
        .rows()
        .into_iter()
        .map(|r| r.to_vec())
        .collect()
}

/// Rows of a 2-D array as points of dimension `D`.
fn points<const D: usize>(array: &PyReadonlyArray2<'_, f64>) -> Vec<[f64; D]> {
    array
        .as_array()
        .rows()
        .into_iter()
        .map(|r| std::array::from_fn(|j| r[j]))
        .collect()
}

/// The arrays of one `metrics` call, before their positions take a dimension.
struct Columns<'a, 'py> {
    positions: &'a PyReadonlyArray2<'py, f64>,
    velocities: Option<&'a PyReadonlyArray2<'py, f64>>,
    joint_velocity: Option<Vec<Vec<f64>>>,
    action: Option<Vec<Vec<f64>>>,
    dt: f64,
}

impl Columns<'_, '_> {
    /// The metrics with the positions as points of dimension `D`, sample k at k dt.
    fn measure<const D: usize>(
        &self,
        target: [f64; D],
        cfg: &armprior_common::config::MetricsConfig,
    ) -> PyResult<Metrics>
    where
        [f64; D]: Point,
    {
        let position = points::<D>(self.positions);
        let time: Vec<f64> = (0..position.len()).map(|k| k as f64 * self.dt).collect();
        let velocity = self.velocities.map(points::<D>);
        let samples = Samples {
            time: &time,
            position: &position,
            velocity: velocity.as_deref(),
            joint_velocity: self.joint_velocity.as_deref(),
            action: self.action.as_deref(),
        };
        compute_metrics_of(samples, target, cfg).map_err(value_error)
    }
}

fn to_dict<'py>(py: Python<'py>, metrics: &Metrics) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    for (name, value) in METRIC_NAMES.iter().zip(metrics.as_array()) {
        out.set_item(name, value)?;
    }
    Ok(out)
}

/// The ten metrics of a trajectory sampled every `dt` seconds: `positions` N x D (m, D = 2 or
/// 3), `target` D values, optional `velocities` N x D (m/s), `joint_velocities` N x J
/// (rad/s) and `actions` N x A (row 0 the action before the first sample, as armprior
/// records it), and the metrics section's keywords as JSON. The Python half checks shapes and
/// dtypes first; the core checks the rest.
#[pyfunction]
#[pyo3(signature = (positions, dt, target, velocities, joint_velocities, actions, metrics_json))]
#[allow(clippy::too_many_arguments)]
pub fn metrics<'py>(
    py: Python<'py>,
    positions: PyReadonlyArray2<'py, f64>,
    dt: f64,
    target: Vec<f64>,
    velocities: Option<PyReadonlyArray2<'py, f64>>,
    joint_velocities: Option<PyReadonlyArray2<'py, f64>>,
    actions: Option<PyReadonlyArray2<'py, f64>>,
    metrics_json: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let cfg = config::metrics_config(metrics_json)?;
    if !(dt.is_finite() && dt > 0.0) {
        return Err(value_error(format!(
            "dt = {dt}: the sample period must be positive (s)"
        )));
    }
    let columns = Columns {
        positions: &positions,
        velocities: velocities.as_ref(),
        joint_velocity: joint_velocities.as_ref().map(rows_of),
        action: actions.as_ref().map(rows_of),
        dt,
    };
    let metrics = match (positions.as_array().ncols(), target.len()) {
        (2, 2) => columns.measure([target[0], target[1]], &cfg)?,
        (3, 3) => columns.measure([target[0], target[1], target[2]], &cfg)?,
        (d, t) => {
            return Err(value_error(format!(
                "positions are N x {d} and the target has {t} values: both 2-D (the plane of \
                 motion) or both 3-D"
            )))
        }
    };
    to_dict(py, &metrics)
}

/// The spectral arc length of a speed profile sampled at `fs` Hz, in the reference
/// implementation's argument order, as a length: positive, the reference's value negated
/// (larger is less smooth), as the `spectral_arc_length` metric reports it. None for a
/// profile with no movement.
#[pyfunction]
#[pyo3(signature = (speed, fs, padlevel, fc, amp_th))]
pub fn sparc(
    speed: PyReadonlyArray1<'_, f64>,
    fs: f64,
    padlevel: u32,
    fc: f64,
    amp_th: f64,
) -> PyResult<Option<f64>> {
    let speed = speed.as_slice()?;
    if speed.iter().any(|s| !s.is_finite()) {
        return Err(value_error("the speed profile holds a non-finite value"));
    }
    if !(fs.is_finite() && fs > 0.0) {
        return Err(value_error(format!(
            "fs = {fs}: the sample rate must be positive (Hz)"
        )));
    }
    if !(fc.is_finite() && fc > 0.0) {
        return Err(value_error(format!(
            "fc = {fc}: the cut-off must be positive (Hz)"
        )));
    }
    if !(0.0..=1.0).contains(&amp_th) {
        return Err(value_error(format!(
            "amp_th = {amp_th}: the amplitude threshold is a fraction in [0, 1]"
        )));
    }
    if padlevel > 20 {
        return Err(value_error(format!(
            "padlevel = {padlevel}: at most 20 (the FFT would hold 2^20 times the samples)"
        )));
    }
    Ok(armprior_common::sparc::spectral_arc_length(speed, fs, fc, amp_th, padlevel).map(|s| -s))
}

/// Local maxima of a speed profile between movement onset and offset (the first and last
/// samples at `threshold` times the peak speed or more).
#[pyfunction]
#[pyo3(signature = (speed, threshold))]
pub fn velocity_peaks(speed: PyReadonlyArray1<'_, f64>, threshold: f64) -> PyResult<usize> {
    let speed = speed.as_slice()?;
    if speed.iter().any(|s| !s.is_finite()) {
        return Err(value_error("the speed profile holds a non-finite value"));
    }
    if !(0.0..=1.0).contains(&threshold) {
        return Err(value_error(format!(
            "threshold = {threshold}: a fraction of the peak speed in [0, 1]"
        )));
    }
    Ok(armprior_common::metrics::velocity_peaks(speed, threshold))
}
