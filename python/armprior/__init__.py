"""armprior from Python: the reaching arm of *Incorporating Human Priors into Deep
Reinforcement Learning for Robotic Control* as a Gymnasium environment with the five
human-prior costs, the movement metrics of human movement analysis, and grid evaluation
into the scorecards (Table 1) that ``armprior eval`` writes.

Every number is computed by armprior's Rust core (``armprior-common``), the code the
``armprior`` command line runs; this package only wraps it.

- ``gymnasium.make("armprior/Reach-v0", control="torque", costs={"energy": 0.1})``:
  one arm (:class:`armprior.env.ReachEnv`).
- ``gymnasium.make_vec("armprior/Reach-v0", num_envs=N)``: N arms stepped in Rust in one
  call with the GIL released (:class:`armprior.env.ReachVectorEnv`).
- :func:`metrics`, :func:`sparc`, :func:`velocity_peaks`: for any recorded trajectory.
- :func:`evaluate`: a policy scored on the test grid, as a scorecard.
- :func:`load_policy`: a trained SAC run as a callable.
- :func:`read_scorecard`, :func:`read_metrics_csv`, :func:`read_results_csv`,
  :func:`read_episodes_csv`: what armprior writes, as plain Python.
"""

import gymnasium

from . import _core
from .env import ReachEnv, ReachVectorEnv, env_defaults
from .evaluate import evaluate, load_policy
from .measure import metrics, sparc, velocity_peaks
from .readers import read_episodes_csv, read_metrics_csv, read_results_csv, read_scorecard

#: The fingerprint of the sources this build was made from (python/fingerprint.rs).
SOURCE_FINGERPRINT = _core.SOURCE_FINGERPRINT
#: The cost names, in the order of ``costs`` arrays.
COST_NAMES = tuple(_core.COST_NAMES)
#: The metric names, in the paper's order.
METRIC_NAMES = tuple(_core.METRIC_NAMES)

ENV_ID = "armprior/Reach-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="armprior.env:ReachEnv",
        vector_entry_point="armprior.env:ReachVectorEnv",
    )

__all__ = [
    "COST_NAMES",
    "ENV_ID",
    "METRIC_NAMES",
    "ReachEnv",
    "ReachVectorEnv",
    "SOURCE_FINGERPRINT",
    "env_defaults",
    "evaluate",
    "load_policy",
    "metrics",
    "read_episodes_csv",
    "read_metrics_csv",
    "read_results_csv",
    "read_scorecard",
    "sparc",
    "velocity_peaks",
]
