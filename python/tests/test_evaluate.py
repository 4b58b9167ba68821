"""Grid evaluation: a trained SAC run scored from Python is the scorecard `armprior eval`
writes, byte for byte, whether Rust acts (load_policy) or a Python callable does."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

import armprior


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory, run_cli) -> pathlib.Path:
    """A SAC run folder as `armprior train` leaves it, made without training: the saved
    config of an evaluation (a whole config, algo sac) and a policy.json of fixed random
    weights (21 -> 16 -> 16 -> 3 + 3)."""
    root = tmp_path_factory.mktemp("sac")
    run_cli("eval", "--policy", "random", "--grid", "2x2", "--out", str(root / "eval"))
    run = root / "run"
    run.mkdir()
    (run / "config.toml").write_text((root / "eval" / "config.toml").read_text())
    rng = np.random.default_rng(7)

    def layer(inputs, outputs):
        return {
            "inputs": inputs,
            "outputs": outputs,
            "weight": rng.normal(0, 0.6, inputs * outputs).astype(np.float32).tolist(),
            "bias": rng.normal(0, 0.1, outputs).astype(np.float32).tolist(),
        }

    weights = {"version": 1234, "fc1": layer(21, 16), "fc2": layer(16, 16), "mean": layer(16, 3),
               "log_std": layer(16, 3), "log_std_bounds": [-5.0, 2.0]}
    (run / "policy.json").write_text(json.dumps(weights))
    return run


def test_a_loaded_run_scores_as_armprior_eval_scores_it(sac_run, run_cli, tmp_path):
    # The saved config came from a 2x2 evaluation: the grid is named for both.
    run_cli("eval", "--policy", str(sac_run), "--grid", "4x8", "--out", str(tmp_path / "cli"))
    policy = armprior.load_policy(sac_run)
    assert (policy.name, policy.version) == ("sac (none)", 1234)
    card = armprior.evaluate(policy, grid="4x8", out=tmp_path / "py")
    for name in ("scorecard.json", "scorecard.md", "episodes.csv"):
        assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes(), name
    assert [row["agent"] for row in card["rows"]] == ["human", "sac (none)", "random"]
    assert card == armprior.read_scorecard(tmp_path / "cli")


def test_a_python_callable_scores_as_the_same_policy_acted_in_rust(sac_run, tmp_path):
    policy = armprior.load_policy(sac_run)
    in_rust = armprior.evaluate(policy, grid="2x3", seed=5)
    calls = []

    def in_python(obs):
        calls.append(obs.shape)
        return policy(obs)

    card = armprior.evaluate(in_python, grid="2x3", seed=5, name=policy.name, **policy.env)
    assert card == in_rust
    assert calls and all(shape == (21,) for shape in calls)


def test_the_policy_acts_on_one_observation_or_a_batch(sac_run):
    policy = armprior.load_policy(sac_run)
    obs = np.random.default_rng(0).normal(size=(4, 21)).astype(np.float32)
    batch = policy(obs)
    assert batch.shape == (4, 3) and batch.dtype == np.float32
    assert np.abs(batch).max() <= 1.0
    np.testing.assert_array_equal(policy(obs[2]), batch[2])
    with pytest.raises(ValueError, match="expected"):
        policy(np.zeros(20))


def test_an_exception_in_the_policy_is_the_one_raised():
    def broken(obs):
        raise RuntimeError("the policy broke")

    with pytest.raises(RuntimeError, match="the policy broke"):
        armprior.evaluate(broken, grid="1x2")


@pytest.mark.parametrize(
    "policy, kwargs, error, words",
    [
        (lambda obs: [0.0, 0.0], {}, ValueError, "returned 2 values"),
        (lambda obs: "left", {}, ValueError, "not an array of numbers"),
        (lambda obs: [np.nan, 0, 0], {}, ValueError, "non-finite"),
        ("scripted", {}, TypeError, "callable"),
        (lambda obs: np.zeros(3), {"grid": "0x4"}, ValueError, "at least one ring"),
        (lambda obs: np.zeros(3), {"name": "human"}, ValueError, "reference row"),
        (lambda obs: np.zeros(3), {"costs": {"energy": -1}}, ValueError, "energy = -1"),
    ],
)
def test_bad_policies_and_arguments_raise(policy, kwargs, error, words):
    with pytest.raises(error) as caught:
        armprior.evaluate(policy, **{"grid": "1x2", **kwargs})
    assert words in str(caught.value), str(caught.value)


def test_an_evaluation_never_writes_over_a_run_or_unasked_over_an_evaluation(sac_run, tmp_path):
    still = lambda obs: np.zeros(3)  # noqa: E731
    with pytest.raises(FileExistsError, match="trained run"):
        armprior.evaluate(still, grid="1x2", out=sac_run)
    armprior.evaluate(still, grid="1x2", out=tmp_path / "e")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        armprior.evaluate(still, grid="1x2", out=tmp_path / "e")
    armprior.evaluate(still, grid="1x2", out=tmp_path / "e", overwrite=True)


def test_load_policy_refuses_what_is_not_a_sac_run(tmp_path):
    with pytest.raises(ValueError, match="not a folder"):
        armprior.load_policy(tmp_path / "missing")
    with pytest.raises(ValueError):
        armprior.load_policy(tmp_path)
