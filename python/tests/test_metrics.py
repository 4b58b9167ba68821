"""The metrics on trajectories whose values are known: SPARC against the reference
implementation's printed value, a constant-speed line worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

import armprior


def test_sparc_of_a_gaussian_speed_profile_is_the_references():
    # The reference implementation (siva82kb/SPARC) gives -1.41403 for exp(-5 t^2),
    # t in [-1, 1) at 100 Hz, with its defaults (padlevel 4, fc 10 Hz, amp_th 0.05).
    t = np.arange(-1.0, 1.0, 0.01)
    assert abs(armprior.sparc(np.exp(-5 * t**2), 100.0) - 1.41403) < 5e-6


def test_sparc_of_no_movement_is_none():
    assert armprior.sparc(np.zeros(50), 100.0) is None


# A straight line at 0.5 m/s sampled every 0.125 s for 2 s (17 samples), every number exact
# in binary: T_move = 2 s, D = 1 m, path length 16 x 0.0625 = 1 m, the line itself as the
# path, central and one-sided differences all 0.5 m/s, joint velocities constant, and every
# action after row 0 (0.5, 0.5, 0.5, 0.5) of norm 1.
DT, K = 0.125, np.arange(17)
EXACT = {
    "normalised_duration": 2.0,
    "distance_to_direct_path": 0.0,
    "normalised_path_length": 1.0,
    "velocity_variation": 0.0,
    "velocity_peaks": 0.0,
    "jerk_variation": 0.0,
    "joint_variation": 0.0,
    "control_mean": 1.0,
    "control_variation": 0.0,
}


def line_columns():
    joints = np.tile([0.5, -0.25, 1.0], (17, 1))
    actions = np.tile([0.5, 0.5, 0.5, 0.5], (17, 1))
    actions[0] = 0.0
    return joints, actions


@pytest.mark.parametrize(
    "positions, target",
    [
        (np.stack([0.0625 * K, np.zeros(17)], axis=1), [1.0, 0.0]),
        (np.stack([np.zeros(17), np.zeros(17), 0.0625 * K], axis=1), [0.0, 0.0, 1.0]),
    ],
    ids=["plane", "space"],
)
def test_the_metrics_of_a_constant_speed_line_are_exact(positions, target):
    joints, actions = line_columns()
    m = armprior.metrics(positions, DT, target, joint_velocities=joints, actions=actions)
    assert list(m) == list(armprior.METRIC_NAMES)
    for name, value in EXACT.items():
        assert m[name] == value, name
    assert m["spectral_arc_length"] > 0


def test_metrics_without_joints_or_actions_leave_theirs_empty():
    m = armprior.metrics(np.stack([0.0625 * K, np.zeros(17)], axis=1), DT, [1.0, 0.0])
    assert m["joint_variation"] is None and m["control_mean"] is None
    assert m["normalised_path_length"] == 1.0


def test_a_detour_in_space_measures_its_distance_from_the_line():
    # (0,0,0) -> (0.5,0,0.5) -> (1,0,0): distances 0, 0.5, 0 from the x axis, mean 1/6; path
    # sqrt(2) times D.
    m = armprior.metrics([[0, 0, 0], [0.5, 0, 0.5], [1, 0, 0]], 1.0, [1, 0, 0])
    assert abs(m["distance_to_direct_path"] - 1 / 6) < 1e-15
    assert abs(m["normalised_path_length"] - np.sqrt(2)) < 1e-15


def test_velocity_peaks_counts_each_bump():
    assert armprior.velocity_peaks([0.0, 0.5, 1.0, 0.6, 0.8, 0.8, 0.3, 0.0]) == 2
    assert armprior.velocity_peaks(np.zeros(5)) == 0


def test_the_keywords_change_what_they_name():
    # Onset and offset at 90% of the peak (1.0) are samples 2 and 5, which hold both bumps'
    # tops (1.0 and the 0.95 plateau); at 99% both are sample 2, the taller top alone.
    speed = [0.0, 0.5, 1.0, 0.6, 0.95, 0.95, 0.3, 0.0]
    assert armprior.velocity_peaks(speed, threshold=0.9) == 2
    assert armprior.velocity_peaks(speed, threshold=0.99) == 1


@pytest.mark.parametrize(
    "call, error, words",
    [
        (lambda: armprior.metrics([[0.0, 0.0]], 0.01, [1.0, 0.0]), ValueError, "need at least 3"),
        (lambda: armprior.metrics(np.zeros((5, 4)), 0.01, [1, 0, 0, 0]), ValueError, "N x 2 or N x 3"),
        (lambda: armprior.metrics(np.zeros((5, 2)), 0.01, [1, 0, 0]), ValueError, "both 2-D"),
        (lambda: armprior.metrics(np.zeros((5, 2)), 0.0, [1, 0]), ValueError, "dt = 0"),
        (lambda: armprior.metrics([[0, 0], [np.nan, 0], [1, 0]], 0.1, [1, 0]), ValueError, "finite"),
        (lambda: armprior.metrics(np.zeros((5, 2)), 0.1, [0, 0]), ValueError, "coincides"),
        (lambda: armprior.metrics([["a", "b"]] * 3, 0.1, [1, 0]), TypeError, "real numbers"),
        (lambda: armprior.metrics(np.zeros((5, 2)), 0.1, [1, 0], actions=np.zeros((4, 3))), ValueError, "4 rows of actions"),
        (lambda: armprior.metrics(np.zeros((5, 2)), 0.1, [1, 0], sparc_cutoff_hz=-1), ValueError, "sparc_cutoff_hz"),
        (lambda: armprior.sparc([1.0, np.nan], 100.0), ValueError, "non-finite"),
        (lambda: armprior.sparc(np.ones(10), 100.0, amp_th=2.0), ValueError, "amp_th"),
    ],
)
def test_bad_trajectories_raise_saying_what_to_fix(call, error, words):
    with pytest.raises(error) as caught:
        call()
    assert words in str(caught.value), str(caught.value)
