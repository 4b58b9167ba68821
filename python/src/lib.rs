//! `armprior._core`, the Rust half of the Python package: the arm and its costs (one
//! environment, or N stepped in one call with the GIL released), the movement metrics, grid
//! evaluation of a Python callable and trained SAC policies. The Python half
//! (`python/armprior/`) wraps these in Gymnasium's classes and checks arguments; every
//! number is computed here, by `armprior-common`, the same code the CLI runs.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

mod config;
mod env;
mod evaluate;
mod metrics;
mod policy;

/// A refusal of the core (a bad config, action, trajectory or file) as a `ValueError` that
/// carries its message.
pub(crate) fn value_error(error: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(error.to_string())
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<env::Env>()?;
    m.add_class::<env::VecEnv>()?;
    m.add_class::<policy::SacPolicy>()?;
    m.add_function(wrap_pyfunction!(metrics::metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::sparc, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::velocity_peaks, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(config::env_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(config::parse_costs, m)?)?;
    m.add_function(wrap_pyfunction!(config::metrics_defaults, m)?)?;
    m.add("SOURCE_FINGERPRINT", env!("ARMPRIOR_SOURCE_FINGERPRINT"))?;
    m.add("OBS_DIM", armprior_common::OBS_DIM)?;
    m.add("ACTION_DIM", armprior_common::ACTION_DIM)?;
    m.add("COST_NAMES", armprior_common::COST_NAMES.to_vec())?;
    m.add("METRIC_NAMES", armprior_common::METRIC_NAMES.to_vec())?;
    Ok(())
}
