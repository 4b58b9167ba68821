//! A trained SAC run's policy (`policy.json`) as a Python callable, acting as `armprior
//! eval` scores it: deterministically, the tanh of the Gaussian's mean.

use std::path::PathBuf;

use armprior_common::policy_net::{sac_agent_name, MlpPolicy, PolicyWeights};
use armprior_common::{Config, ACTION_DIM, OBS_DIM};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::value_error;

/// The policy of one SAC run folder, with the run's config.
#[pyclass(module = "armprior._core")]
pub struct SacPolicy {
    pub(crate) policy: MlpPolicy,
    pub(crate) config: Config,
}

#[pymethods]
impl SacPolicy {
    /// Loads `run/policy.json` and `run/config.toml` (read with the meaning they were saved
    /// with, as `armprior eval` reads them).
    #[new]
    fn new(run: PathBuf) -> PyResult<Self> {
        if !run.is_dir() {
            return Err(value_error(format!(
                "{} is not a folder: give an `armprior train` run's folder",
                run.display()
            )));
        }
        let config = Config::read_saved(&run.join("config.toml")).map_err(value_error)?;
        if config.train.algo != armprior_common::Algo::Sac {
            return Err(value_error(format!(
                "{} is a {} run: load_policy reads SAC runs (a PlaNet run plans with its \
                 model; score it with `armprior eval --policy RUN`)",
                run.display(),
                config.train.algo
            )));
        }
        let weights = PolicyWeights::read_run(&run).map_err(value_error)?;
        let policy =
            MlpPolicy::new(weights, sac_agent_name(&config.costs), false).map_err(value_error)?;
        Ok(Self { policy, config })
    }

    /// The scorecard row label, `sac (COSTS)` as `armprior eval` names it.
    #[getter]
    fn name(&self) -> String {
        use armprior_common::Policy as _;
        self.policy.name()
    }

    /// The run's env section as JSON (the keywords of the arm it learned on).
    #[getter]
    fn env_json(&self) -> String {
        serde_json::to_string(&self.config.env).expect("the env config serialises")
    }

    /// The run's cost weights as JSON.
    #[getter]
    fn costs_json(&self) -> String {
        serde_json::to_string(&self.config.costs).expect("the cost weights serialise")
    }

    /// The policy's update count when it was exported.
    #[getter]
    fn version(&self) -> u64 {
        self.policy.weights().version
    }

    /// Actions for a batch of observations (B x 21, float32): B x 3, each in [-1, 1].
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let view = obs.as_array();
        if view.ncols() != OBS_DIM {
            return Err(value_error(format!(
                "observations have {} columns; the arm's have {OBS_DIM}",
                view.ncols()
            )));
        }
        let mut out = Vec::with_capacity(view.nrows() * ACTION_DIM);
        for row in view.rows() {
            let obs: [f32; OBS_DIM] = std::array::from_fn(|k| row[k]);
            if obs.iter().any(|v| !v.is_finite()) {
                return Err(value_error("an observation holds a non-finite value"));
            }
            let (mean, log_std) = self.policy.distribution(&obs);
            // MlpPolicy::act's arithmetic with its noise at 0, so the actions are the bits
            // `armprior eval` acts with.
            out.extend((0..ACTION_DIM).map(|j| (mean[j] + log_std[j].exp() * 0.0).tanh()));
        }
        Ok(Array2::from_shape_vec((view.nrows(), ACTION_DIM), out)
            .expect("one row of actions per observation")
            .into_pyarray(py))
    }
}
