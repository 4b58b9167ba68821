"""The movement metrics of human movement analysis, for any recorded trajectory: a
simulated reach, or a person's motion capture. Computed by armprior's Rust core, the code
that fills armprior's scorecards.

The ten metrics (SPEC.md), all of which generalise to 3-D, so a trajectory recorded in
space (N x 3 positions) is measured in space; a planar one (N x 2) in the plane:

============================ ======================================================= =====
name                         definition (k indexes samples, D = |x_target - x_0|)    unit
============================ ======================================================= =====
normalised_duration          T_move / D                                              s/m
distance_to_direct_path      mean_k distance of x_k from the line x_0 -> x_target    m
normalised_path_length       sum_k |x_k - x_{k-1}| / D                               1
velocity_variation           mean_k |v_k - v_{k-1}|                                  m/s
velocity_peaks               local maxima of the speed between onset and offset      1
jerk_variation               T_move^2 / max|v| * integral |d^2 v / dt^2| dt           1
spectral_arc_length          -SPARC of the speed profile (larger is less smooth)     1
joint_variation              mean_k sum_j |qdot_k,j - qdot_{k-1},j|                  rad/s
control_mean                 mean_k |a_k| over rows 1..                              1
control_variation            mean_k |a_k - a_{k-1}| over rows 1..                    1
============================ ======================================================= =====

The last three need ``joint_velocities`` and ``actions`` and are ``None`` without them.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from . import _core

__all__ = ["metrics", "sparc", "velocity_peaks"]

#: The ``[metrics]`` section's defaults (the paper's): movement_threshold,
#: sparc_cutoff_hz, sparc_amplitude_threshold, sparc_padding_level.
METRICS_DEFAULTS = json.loads(_core.metrics_defaults())
_D = METRICS_DEFAULTS


def _array(name: str, value: Any, ndim: int) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name} must be real numbers; got dtype {array.dtype}")
    if array.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s); got shape {array.shape}")
    return np.ascontiguousarray(array, dtype=np.float64)


def metrics(
    positions: Any,
    dt: float,
    target: Any,
    joint_velocities: Any = None,
    actions: Any = None,
    *,
    velocities: Any = None,
    movement_threshold: float = _D["movement_threshold"],
    sparc_cutoff_hz: float = _D["sparc_cutoff_hz"],
    sparc_amplitude_threshold: float = _D["sparc_amplitude_threshold"],
    sparc_padding_level: int = _D["sparc_padding_level"],
) -> dict[str, float | None]:
    """The ten metrics of a trajectory sampled every ``dt`` seconds, by name.

    - ``positions``: N x 2 (m, the plane of motion) or N x 3 (m, a recording in space) hand
      positions, N >= 3;
    - ``target``: 2 or 3 values (m), as many as the positions have;
    - ``joint_velocities``: N x J (rad/s), optional;
    - ``actions``: N x A, optional; row k is the action that drove the arm to sample k, so
      row 0 (before the first sample) is not counted, as armprior records it;
    - ``velocities``: N x D hand velocities (m/s); without them the positions are
      differentiated (central differences, one-sided at the ends);
    - ``movement_threshold``: onset and offset at this fraction of the peak speed;
      ``sparc_cutoff_hz``, ``sparc_amplitude_threshold``, ``sparc_padding_level``: SPARC's
      f_c, amplitude threshold and zero-padding level. The defaults are the paper's.
    """
    positions = _array("positions", positions, 2)
    if positions.shape[1] not in (2, 3):
        raise ValueError(f"positions are N x {positions.shape[1]}: need N x 2 or N x 3 (m)")
    target = _array("target", target, 1)
    columns = {}
    for name, value in [("velocities", velocities), ("joint_velocities", joint_velocities), ("actions", actions)]:
        columns[name] = None if value is None else _array(name, value, 2)
    section = {
        "movement_threshold": float(movement_threshold),
        "sparc_cutoff_hz": float(sparc_cutoff_hz),
        "sparc_amplitude_threshold": float(sparc_amplitude_threshold),
        "sparc_padding_level": int(sparc_padding_level),
    }
    for name, value in section.items():
        if not np.isfinite(value):
            raise ValueError(f"{name} = {value}: must be finite")
    return _core.metrics(
        positions,
        float(dt),
        target.tolist(),
        columns["velocities"],
        columns["joint_velocities"],
        columns["actions"],
        json.dumps(section),
    )


def sparc(
    speed: Any,
    fs: float,
    padlevel: int = _D["sparc_padding_level"],
    fc: float = _D["sparc_cutoff_hz"],
    amp_th: float = _D["sparc_amplitude_threshold"],
) -> float | None:
    """The spectral arc length of a speed profile sampled at ``fs`` Hz, in the argument order
    of the reference implementation (Balasubramanian et al. 2015, siva82kb/SPARC), returned as
    a length: positive, the reference's value negated, larger for a less smooth movement.
    ``None`` for a profile with no movement."""
    return _core.sparc(_array("speed", speed, 1), float(fs), int(padlevel), float(fc), float(amp_th))


def velocity_peaks(speed: Any, threshold: float = _D["movement_threshold"]) -> int:
    """Local maxima of a speed profile between movement onset and offset: the first and last
    samples at ``threshold`` times the peak speed or more. The two ends of the record are
    never counted."""
    return _core.velocity_peaks(_array("speed", speed, 1), float(threshold))
