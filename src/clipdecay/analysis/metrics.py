"""Per-run metrics: the readings of the paper's two Table 1 columns (``docs/analysis.md``).

``mean_all`` and ``last100`` come from ``clipdecay.rundir.headline_metrics`` (defined once there), and
so does the last-100 rolling mean behind ``curve_mean`` (``rundir.last_episodes_mean_at``, re-exported
here), since a summarized run's ``episodes_by_update.csv`` stores it; a ``Run`` reads both from either
kind of run (``Run.returns_summary``, ``Run.last100_at``).

The paper does not say which reading its "entire training" column is, so three are computed:
``mean_all``, ``curve_mean`` and ``eval_mean``; its "last 100 episodes" column is ``last100``, and
``eval_last`` (the final evaluation, rl-zoo3's benchmark reading) is shown beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from clipdecay.analysis.runs import Run
from clipdecay.rundir import last_episodes_mean_at as last_episodes_mean_at  # re-exported, see above


@dataclass(frozen=True)
class Metric:
    """A per-run metric: its column name, a label for tables, and the paper column it reads."""

    name: str
    label: str
    paper_metric: str


ALL_TRAINING = "all_training"
LAST_100 = "last_100_episodes"
METRICS: tuple[Metric, ...] = (
    Metric("mean_all", "all training: mean over training episodes", ALL_TRAINING),
    Metric("curve_mean", "all training: mean of the last-100 curve over updates", ALL_TRAINING),
    Metric("eval_mean", "all training: mean of the periodic evaluations", ALL_TRAINING),
    Metric("last100", "last 100 training episodes", LAST_100),
    Metric("eval_last", "last evaluation (not the paper's reading)", LAST_100),
)
METRIC_NAMES: tuple[str, ...] = tuple(metric.name for metric in METRICS)
RUN_KEY_COLUMNS: tuple[str, ...] = ("group", "suite", "engine", "env_id", "schedule", "seed")


def metric(name: str) -> Metric:
    """The ``Metric`` called ``name``.

    :param name: one of ``METRIC_NAMES``.
    """
    for candidate in METRICS:
        if candidate.name == name:
            return candidate
    raise KeyError(f"unknown metric {name!r}; known: {', '.join(METRIC_NAMES)}")


def curve_mean(last100_curve: Sequence[float]) -> float | None:
    """The mean of a run's last-100 curve read at its grid (``Run.last100_at(run.curve_grid)``: each
    update's ``timestep`` for clipdecay runs). Grid points before the first finished episode (NaN)
    are skipped, as SB3 logs no ``ep_rew_mean`` there. None if none is left.

    :param last100_curve: the rolling mean of the last 100 episodes at each grid point.
    """
    curve = np.asarray(last100_curve, dtype=float)
    curve = curve[~np.isnan(curve)]
    return float(curve.mean()) if curve.size else None


def evaluation_metrics(evaluations: pd.DataFrame | None) -> dict[str, float | None]:
    """``eval_mean`` (mean over evaluations of each evaluation's mean return) and ``eval_last``
    (the mean return of the last evaluation); None for both without evaluations.

    :param evaluations: rows ``timestep, episode, return, length`` (``evaluations.csv``), or None.
    """
    if evaluations is None or evaluations.empty:
        return {"eval_mean": None, "eval_last": None}
    # numpy's mean per evaluation and over them: the same floats under pandas 2 and 3, whose groupby
    # means round differently in the last digits
    ordered = evaluations.sort_values("timestep", kind="stable")
    timesteps = ordered["timestep"].to_numpy()
    returns = ordered["return"].to_numpy(dtype=float)
    starts = np.flatnonzero(np.r_[True, timesteps[1:] != timesteps[:-1]])
    per_evaluation = np.array([chunk.mean() for chunk in np.split(returns, starts[1:])])
    return {"eval_mean": float(per_evaluation.mean()), "eval_last": float(per_evaluation[-1])}


def run_metrics(run: Run) -> dict[str, float | int | None]:
    """Every metric of ``METRICS`` for one run, plus its episode count. A run whose episodes are
    summarized per update (``episodes_by_update.csv``) gives the same values as with its
    ``monitor.csv``: ``episodes`` and ``curve_mean`` exactly, ``mean_all`` and ``last100`` to float
    rounding (``rundir.summary_headline_metrics``).

    :param run: a loaded run.
    """
    headline = run.returns_summary()
    return {
        "episodes": headline["episodes"],
        "mean_all": headline["mean_all"],
        "curve_mean": curve_mean(run.last100_at(run.curve_grid)),
        "last100": headline["last100"],
        **evaluation_metrics(run.evaluations),
    }


def metrics_table(runs: Sequence[Run]) -> pd.DataFrame:
    """One row per run: ``RUN_KEY_COLUMNS``, ``path``, ``episodes`` and every metric (NaN where a
    run has no such reading, e.g. ``eval_mean`` without evaluations).

    :param runs: loaded runs.
    """
    rows = [
        {
            "group": run.group,
            "suite": run.suite,
            "engine": run.engine,
            "env_id": run.env_id,
            "schedule": run.schedule,
            "seed": run.seed,
            "path": str(run.path),
            **run_metrics(run),
        }
        for run in runs
    ]
    columns = [*RUN_KEY_COLUMNS, "path", "episodes", *METRIC_NAMES]
    return pd.DataFrame(rows, columns=columns).astype({name: float for name in METRIC_NAMES})
