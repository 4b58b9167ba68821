//! Grid evaluation of a Python policy: `armprior_common::evaluation::evaluate`, the code
//! `armprior eval` runs, with the policy a Python callable (or a loaded SAC run, acted in
//! Rust), beside the random and human rows, as the scorecard `armprior eval` writes.

use armprior_common::evaluation::{episodes_csv, evaluate as evaluate_grid, Evaluation};
use armprior_common::grid::{grid_targets, GridSpec};
use armprior_common::scorecard::Scorecard;
use armprior_common::{Observation, Policy, RandomPolicy, ACTION_DIM};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use crate::policy::SacPolicy;
use crate::{config, value_error};

/// A Python callable `obs -> action` as a [`Policy`]. A call that raises, or returns
/// something that is not 3 finite numbers, is kept and the episode ended with a non-finite
/// action (the env refuses it), so the evaluation stops at once and the caller's exception
/// is the one raised.
struct CallablePolicy<'py> {
    callable: Bound<'py, PyAny>,
    name: String,
    error: Option<PyErr>,
}

impl CallablePolicy<'_> {
    fn call(&self, obs: &Observation) -> PyResult<[f64; ACTION_DIM]> {
        let py = self.callable.py();
        let obs = PyArray1::from_slice(py, &obs.to_array());
        let out = self.callable.call1((obs,))?;
        let numpy = py.import("numpy")?;
        let array = numpy
            .call_method1("asarray", (out, "float64"))
            .and_then(|a| a.call_method0("ravel"))
            .map_err(|e| {
                value_error(format!(
                    "the policy returned something that is not an array of numbers: {e}"
                ))
            })?;
        let array: PyReadonlyArray1<f64> = array.extract()?;
        let values = array.as_slice()?;
        let action: [f64; ACTION_DIM] = values.try_into().map_err(|_| {
            value_error(format!(
                "the policy returned {} values; an action has {ACTION_DIM}, one per joint",
                values.len()
            ))
        })?;
        Ok(action)
    }
}

impl Policy for CallablePolicy<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn act(&mut self, obs: &Observation) -> [f64; ACTION_DIM] {
        if self.error.is_some() {
            return [f64::NAN; ACTION_DIM];
        }
        match self.call(obs) {
            Ok(action) => action,
            Err(e) => {
                self.error = Some(e);
                [f64::NAN; ACTION_DIM]
            }
        }
    }
}

/// Scores `policy` toward every target of `grid` (`RINGSxSECTORS` or `X,Y;X,Y;...`), episode
/// i with seed `seed + i`, and the random policy beside it (unless `with_random` is false).
/// Returns the scorecard as `armprior eval` writes `scorecard.json` (pretty JSON), its
/// markdown table, `episodes.csv` and the config as `config.toml`.
#[pyfunction]
#[pyo3(signature = (policy, name, env_json, costs_json, metrics_json, grid, seed, with_random))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    policy: &Bound<'_, PyAny>,
    name: String,
    env_json: &str,
    costs_json: &str,
    metrics_json: &str,
    grid: &str,
    seed: u64,
    with_random: bool,
) -> PyResult<(String, String, String, String)> {
    let mut config = config::config(env_json, costs_json, metrics_json)?;
    GridSpec::parse(grid)
        .map_err(value_error)?
        .apply(&mut config.eval);
    config.train.seed = seed;
    let config = config.validated().map_err(value_error)?.into_inner();
    let (targets, _) = grid_targets(&config.env, &config.eval);
    if targets.is_empty() {
        return Err(value_error(
            "the grid has no target farther than 2 d_target from the home position",
        ));
    }
    let scored = if let Ok(mut sac) = policy.cast::<SacPolicy>().map(|p| p.borrow_mut()) {
        evaluate_grid(&config, &mut sac.policy, &targets, seed, |_| {}).map_err(value_error)?
    } else {
        if !policy.is_callable() {
            return Err(pyo3::exceptions::PyTypeError::new_err(
                "policy must be a callable obs -> action (or armprior.load_policy's result)",
            ));
        }
        let mut callable = CallablePolicy {
            callable: policy.clone(),
            name,
            error: None,
        };
        let result = evaluate_grid(&config, &mut callable, &targets, seed, |_| {});
        if let Some(error) = callable.error.take() {
            return Err(error);
        }
        result.map_err(value_error)?
    };
    let mut evaluations: Vec<Evaluation> = vec![scored];
    if with_random {
        let random = evaluate_grid(
            &config,
            &mut RandomPolicy::new(seed),
            &targets,
            seed,
            |_| {},
        )
        .map_err(value_error)?;
        evaluations.push(random);
    }
    let card = Scorecard::with_human(evaluations.iter().map(Evaluation::row));
    let json = serde_json::to_string_pretty(&card).map_err(value_error)? + "\n";
    Ok((
        json,
        card.to_markdown(),
        episodes_csv(&evaluations).map_err(value_error)?,
        config.to_toml(),
    ))
}
