//! The reaching arm for Python: [`Env`], one arm, and [`VecEnv`], N arms stepped in one call
//! with the GIL released. Both are `armprior_common::ReachEnv` itself; the Gymnasium classes
//! in `python/armprior/env.py` wrap them.

use armprior_common::{ReachEnv, Step, ACTION_DIM, COST_NAMES, OBS_DIM};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{config, value_error};

/// One arm: `reset(seed)` and `step(action)` as `ReachEnv` has them.
#[pyclass(module = "armprior._core")]
pub struct Env {
    env: ReachEnv,
}

#[pymethods]
impl Env {
    /// The arm of the env section `env_json` (JSON keywords; the rest at their defaults) with
    /// the cost weights `costs_json`.
    #[new]
    fn new(env_json: &str, costs_json: &str) -> PyResult<Self> {
        let env = config::env_config(env_json)?;
        let costs = config::cost_weights(costs_json)?;
        Ok(Self {
            env: ReachEnv::new(env, costs),
        })
    }

    /// Start the episode of seed `seed` (its target drawn from the seed): the observation and
    /// |x_target - x_ini| (m).
    fn reset<'py>(&mut self, py: Python<'py>, seed: u64) -> (Bound<'py, PyArray1<f32>>, f64) {
        let (obs, info) = self.env.reset(seed);
        (PyArray1::from_slice(py, &obs.to_array()), info.distance)
    }

    /// Start an episode toward `target` (m); `seed` drives the home-pose noise, if any.
    fn reset_to<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        target: [f64; 2],
    ) -> PyResult<(Bound<'py, PyArray1<f32>>, f64)> {
        let (obs, info) = self.env.reset_to(seed, target).map_err(value_error)?;
        Ok((PyArray1::from_slice(py, &obs.to_array()), info.distance))
    }

    /// One control period under `action` (3 values, clipped to [-1, 1]): observation,
    /// reward, terminated, truncated and the info dict.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArray1<'py, f64>,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let action = action_of(action.as_slice()?)?;
        let step = self.env.step(&action).map_err(value_error)?;
        Ok((
            PyArray1::from_slice(py, &step.obs.to_array()),
            step.reward,
            step.terminated,
            step.truncated,
            step_info(py, &step)?,
        ))
    }
}

fn action_of(values: &[f64]) -> PyResult<[f64; ACTION_DIM]> {
    <[f64; ACTION_DIM]>::try_from(values).map_err(|_| {
        value_error(format!(
            "an action has {ACTION_DIM} values, one per joint; got {}",
            values.len()
        ))
    })
}

/// The info of one step: the task reward, the weighted penalty, each cost unweighted, the
/// distance to the target (m), the steps taken and whether the hand reached the target.
fn step_info<'py>(py: Python<'py>, step: &Step) -> PyResult<Bound<'py, PyDict>> {
    let info = PyDict::new(py);
    info.set_item("task_reward", step.info.task_reward)?;
    info.set_item("cost_penalty", step.info.cost_penalty)?;
    let costs = PyDict::new(py);
    for (name, value) in COST_NAMES.iter().zip(step.info.costs.as_array()) {
        costs.set_item(name, value)?;
    }
    info.set_item("costs", costs)?;
    info.set_item("distance", step.info.distance)?;
    info.set_item("elapsed_steps", step.info.elapsed_steps)?;
    info.set_item("success", step.terminated)?;
    Ok(info)
}

/// How a [`VecEnv`] restarts an arm whose episode ended (Gymnasium's `AutoresetMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Autoreset {
    /// The step after the end resets the arm (its action unused, reward 0).
    NextStep,
    /// The ending step resets the arm and returns the new episode's first observation; the
    /// ended one's last is `final_obs`.
    SameStep,
    /// No reset but the caller's (`reset` with a mask); stepping an ended arm is an error.
    Disabled,
}

impl Autoreset {
    fn parse(mode: &str) -> PyResult<Self> {
        match mode {
            "NextStep" => Ok(Self::NextStep),
            "SameStep" => Ok(Self::SameStep),
            "Disabled" => Ok(Self::Disabled),
            other => Err(value_error(format!(
                "autoreset mode {other:?}: expected NextStep, SameStep or Disabled"
            ))),
        }
    }
}

