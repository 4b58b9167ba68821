"""The reaching arm as Gymnasium environments: :class:`ReachEnv` (one arm) and
:class:`ReachVectorEnv` (N arms stepped in Rust in one call, with the GIL released).

Both take every field of the config's ``[env]`` section as a keyword (:func:`env_defaults`
lists them with their defaults; ``common/src/config/mod.rs`` documents each with its unit),
and ``costs`` as ``{"energy": 0.1, ...}`` (or ``"energy=0.1,smoothness=0.5"``, as the
command line's ``--costs``). Unknown names and bad values raise ``ValueError`` or
``TypeError`` saying what to fix.

Observation (21 float32 values, in this order):

===== ============================================= =====
index quantity                                      unit
===== ============================================= =====
0     normalised time t / T                         1
1-3   sin q1, sin q2, sin q3 (joint angles)         1
4-6   cos q1, cos q2, cos q3                        1
7-9   joint velocities qdot1..3                     rad/s
10-11 x_ini, the hand position at t = 0             m
12-13 x_t, the hand position                        m
14-15 v_t, the hand velocity                        m/s
16-17 x_target                                      m
18-20 the previous action a_{t-1} (zero at reset)   1
===== ============================================= =====

Action: 3 values in [-1, 1] (clipped), scaled per joint to ``torque_limits`` (N m) in
torque control or ``velocity_limits`` (rad/s) in velocity control.

Reward: ``r = r_task - sum_cost w_cost r_cost``; the task reward telescopes to exactly 1 over
an episode that reaches the target. ``terminated`` means success (the hand within
``target_tolerance`` of the target), the only end that stops bootstrapping; ``truncated``
means ``episode_steps`` steps ran out. ``info`` holds ``task_reward``, ``cost_penalty``
(the weighted sum subtracted), ``costs`` (each cost unweighted, in [0, 1]), ``distance``
(m), ``elapsed_steps`` and ``success``.

Seeds: ``reset(seed=s)`` starts the Rust environment's episode seed ``s`` (the seed draws
the target, and the home-pose noise if any), so the episode equals the one
``armprior rollout --seed s`` writes; each later ``reset()`` without a seed takes the next
episode seed, ``s + 1``, ``s + 2``, ... ``reset(options={"target": (x, y)})`` reaches for a
given target instead, as the evaluation grid does.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from gymnasium import Env, spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _core

__all__ = ["ReachEnv", "ReachVectorEnv", "env_defaults"]

OBS_DIM = _core.OBS_DIM
ACTION_DIM = _core.ACTION_DIM
COST_NAMES = tuple(_core.COST_NAMES)
_SEED_LIMIT = 2**64


def env_defaults() -> dict[str, Any]:
    """Every ``[env]`` field with its default: the keywords the environments take."""
    return json.loads(_core.env_defaults())


_ENV_FIELDS = tuple(env_defaults())


def _plain(name: str, value: Any) -> Any:
    """A keyword's value as JSON-ready Python (numpy scalars and arrays unwrapped), with
    non-finite numbers refused by name."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, (list, tuple)):
        return [_plain(name, v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"{name} = {value}: must be finite")
    return value


def _costs_dict(costs: Any) -> dict[str, float]:
    if costs is None:
        return {}
    if isinstance(costs, str):
        return json.loads(_core.parse_costs(costs))
    if not isinstance(costs, dict):
        raise TypeError(f"costs must be a dict such as {{'energy': 0.1}}; got {type(costs).__name__}")
    out = {}
    for name, weight in costs.items():
        if name not in COST_NAMES:
            raise ValueError(f"unknown cost {name!r}; the costs are {', '.join(COST_NAMES)}")
        if isinstance(weight, bool) or not isinstance(weight, (int, float, np.number)):
            raise TypeError(f"costs[{name!r}] = {weight!r}: a weight is a number")
        out[name] = _plain(f"costs[{name!r}]", float(weight))
    return out


def config_json(costs: Any, env: dict[str, Any]) -> tuple[str, str]:
    """The env section and the cost weights as the JSON the Rust core reads."""
    unknown = [k for k in env if k not in _ENV_FIELDS]
    if unknown:
        raise TypeError(
            f"unknown env keyword(s) {', '.join(map(repr, unknown))}; "
            f"the keywords are costs and {', '.join(_ENV_FIELDS)}"
        )
    plain = {k: _plain(k, v) for k, v in env.items()}
    return json.dumps(plain), json.dumps(_costs_dict(costs))


def _seed(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be a whole number; got {seed!r}")
    seed = int(seed)
    if not 0 <= seed < _SEED_LIMIT:
        raise ValueError(f"seed {seed}: an episode seed is in [0, 2^64)")
    return seed


def check_actions(actions: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``actions`` as a C-contiguous float64 array of ``shape``, or the exception saying why
    not (a wrong shape, a dtype that is not numbers, a non-finite value)."""
    array = np.asarray(actions)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"actions must be real numbers; got dtype {array.dtype}")
    if array.shape != shape:
        raise ValueError(f"action shape {array.shape}; expected {shape}")
    array = np.ascontiguousarray(array, dtype=np.float64)
    if not np.isfinite(array).all():
        raise ValueError(f"actions must be finite; got {array.tolist()}")
    return array


def _spaces(env_config: dict[str, Any]) -> tuple[spaces.Box, spaces.Box]:
    """The observation box of common/src/bounds.rs: t / T in [0, 1], sines, cosines and the
    previous action in [-1, 1], positions within reach of the base (with its 1e-3 slack for
    rounding), velocities unbounded."""
    reach = sum(env_config["link_lengths"]) * (1 + 1e-3)
    high = np.full(OBS_DIM, np.inf, dtype=np.float32)
    high[0:7] = 1.0
    high[10:18] = reach
    high[18:21] = 1.0
    low = -high
    low[0] = 0.0
    observation = spaces.Box(low, high, (OBS_DIM,), np.float32)
    action = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
    return observation, action


class ReachEnv(Env):
    """One arm (``gymnasium.make("armprior/Reach-v0", ...)``); the module's docstring, below,
    gives its observation, action, reward, info and seeds."""

    metadata = {"render_modes": []}

    def __init__(self, costs: Any = None, render_mode: str | None = None, **env: Any):
        if render_mode is not None:
            raise ValueError("armprior/Reach-v0 does not render; leave render_mode as None")
        self._env_json, self._costs_json = config_json(costs, env)
        self._core = _core.Env(self._env_json, self._costs_json)
        #: The env section this arm runs (every field, the defaults filled in).
        self.env_config = {**env_defaults(), **json.loads(self._env_json)}
        self.observation_space, self.action_space = _spaces(self.env_config)
        self.render_mode = None
        #: The cost weights, by name.
        self.costs = {name: 0.0 for name in COST_NAMES} | json.loads(self._costs_json)
        self._next_seed: int | None = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = _seed(seed)
        super().reset(seed=seed)
        if seed is not None:
            episode = seed
        elif self._next_seed is not None:
            episode = self._next_seed
        else:
            episode = int(self.np_random.integers(0, 2**63))
        self._next_seed = (episode + 1) % _SEED_LIMIT
        target = (options or {}).get("target")
        if target is None:
            obs, distance = self._core.reset(episode)
        else:
            target = np.asarray(target, dtype=np.float64)
            if target.shape != (2,):
                raise ValueError(f"options['target'] has shape {target.shape}; expected (2,), metres")
            obs, distance = self._core.reset_to(episode, target.tolist())
        return obs, {"distance": distance, "episode_seed": episode}

    def step(self, action):
        return self._core.step(check_actions(action, (ACTION_DIM,)))


ReachEnv.__doc__ = f"{ReachEnv.__doc__}\n{__doc__}"


class ReachVectorEnv(VectorEnv):
    """N arms in one Rust object, stepped in one call with the GIL released: numpy arrays in
    and out, no per-arm Python objects. The observation, action, reward and info are
    :class:`ReachEnv`'s, batched (``info`` holds arrays, with Gymnasium's ``_key`` masks).

    ``autoreset_mode`` is Gymnasium 1.x's ``AutoresetMode``: ``NEXT_STEP`` (the default: the
    step after an episode ends resets that arm, ignores its action and returns reward 0 with
    both flags false), ``SAME_STEP`` (the ending step resets it and returns the new episode's
    first observation; the ended episode's last is ``info["final_obs"]``, its info
    ``info["final_info"]``) or ``DISABLED`` (the caller resets ended arms with
    ``reset(options={"reset_mask": mask})``).

    Seeds: ``reset(seed=s)`` starts arm i at episode seed ``s + i``; arm i's later episodes
    take seeds ``s + i + N``, ``s + i + 2N``, ..., so every episode of the batch is the single
    environment's ``reset(seed=...)`` of that seed.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        costs: Any = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env: Any,
    ):
        if render_mode is not None:
            raise ValueError("armprior/Reach-v0 does not render; leave render_mode as None")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: need a whole number >= 1")
        mode = AutoresetMode(autoreset_mode)
        self._env_json, self._costs_json = config_json(costs, env)
        self._core = _core.VecEnv(int(num_envs), self._env_json, self._costs_json, mode.value)
        self.num_envs = int(num_envs)
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}
        self.render_mode = None
        self.env_config = {**env_defaults(), **json.loads(self._env_json)}
        self.single_observation_space, self.single_action_space = _spaces(self.env_config)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.costs = {name: 0.0 for name in COST_NAMES} | json.loads(self._costs_json)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, (int, np.integer)) else None)
        n = self.num_envs
        if seed is None:
            seeds = int(self.np_random.integers(0, 2**63)) + np.arange(n, dtype=np.uint64)
        elif isinstance(seed, (list, tuple, np.ndarray)):
            if len(seed) != n:
                raise ValueError(f"{len(seed)} seeds for {n} arms")
            seeds = np.array([_seed(s) for s in seed], dtype=np.uint64)
        else:
            base = _seed(seed)
            seeds = np.array([(base + i) % _SEED_LIMIT for i in range(n)], dtype=np.uint64)
        mask = (options or {}).get("reset_mask")
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (n,):
                raise ValueError(f"reset_mask must be {n} booleans; got {mask.dtype} {mask.shape}")
        obs, distance = self._core.reset(np.ascontiguousarray(seeds), np.ascontiguousarray(mask))
        info = {"distance": distance, "_distance": mask, "episode_seed": seeds, "_episode_seed": mask}
        return obs, info

    def step(self, actions):
        out = self._core.step(check_actions(actions, (self.num_envs, ACTION_DIM)))
        stepped, restarted = out["stepped"], out["restarted"]
        info: dict[str, Any] = {
            "distance": out["distance"],
            "_distance": np.ones(self.num_envs, dtype=bool),
        }
        step_info = {
            "task_reward": out["task_reward"],
            "cost_penalty": out["cost_penalty"],
            "costs": {name: out["costs"][:, k] for k, name in enumerate(COST_NAMES)},
            "elapsed_steps": out["elapsed_steps"],
            "success": out["terminated"],
        }
        # Keys an arm reset in this step does not have are masked out, as Gymnasium does.
        shown = stepped & ~restarted
        for key, value in step_info.items():
            info[key], info["_" + key] = value, shown
        if restarted.any():
            final_obs = np.empty(self.num_envs, dtype=object)
            for i in np.flatnonzero(restarted):
                final_obs[i] = out["final_obs"][i]
            info["final_obs"], info["_final_obs"] = final_obs, restarted
            info["final_info"] = {key: value for key, value in step_info.items()}
            info["final_info"].update({"_" + key: restarted for key in step_info})
            info["_final_info"] = restarted
        return out["obs"], out["reward"], out["terminated"], out["truncated"], info
