"""Readers for what armprior writes, as plain Python (no pandas).

- :func:`read_scorecard`: ``scorecard.json`` (``armprior eval``, a run's final score, the
  ``scorecards/`` of a run) as the dict it holds.
- :func:`read_metrics_csv`: a run's learning curve ``metrics.csv``.
- :func:`read_results_csv`: a sweep's ``results.csv``, one row per trial.
- :func:`read_episodes_csv`: an evaluation's ``episodes.csv``, one row per agent and target.

The CSV readers return ``{column: list}`` in the file's column order, each cell as the
value it was written as: a whole number as ``int``, a number as ``float``, ``true`` and
``false`` as ``bool``, an empty cell (a value not recorded) as ``None``, and text as ``str``.
``numpy.asarray(table["eval/success_rate"], dtype=float)`` makes a column an array (``None``
becomes ``nan``).
"""

from __future__ import annotations

import csv
import json
import os
from typing import Any

__all__ = ["read_episodes_csv", "read_metrics_csv", "read_results_csv", "read_scorecard"]


def _cell(text: str) -> Any:
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _file(path: str | os.PathLike, name: str) -> str:
    """``path`` itself, or ``path/name`` when ``path`` is a folder."""
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, name)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"{path}: no such file (expected armprior's {name})")
    return path


def _read_csv(path: str | os.PathLike, name: str, required: tuple[str, ...]) -> dict[str, list]:
    path = _file(path, name)
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise ValueError(f"{path}: empty file (expected a header line)")
    header, body = rows[0], rows[1:]
    missing = [c for c in required if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)}; is it a {name}?")
    table: dict[str, list] = {column: [] for column in header}
    for line, row in enumerate(body, start=2):
        if len(row) != len(header):
            raise ValueError(f"{path}:{line}: {len(row)} cells under {len(header)} columns")
        for column, text in zip(header, row):
            table[column].append(_cell(text))
    return table


def read_scorecard(path: str | os.PathLike) -> dict:
    """A scorecard: ``{"rows": [{"agent", "episodes", "success_rate", "metrics": {name:
    {"min", "max", "mean"} or None}}, ...]}``, with the human reference row among the rows.
    ``path`` is the file or a folder holding ``scorecard.json``."""
    path = _file(path, "scorecard.json")
    with open(path, encoding="utf-8") as f:
        card = json.load(f)
    if not isinstance(card, dict) or not isinstance(card.get("rows"), list):
        raise ValueError(f"{path}: not a scorecard (no list of rows)")
    return card


def read_metrics_csv(path: str | os.PathLike) -> dict[str, list]:
    """A run's learning curve: one row per logging interval (``env_steps``, ``updates``,
    ``seconds``, training statistics, ``eval/success_rate`` where an evaluation landed).
    ``path`` is the file or the run's folder."""
    return _read_csv(path, "metrics.csv", ("env_steps",))


def read_results_csv(path: str | os.PathLike) -> dict[str, list]:
    """A sweep's results: one row per finished trial (``id``, ``costs``, ``weight``,
    ``seed``, ``success_rate``, each metric's ``_mean``, ``_min`` and ``_max``, ...).
    ``path`` is the file or the sweep's folder."""
    return _read_csv(path, "results.csv", ("id", "seed"))


def read_episodes_csv(path: str | os.PathLike) -> dict[str, list]:
    """An evaluation's episodes: one row per agent and target, with every metric.
    ``path`` is the file or the evaluation's folder."""
    return _read_csv(path, "episodes.csv", ("agent", "episode"))