/// N arms of one config, stepped together. Arm i's episodes after `reset` with seeds s_i
/// are s_i, s_i + N, s_i + 2N, ...: the vector env's `reset(seed=s)` gives s_i = s + i, so
/// no two arms ever share an episode seed.
#[pyclass(module = "armprior._core")]
pub struct VecEnv {
    arms: Vec<ReachEnv>,
    mode: Autoreset,
    /// The seed of each arm's next automatic reset.
    next_seed: Vec<u64>,
    /// Each arm's last episode ended and it has not been reset since.
    ended: Vec<bool>,
    /// The last observation of each arm.
    obs: Vec<[f32; OBS_DIM]>,
}

/// What one `VecEnv::step` computed, before it becomes numpy arrays.
struct Batch {
    reward: Vec<f64>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    task_reward: Vec<f64>,
    cost_penalty: Vec<f64>,
    costs: Vec<f64>,
    distance: Vec<f64>,
    elapsed_steps: Vec<u32>,
    /// The arm stepped (false: it was reset instead, in NextStep mode).
    stepped: Vec<bool>,
    /// The arm's episode ended in this step and it was reset (SameStep mode).
    restarted: Vec<bool>,
    final_obs: Vec<f32>,
}

impl Batch {
    fn new(n: usize) -> Self {
        Self {
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            task_reward: vec![0.0; n],
            cost_penalty: vec![0.0; n],
            costs: vec![0.0; n * COST_NAMES.len()],
            distance: vec![0.0; n],
            elapsed_steps: vec![0; n],
            stepped: vec![false; n],
            restarted: vec![false; n],
            final_obs: vec![0.0; n * OBS_DIM],
        }
    }

    fn record(&mut self, i: usize, step: &Step) {
        self.reward[i] = step.reward;
        self.terminated[i] = step.terminated;
        self.truncated[i] = step.truncated;
        self.task_reward[i] = step.info.task_reward;
        self.cost_penalty[i] = step.info.cost_penalty;
        let width = COST_NAMES.len();
        self.costs[i * width..(i + 1) * width].copy_from_slice(&step.info.costs.as_array());
        self.distance[i] = step.info.distance;
        self.elapsed_steps[i] = step.info.elapsed_steps;
        self.stepped[i] = true;
    }
}

impl VecEnv {
    fn reset_arm(&mut self, i: usize, seed: u64) -> f64 {
        let (obs, info) = self.arms[i].reset(seed);
        self.obs[i] = obs.to_array();
        self.next_seed[i] = seed.wrapping_add(self.arms.len() as u64);
        self.ended[i] = false;
        info.distance
    }

    /// Every arm's step (or reset), without Python: runs with the GIL released.
    fn step_all(&mut self, actions: &[[f64; ACTION_DIM]]) -> armprior_common::Result<Batch> {
        let mut batch = Batch::new(self.arms.len());
        for (i, action) in actions.iter().enumerate() {
            if self.mode == Autoreset::NextStep && self.ended[i] {
                batch.distance[i] = self.reset_arm(i, self.next_seed[i]);
                continue;
            }
            let step = self.arms[i].step(action)?;
            batch.record(i, &step);
            self.obs[i] = step.obs.to_array();
            self.ended[i] = step.terminated || step.truncated;
            if self.mode == Autoreset::SameStep && self.ended[i] {
                batch.final_obs[i * OBS_DIM..(i + 1) * OBS_DIM].copy_from_slice(&self.obs[i]);
                batch.restarted[i] = true;
                self.reset_arm(i, self.next_seed[i]);
            }
        }
        Ok(batch)
    }

    fn observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let flat: Vec<f32> = self.obs.iter().flatten().copied().collect();
        rows(flat, OBS_DIM).into_pyarray(py)
    }
}

fn rows<T>(flat: Vec<T>, width: usize) -> Array2<T> {
    let n = flat.len() / width;
    Array2::from_shape_vec((n, width), flat).expect("the batch holds n whole rows")
}

