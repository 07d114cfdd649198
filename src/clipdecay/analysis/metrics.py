"""Per-run metrics: the readings of the paper's two Table 1 columns (``docs/analysis.md``).

``mean_all`` and ``last100`` come from ``clipdecay.rundir.headline_metrics`` (defined once there).
The paper does not say which reading its "entire training" column is, so three are computed:
``mean_all``, ``curve_mean`` and ``eval_mean``; its "last 100 episodes" column is ``last100``, and
``eval_last`` (the final evaluation, rl-zoo3's benchmark reading) is shown beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from clipdecay import rundir
from clipdecay.analysis.load import Run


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


def last_episodes_mean_at(
    returns: Sequence[float],
    episode_timesteps: Sequence[float],
    at_timesteps: Sequence[float],
    window: int = rundir.LAST_EPISODES,
) -> np.ndarray:
    """The mean return of the last ``window`` episodes finished at or before each of ``at_timesteps``.

    This is SB3's ``rollout/ep_rew_mean`` read at those step counts. NaN where no episode has
    finished yet.

    :param returns: episode returns, in order of ``episode_timesteps``.
    :param episode_timesteps: the global env step at which each episode ended (non-decreasing).
    :param at_timesteps: the step counts at which to read the rolling mean.
    :param window: how many of the latest episodes are averaged (100: the paper's and SB3's).
    """
    values = np.asarray(returns, dtype=float)
    ends = np.asarray(episode_timesteps, dtype=float)
    finished = np.searchsorted(ends, np.asarray(at_timesteps, dtype=float), side="right")
    first = np.maximum(finished - window, 0)
    sums = np.concatenate([[0.0], np.cumsum(values)])
    with np.errstate(invalid="ignore", divide="ignore"):
        means = (sums[finished] - sums[first]) / (finished - first)
    return np.where(finished > 0, means, np.nan)


def curve_mean(
    returns: Sequence[float], episode_timesteps: Sequence[float], grid_timesteps: Sequence[float]
) -> float | None:
    """The mean over ``grid_timesteps`` of the last-100 rolling mean (grid points before the first
    finished episode are skipped, as SB3 logs no ``ep_rew_mean`` there). None if none is left.

    :param returns: episode returns, in order of ``episode_timesteps``.
    :param episode_timesteps: the global env step at which each episode ended.
    :param grid_timesteps: where the curve is read: each update's ``timestep`` for clipdecay runs.
    """
    curve = last_episodes_mean_at(returns, episode_timesteps, grid_timesteps)
    curve = curve[~np.isnan(curve)]
    return float(curve.mean()) if curve.size else None


def evaluation_metrics(evaluations: pd.DataFrame | None) -> dict[str, float | None]:
    """``eval_mean`` (mean over evaluations of each evaluation's mean return) and ``eval_last``
    (the mean return of the last evaluation); None for both without evaluations.

    :param evaluations: rows ``timestep, episode, return, length`` (``evaluations.csv``), or None.
    """
    if evaluations is None or evaluations.empty:
        return {"eval_mean": None, "eval_last": None}
    per_evaluation = evaluations.groupby("timestep", sort=True)["return"].mean()
    return {"eval_mean": float(per_evaluation.mean()), "eval_last": float(per_evaluation.iloc[-1])}


def run_metrics(run: Run) -> dict[str, float | int | None]:
    """Every metric of ``METRICS`` for one run, plus its episode count.

    :param run: a loaded run.
    """
    returns = run.episodes["r"].to_numpy(dtype=float)
    headline = rundir.headline_metrics(returns)
    return {
        "episodes": headline["episodes"],
        "mean_all": headline["mean_all"],
        "curve_mean": curve_mean(returns, run.episodes["timestep"].to_numpy(dtype=float), run.curve_grid),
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
