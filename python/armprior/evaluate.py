"""Scoring policies on the test grid, and trained armprior policies as Python callables.

:func:`evaluate` runs the evaluation ``armprior eval`` runs (the same Rust code): the policy
once toward every grid target, episode i with seed ``seed + i``, the random policy beside it,
and the human reference row, as a scorecard in the layout of the paper's Table 1. A
Stable-Baselines3 or CleanRL agent scored this way sits in the same table as armprior's own.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable

import numpy as np

from . import _core
from .env import OBS_DIM, config_json

__all__ = ["Policy", "evaluate", "load_policy"]

#: Files of a trained run's folder, which an evaluation must never overwrite.
_RUN_FILES = ("policy.json", "checkpoint", "checkpoint.old", "model.safetensors")
#: What an evaluation writes into ``out``.
_EVAL_FILES = ("scorecard.json", "scorecard.md", "episodes.csv", "config.toml")


class Policy:
    """A trained SAC run's policy (its ``policy.json``) acting as ``armprior eval`` scores it:
    deterministically, the tanh of the Gaussian's mean, computed in Rust.

    ``policy(obs)`` takes one observation (21 values) or a batch (B x 21) and returns the
    action (3 float32 values) or B x 3 actions. ``policy.env`` and ``policy.costs`` are the
    run's arm and cost weights, so ``gymnasium.make("armprior/Reach-v0", costs=policy.costs,
    **policy.env)`` is the environment it learned in.
    """

    def __init__(self, run: str | os.PathLike):
        self._core = _core.SacPolicy(os.fspath(run))
        #: The scorecard row label, ``sac (COSTS)``.
        self.name: str = self._core.name
        #: The run's ``[env]`` section, every field.
        self.env: dict[str, Any] = json.loads(self._core.env_json)
        #: The run's cost weights, by name.
        self.costs: dict[str, float] = json.loads(self._core.costs_json)
        #: The learner's update count when the policy was exported.
        self.version: int = self._core.version

    def __call__(self, obs: Any) -> np.ndarray:
        array = np.asarray(obs)
        if array.dtype.kind not in "fiu":
            raise TypeError(f"observations must be real numbers; got dtype {array.dtype}")
        single = array.ndim == 1
        batch = np.ascontiguousarray(array.reshape(1, -1) if single else array, dtype=np.float32)
        if batch.ndim != 2 or batch.shape[1] != OBS_DIM:
            raise ValueError(f"observation shape {array.shape}; expected ({OBS_DIM},) or (B, {OBS_DIM})")
        actions = self._core.act(batch)
        return actions[0] if single else actions

    def __repr__(self) -> str:
        return f"Policy({self.name!r}, version={self.version})"


def load_policy(run: str | os.PathLike) -> Policy:
    """The policy of an ``armprior train`` SAC run folder (``runs/sac-torque-none-seed0``)."""
    return Policy(run)


def _claim(out: str, overwrite: bool) -> None:
    """Refuse an ``out`` that holds a trained run, or an earlier evaluation unless
    ``overwrite``; checked before anything is evaluated."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise FileExistsError(f"out={out!r} is a file: name a folder")
    if not os.path.isdir(out):
        return
    trained = [f for f in _RUN_FILES if os.path.exists(os.path.join(out, f))]
    if trained:
        raise FileExistsError(
            f"out={out!r} is a trained run's folder ({', '.join(trained)}): "
            "an evaluation would replace its config.toml and scorecard; choose another out"
        )
    earlier = [f for f in _EVAL_FILES if os.path.exists(os.path.join(out, f))]
    if earlier and not overwrite:
        raise FileExistsError(
            f"out={out!r} holds an earlier evaluation ({', '.join(earlier)}): "
            "pass overwrite=True to replace it, or choose another out"
        )


def evaluate(
    policy: Callable[[np.ndarray], Any] | Policy,
    grid: str = "4x8",
    seed: int = 0,
    *,
    name: str | None = None,
    costs: Any = None,
    with_random: bool = True,
    out: str | os.PathLike | None = None,
    overwrite: bool = False,
    metrics: dict[str, Any] | None = None,
    **env: Any,
) -> dict:
    """Score ``policy`` on the test grid and return the scorecard (the dict
    ``armprior eval`` writes as ``scorecard.json``).

    - ``policy``: a callable from one observation (float32 array of 21) to an action (3
      numbers in [-1, 1]), e.g. ``lambda obs: model.predict(obs, deterministic=True)[0]``
      for Stable-Baselines3, or :func:`load_policy`'s result (acted in Rust);
    - ``grid``: ``"RINGSxSECTORS"`` over the target annulus (default ``"4x8"``, 32 targets)
      or ``"X,Y;X,Y;..."`` in metres;
    - ``seed``: episode i uses seed ``seed + i`` (home-pose noise, the random row's actions);
    - ``name``: the row label (default ``"python"``, or the loaded run's ``sac (COSTS)``);
    - ``costs`` and ``env`` keywords: the arm, as :class:`armprior.env.ReachEnv` takes them
      (default: a loaded run's own, else armprior's defaults); the costs only change the
      episodes' returns, not the metrics;
    - ``with_random``: score the random policy beside it, as ``armprior eval`` does;
    - ``out``: a folder to write ``scorecard.json``, ``scorecard.md``, ``episodes.csv`` and
      ``config.toml`` into, as ``armprior eval`` does (it also writes trajectories and
      plots, which this does not); a folder holding a trained run is refused, and an earlier
      evaluation unless ``overwrite``;
    - ``metrics``: ``[metrics]`` keywords (thresholds, SPARC's parameters).
    """
    if out is not None:
        out = os.fspath(out)
        _claim(out, overwrite)
    target = policy
    if isinstance(policy, Policy):
        target = policy._core
        if costs is None:
            costs = policy.costs
        if not env:
            env = dict(policy.env)
        name = name or policy.name
    elif not callable(policy):
        raise TypeError(f"policy must be a callable obs -> action; got {type(policy).__name__}")
    name = name or "python"
    if name in ("human", "random"):
        raise ValueError(f"name={name!r} is a reference row's; give the policy another name")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**64:
        raise ValueError(f"seed={seed!r}: a whole number in [0, 2^64)")
    env_json, costs_json = config_json(costs, env)
    scorecard, markdown, episodes, config = _core.evaluate(
        target,
        name,
        env_json,
        costs_json,
        json.dumps(metrics or {}),
        str(grid),
        int(seed),
        bool(with_random),
    )
    if out is not None:
        os.makedirs(out, exist_ok=True)
        for file, text in zip(_EVAL_FILES, (scorecard, markdown, episodes, config)):
            with open(os.path.join(out, file), "w", encoding="utf-8", newline="") as f:
                f.write(text)
    return json.loads(scorecard)
