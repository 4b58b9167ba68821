"""The vector env: N arms stepped in Rust equal N single envs stepped one by one, in each
autoreset mode; refusals leave every arm where it was."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import armprior
from armprior.env import ReachEnv

COSTS = {"duration": 0.1, "directness": 0.3}
N, SEED, STEPS = 5, 40, 170  # 170 steps: every arm ends two 75-step episodes


def singles(control):
    envs = [ReachEnv(control=control, costs=COSTS) for _ in range(N)]
    obs = np.stack([env.reset(seed=SEED + i)[0] for i, env in enumerate(envs)])
    return envs, obs, [SEED + i + N for i in range(N)]


@pytest.mark.parametrize("control", ["torque", "velocity"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_the_vector_env_equals_n_single_envs_stepped_one_by_one(control, mode):
    venv = gymnasium.make_vec(armprior.ENV_ID, num_envs=N, control=control, costs=COSTS, autoreset_mode=mode)
    assert venv.metadata["autoreset_mode"] == mode
    obs, info = venv.reset(seed=SEED)
    envs, expected, next_seed = singles(control)
    np.testing.assert_array_equal(obs, expected)
    np.testing.assert_array_equal(info["episode_seed"], SEED + np.arange(N))
    rng = np.random.default_rng(0)
    ended = np.zeros(N, dtype=bool)
    ends = 0
    for _ in range(STEPS):
        actions = rng.uniform(-1, 1, (N, 3))
        obs, reward, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(envs):
            if mode == AutoresetMode.NEXT_STEP and ended[i]:
                o, _ = env.reset(seed=next_seed[i])
                next_seed[i] += N
                r, term, trunc = 0.0, False, False
                assert not info["_task_reward"][i]
            else:
                o, r, term, trunc, single_info = env.step(actions[i])
                assert info["task_reward"][i] == single_info["task_reward"]
                for name in armprior.COST_NAMES:
                    assert info["costs"][name][i] == single_info["costs"][name]
                if mode == AutoresetMode.SAME_STEP and (term or trunc):
                    np.testing.assert_array_equal(info["final_obs"][i], o)
                    assert info["_final_obs"][i]
                    o, _ = env.reset(seed=next_seed[i])
                    next_seed[i] += N
            np.testing.assert_array_equal(obs[i], o)
            assert (reward[i], terminated[i], truncated[i]) == (r, term, trunc)
        ended = terminated | truncated
        ends += int(ended.sum())
    assert ends >= 2 * N


def test_disabled_autoreset_refuses_an_ended_arm_until_its_mask_resets_it():
    venv = armprior.ReachVectorEnv(num_envs=3, autoreset_mode=AutoresetMode.DISABLED, episode_steps=2)
    venv.reset(seed=0)
    for _ in range(2):
        *_, truncated, _ = venv.step(np.zeros((3, 3)))
    assert truncated.all()
    with pytest.raises(ValueError, match="arm 0's episode ended"):
        venv.step(np.zeros((3, 3)))
    mask = np.array([True, False, True])
    obs, info = venv.reset(seed=7, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[0], ReachEnv(episode_steps=2).reset(seed=7)[0])
    np.testing.assert_array_equal(obs[2], ReachEnv(episode_steps=2).reset(seed=9)[0])
    with pytest.raises(ValueError, match="arm 1's episode ended"):
        venv.step(np.zeros((3, 3)))


@pytest.mark.parametrize(
    "actions, error, words",
    [
        (np.zeros((N, 2)), ValueError, "expected (5, 3)"),
        (np.zeros(3), ValueError, "expected (5, 3)"),
        (np.full((N, 3), "x"), TypeError, "real numbers"),
    ],
)
def test_bad_action_batches_raise(actions, error, words):
    venv = armprior.ReachVectorEnv(num_envs=N)
    venv.reset(seed=0)
    with pytest.raises(error) as caught:
        venv.step(actions)
    assert words in str(caught.value)


def test_a_non_finite_action_moves_no_arm():
    venv, twin = armprior.ReachVectorEnv(num_envs=N), armprior.ReachVectorEnv(num_envs=N)
    venv.reset(seed=3), twin.reset(seed=3)
    bad = np.zeros((N, 3))
    bad[3, 1] = np.inf
    with pytest.raises(ValueError, match="finite"):
        venv.step(bad)
    ones = np.ones((N, 3))
    np.testing.assert_array_equal(venv.step(ones)[0], twin.step(ones)[0])


def test_a_vector_env_needs_at_least_one_arm():
    with pytest.raises(ValueError, match="num_envs"):
        armprior.ReachVectorEnv(num_envs=0)
