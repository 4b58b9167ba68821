"""The readers on files armprior wrote: the committed reproduction's sweep and a run's
curve, checked against what the sweep's own ledger says."""

from __future__ import annotations

import csv

import pytest

import armprior
from conftest import ROOT

SWEEP = ROOT / "docs" / "results" / "reproduction" / "paper" / "model-free"


def test_results_csv_has_a_row_per_done_trial_of_the_ledger():
    table = armprior.read_results_csv(SWEEP)
    with open(SWEEP / "trials.csv", newline="") as f:
        done = {row["id"] for row in csv.DictReader(f) if row["state"] == "done"}
    assert set(table["id"]) == done and len(table["id"]) == len(done)
    assert all(isinstance(s, int) for s in table["seed"])
    assert all(0.0 <= s <= 1.0 for s in table["success_rate"])
    assert all(isinstance(v, float) for v in table["normalised_duration_mean"])


def test_metrics_csv_reads_as_typed_columns():
    run = SWEEP / "runs" / armprior.read_results_csv(SWEEP)["id"][0]
    curve = armprior.read_metrics_csv(run)
    steps = curve["env_steps"]
    assert all(isinstance(s, int) for s in steps) and steps == sorted(steps)
    # Evaluations land every so often; between them the column is empty (None).
    rates = curve["eval/success_rate"]
    assert None in rates and any(isinstance(r, float) for r in rates)


def test_a_scorecard_and_episodes_written_by_evaluate_read_back(tmp_path):
    # One ring of two sectors: targets at 45 and 135 degrees.
    card = armprior.evaluate(lambda obs: [0.2, -0.1, 0.0], grid="1x2", out=tmp_path, with_random=False)
    assert armprior.read_scorecard(tmp_path) == card
    episodes = armprior.read_episodes_csv(tmp_path)
    assert episodes["agent"] == ["python"] * 2 and episodes["episode"] == [0, 1]
    assert all(isinstance(s, bool) for s in episodes["success"])


def test_readers_say_what_is_missing(tmp_path):
    with pytest.raises(FileNotFoundError, match="metrics.csv"):
        armprior.read_metrics_csv(tmp_path)
    (tmp_path / "results.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="missing column"):
        armprior.read_results_csv(tmp_path)
    (tmp_path / "scorecard.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="not a scorecard"):
        armprior.read_scorecard(tmp_path)
