"""The single environment: Gymnasium's checker, the Rust env's episodes bit for bit, seeds,
the info, and refusals."""

from __future__ import annotations

import csv

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import armprior
from armprior.env import ReachEnv

COSTS = {"energy": 0.1, "smoothness": 0.5, "continuity": 0.2}
COSTS_FLAG = "energy=0.1,smoothness=0.5,continuity=0.2"


@pytest.mark.parametrize("control", ["torque", "velocity"])
def test_gymnasiums_env_checker_passes(control):
    env = gymnasium.make(armprior.ENV_ID, control=control, costs=COSTS)
    check_env(env.unwrapped, skip_render_check=True)


def read_rollout(path):
    episodes: dict[int, list[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            episodes.setdefault(int(row["episode"]), []).append(row)
    return episodes


def obs_of(row) -> np.ndarray:
    return np.array([float(row[f"o{k}"]) for k in range(21)], dtype=np.float32)


@pytest.mark.parametrize("control", ["torque", "velocity"])
@pytest.mark.parametrize("policy", ["random", "scripted"])
def test_the_python_env_replays_the_cli_rollout_bit_for_bit(control, policy, run_cli, tmp_path):
    # The CLI's episodes (the Rust env, driven by a Rust policy) replayed here with the same
    # episode seeds and actions: every observation, reward and cost must be the same number.
    out = tmp_path / "rollout.csv"
    run_cli("rollout", "--policy", policy, "--control", control, "--costs", COSTS_FLAG,
            "--episodes", "3", "--seed", "11", "--out", str(out))
    episodes = read_rollout(out)
    assert sorted(episodes) == [0, 1, 2]
    env = ReachEnv(control=control, costs=COSTS)
    ends = []
    for rows in episodes.values():
        obs, info = env.reset(seed=int(rows[0]["seed"]))
        assert info["episode_seed"] == int(rows[0]["seed"])
        np.testing.assert_array_equal(obs, obs_of(rows[0]))
        for row in rows[1:]:
            action = np.array([float(row[f"a{j}"]) for j in (1, 2, 3)])
            obs, reward, terminated, truncated, info = env.step(action)
            np.testing.assert_array_equal(obs, obs_of(row))
            assert reward == float(row["reward"])
            assert info["task_reward"] == float(row["task_reward"])
            assert info["cost_penalty"] == float(row["cost_penalty"])
            for name in armprior.COST_NAMES:
                assert info["costs"][name] == float(row[name]), name
            assert (terminated, truncated) == (row["terminated"] == "true", row["truncated"] == "true")
        ends.append("terminated" if terminated else "truncated")
    # The scripted reach ends its episodes at the target; random actions run out of time.
    if policy == "scripted" and control == "torque":
        assert ends == ["terminated"] * 3
    if policy == "random":
        assert ends == ["truncated"] * 3


def test_reset_with_a_seed_repeats_and_later_resets_take_the_next_seeds():
    env = ReachEnv()
    first, info = env.reset(seed=5)
    assert info["episode_seed"] == 5
    following, info = env.reset()
    assert info["episode_seed"] == 6
    np.testing.assert_array_equal(following, env.reset(seed=6)[0])
    np.testing.assert_array_equal(first, env.reset(seed=5)[0])
    # Different seeds draw different targets (indices 16-17).
    assert not np.array_equal(first[16:18], following[16:18])


def test_the_info_adds_up_to_the_reward():
    env = ReachEnv(costs=COSTS)
    env.reset(seed=3)
    for _ in range(10):
        obs, reward, terminated, truncated, info = env.step(np.array([0.8, -0.5, 0.3]))
        assert set(info) == {"task_reward", "cost_penalty", "costs", "distance", "elapsed_steps", "success"}
        penalty = sum(COSTS.get(name, 0.0) * value for name, value in info["costs"].items())
        assert abs(info["cost_penalty"] - penalty) < 1e-12
        assert reward == info["task_reward"] - info["cost_penalty"]
        assert info["success"] == terminated
        assert all(0.0 <= v <= 1.0 for v in info["costs"].values())
    assert info["elapsed_steps"] == 10
    # The hand position is in the observation, and the distance is to the target.
    assert abs(info["distance"] - float(np.hypot(*(obs[12:14] - obs[16:18])))) < 1e-6


def test_every_env_field_is_a_keyword_and_a_given_target_is_reached_for():
    fields = armprior.env_defaults()
    assert {"control", "plane", "link_masses", "torque_limits", "episode_steps"} <= set(fields)
    env = ReachEnv(episode_steps=5, torque_limits=[12.0, 5.0, 1.5], plane="vertical")
    assert env.env_config["episode_steps"] == 5 and env.env_config["plane"] == "vertical"
    obs, _ = env.reset(seed=0, options={"target": (0.3, 0.4)})
    np.testing.assert_array_equal(obs[16:18], np.float32([0.3, 0.4]))
    for step in range(5):
        *_, truncated, _ = env.step(np.zeros(3))
    assert truncated


@pytest.mark.parametrize(
    "make, error, words",
    [
        (lambda: ReachEnv(costs={"enrgy": 0.1}), ValueError, "unknown cost 'enrgy'"),
        (lambda: ReachEnv(costs={"energy": -0.1}), ValueError, "energy = -0.1"),
        (lambda: ReachEnv(costs="energy=x"), ValueError, "not a number"),
        (lambda: ReachEnv(costs="energy=0.1,energy=0.2"), ValueError, "given twice"),
        (lambda: ReachEnv(costs={"energy": float("nan")}), ValueError, "must be finite"),
        (lambda: ReachEnv(link_mass=[1, 1, 1]), TypeError, "unknown env keyword(s) 'link_mass'"),
        (lambda: ReachEnv(link_masses=[1.0, -0.7, 0.3]), ValueError, "link_masses"),
        (lambda: ReachEnv(control="force"), ValueError, "force"),
        (lambda: ReachEnv(gravity=float("inf")), ValueError, "gravity = inf: must be finite"),
    ],
)
def test_bad_configs_say_what_to_fix(make, error, words):
    with pytest.raises(error, match=None) as caught:
        make()
    assert words in str(caught.value), str(caught.value)


@pytest.mark.parametrize(
    "action, error, words",
    [
        (np.zeros(2), ValueError, "action shape (2,); expected (3,)"),
        (np.zeros((1, 3)), ValueError, "action shape (1, 3)"),
        (np.array(["a", "b", "c"]), TypeError, "real numbers"),
        (np.array([0.1, np.nan, 0.0]), ValueError, "finite"),
        ([None, 1, 2], TypeError, "real numbers"),
    ],
)
def test_bad_actions_raise_and_leave_the_episode_as_it_was(action, error, words):
    env, twin = ReachEnv(), ReachEnv()
    env.reset(seed=1), twin.reset(seed=1)
    with pytest.raises(error) as caught:
        env.step(action)
    assert words in str(caught.value), str(caught.value)
    np.testing.assert_array_equal(env.step(np.ones(3))[0], twin.step(np.ones(3))[0])


def test_a_float32_action_is_taken_as_its_float64_value():
    env, twin = ReachEnv(), ReachEnv()
    env.reset(seed=2), twin.reset(seed=2)
    a32 = np.array([0.3, -0.7, 0.9], dtype=np.float32)
    np.testing.assert_array_equal(env.step(a32)[0], twin.step(a32.astype(np.float64))[0])


def test_stepping_an_ended_episode_says_to_reset():
    env = ReachEnv(episode_steps=1)
    env.reset(seed=0)
    env.step(np.zeros(3))
    with pytest.raises(ValueError, match="call reset first"):
        env.step(np.zeros(3))


def test_rollout_refuses_to_write_over_a_file_unasked(armprior_bin, tmp_path):
    import subprocess

    out = tmp_path / "steps.csv"
    out.write_text("kept\n")
    args = [armprior_bin, "rollout", "--episodes", "1", "--out", str(out)]
    refused = subprocess.run(args, capture_output=True, text=True)
    assert refused.returncode != 0 and "--overwrite" in refused.stderr
    assert out.read_text() == "kept\n"
    assert subprocess.run([*args, "--overwrite"], capture_output=True).returncode == 0
    assert out.read_text().startswith("episode,seed,step,a1,a2,a3,reward,")


def test_costs_in_the_command_lines_form_mean_what_they_mean_there():
    env = ReachEnv(costs="energy=0.1, smoothness=0.5")
    assert env.costs == {"duration": 0.0, "energy": 0.1, "directness": 0.0, "smoothness": 0.5, "continuity": 0.0}
    assert ReachEnv(costs="none").costs == ReachEnv().costs