#[pymethods]
impl VecEnv {
    /// `num_envs` arms of the env section `env_json` with the cost weights `costs_json`,
    /// restarting ended episodes as `autoreset_mode` says (`NextStep`, `SameStep` or
    /// `Disabled`).
    #[new]
    fn new(
        num_envs: usize,
        env_json: &str,
        costs_json: &str,
        autoreset_mode: &str,
    ) -> PyResult<Self> {
        if num_envs == 0 {
            return Err(value_error("num_envs must be at least 1"));
        }
        let env = config::env_config(env_json)?;
        let costs = config::cost_weights(costs_json)?;
        let arms: Vec<ReachEnv> = (0..num_envs)
            .map(|_| ReachEnv::new(env.clone(), costs))
            .collect();
        let obs = arms.iter().map(|a| a.observation().to_array()).collect();
        Ok(Self {
            arms,
            mode: Autoreset::parse(autoreset_mode)?,
            next_seed: vec![0; num_envs],
            ended: vec![true; num_envs],
            obs,
        })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.arms.len()
    }

    /// Reset the arms where `mask` is true, arm i to episode seed `seeds[i]`: every arm's
    /// observation (the others' unchanged) and each reset arm's |x_target - x_ini| (m; 0 for
    /// the others).
    #[allow(clippy::type_complexity)]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seeds: PyReadonlyArray1<'py, u64>,
        mask: PyReadonlyArray1<'py, bool>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f64>>)> {
        let (seeds, mask) = (seeds.as_slice()?, mask.as_slice()?);
        let n = self.arms.len();
        if seeds.len() != n || mask.len() != n {
            return Err(value_error(format!(
                "reset needs {n} seeds and a mask of {n}; got {} and {}",
                seeds.len(),
                mask.len()
            )));
        }
        let mut distance = vec![0.0; n];
        for i in (0..n).filter(|&i| mask[i]) {
            distance[i] = self.reset_arm(i, seeds[i]);
        }
        Ok((self.observations(py), distance.into_pyarray(py)))
    }

    /// Step every arm under `actions` (N x 3, each clipped to [-1, 1]) with the GIL
    /// released. Returns a dict of arrays: obs, reward, terminated, truncated, task_reward,
    /// cost_penalty, costs (N x 5, in COST_NAMES order), distance, elapsed_steps, stepped
    /// (false where NextStep reset the arm instead), restarted and final_obs (SameStep).
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let n = self.arms.len();
        let view = actions.as_array();
        if view.dim() != (n, ACTION_DIM) {
            return Err(value_error(format!(
                "actions have shape {:?}; expected ({n}, {ACTION_DIM})",
                view.dim()
            )));
        }
        let actions: Vec<[f64; ACTION_DIM]> = view
            .rows()
            .into_iter()
            .map(|row| std::array::from_fn(|j| row[j]))
            .collect();
        // Refused before any arm moves, so a bad batch leaves every arm where it was.
        if let Some(i) = actions
            .iter()
            .position(|a| a.iter().any(|v| !v.is_finite()))
        {
            return Err(value_error(format!(
                "the action of arm {i}, {:?}, has a non-finite component",
                actions[i]
            )));
        }
        if self.mode == Autoreset::Disabled {
            if let Some(i) = self.ended.iter().position(|&e| e) {
                return Err(value_error(format!(
                    "arm {i}'s episode ended (or never started): reset it first, \
                     reset(options={{\"reset_mask\": mask}})"
                )));
            }
        }
        let batch = py.detach(|| self.step_all(&actions)).map_err(value_error)?;
        let out = PyDict::new(py);
        out.set_item("obs", self.observations(py))?;
        out.set_item("reward", batch.reward.into_pyarray(py))?;
        out.set_item("terminated", batch.terminated.into_pyarray(py))?;
        out.set_item("truncated", batch.truncated.into_pyarray(py))?;
        out.set_item("task_reward", batch.task_reward.into_pyarray(py))?;
        out.set_item("cost_penalty", batch.cost_penalty.into_pyarray(py))?;
        out.set_item(
            "costs",
            rows(batch.costs, COST_NAMES.len()).into_pyarray(py),
        )?;
        out.set_item("distance", batch.distance.into_pyarray(py))?;
        out.set_item("elapsed_steps", batch.elapsed_steps.into_pyarray(py))?;
        out.set_item("stepped", batch.stepped.into_pyarray(py))?;
        out.set_item("restarted", batch.restarted.into_pyarray(py))?;
        out.set_item("final_obs", rows(batch.final_obs, OBS_DIM).into_pyarray(py))?;
        Ok(out)
    }
}
