//! The typed config from Python's keywords. The Python half hands each section over as JSON
//! (a dict of the keywords given); serde fills the rest with the documented defaults and
//! refuses unknown names, and the core's validation refuses bad values, so a keyword means
//! exactly what the same field means in a TOML config.

use armprior_common::config::{EnvConfig, MetricsConfig};
use armprior_common::{Config, CostWeights};
use pyo3::prelude::*;
use serde::de::DeserializeOwned;

use crate::value_error;

fn section<T: DeserializeOwned>(name: &str, json: &str) -> PyResult<T> {
    serde_json::from_str(json).map_err(|e| value_error(format!("{name}: {e}")))
}

/// The env section from its keywords, validated.
pub fn env_config(json: &str) -> PyResult<EnvConfig> {
    let env: EnvConfig = section("env", json)?;
    env.validate().map_err(value_error)?;
    Ok(env)
}

/// The cost weights from a `{name: weight}` dict, validated.
pub fn cost_weights(json: &str) -> PyResult<CostWeights> {
    let costs: CostWeights = section("costs", json)?;
    costs.validate().map_err(value_error)?;
    Ok(costs)
}

/// The metrics section from its keywords, validated.
pub fn metrics_config(json: &str) -> PyResult<MetricsConfig> {
    let metrics: MetricsConfig = section("metrics", json)?;
    metrics.validate().map_err(value_error)?;
    Ok(metrics)
}

/// A whole config from the three sections (the rest at its defaults), validated as one.
pub fn config(env_json: &str, costs_json: &str, metrics_json: &str) -> PyResult<Config> {
    let config = Config {
        env: env_config(env_json)?,
        costs: cost_weights(costs_json)?,
        metrics: metrics_config(metrics_json)?,
        ..Config::default()
    };
    Ok(config.validated().map_err(value_error)?.into_inner())
}

/// The command line's `--costs` form (`energy=0.1,smoothness=0.5`, `none`) as the JSON of its
/// weights, parsed by the CLI's own parser (`CostWeights::parse`), so both refuse the same.
#[pyfunction]
pub fn parse_costs(spec: &str) -> PyResult<String> {
    let costs = CostWeights::parse(spec).map_err(value_error)?;
    Ok(serde_json::to_string(&costs).expect("the cost weights serialise"))
}

/// The env section's defaults as JSON: the keywords `armprior/Reach-v0` takes.
#[pyfunction]
pub fn env_defaults() -> String {
    serde_json::to_string(&EnvConfig::default()).expect("the env config serialises")
}

/// The metrics section's defaults as JSON.
#[pyfunction]
pub fn metrics_defaults() -> String {
    serde_json::to_string(&MetricsConfig::default()).expect("the metrics config serialises")
}
