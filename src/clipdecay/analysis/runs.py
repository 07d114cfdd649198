"""The record of one loaded run, whatever its layout, and the runs a folder gave.

``Run`` holds the episodes, updates and evaluations of a clipdecay run directory (``load``) or of an
SB3 / rl-zoo3 log folder (``zoo``) in the same fields, so metrics and figures do not care where it
came from; ``LoadedRuns`` holds those counted and those excluded (``ExcludedRun``) with the reason.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from clipdecay import rundir


@dataclass
class Run:
    """One finished training run, whatever its layout.

    Its training episodes are held in one of two forms; read them through ``episode_count``,
    ``returns_summary()`` and ``last100_at(timesteps)``, which take either:

    * ``episodes``: one row per finished training episode in order of ``timestep`` with columns
      ``r`` (raw return), ``l`` (length) and ``timestep`` (global env steps when it ended); None
      for a summarized run.
    * ``episode_summary``: for a clipdecay run whose ``monitor.csv`` was replaced by
      ``episodes_by_update.csv`` (``rundir.summarize_episodes``), its rows
      (``rundir.EPISODE_SUMMARY_COLUMNS``: per update, episodes ended, their return sum, the
      last-100 mean); None otherwise. Such a run's last-100 curve is known at its updates only.

    ``updates`` follows ``rundir.UPDATE_COLUMNS`` (None when the layout has none: zoo logs without
    TensorBoard events).
    ``evaluations`` has ``timestep, episode, return, length`` (None when the run did not evaluate).
    ``curve_grid`` holds the env-step counts at which the last-100 curve is read for ``curve_mean``.
    """

    suite: str
    engine: str
    env_id: str
    schedule: str
    seed: int
    path: Path
    source: str
    episodes: pd.DataFrame | None
    updates: pd.DataFrame | None
    evaluations: pd.DataFrame | None
    curve_grid: np.ndarray
    total_timesteps: int
    wall_seconds: float | None
    bootstrap_timeouts: bool | None
    versions: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    episode_summary: pd.DataFrame | None = None

    def __post_init__(self) -> None:
        if (self.episodes is None) == (self.episode_summary is None):
            raise ValueError("a Run holds either episodes or episode_summary, exactly one of them")

    @property
    def group(self) -> str:
        """The label of the table this run belongs to: ``suite/engine``."""
        return f"{self.suite}/{self.engine}"

    @property
    def summarized(self) -> bool:
        """True when the episodes are known per update only (``episode_summary``), not one by one."""
        return self.episode_summary is not None

    @property
    def episode_count(self) -> int:
        """How many training episodes finished."""
        if self.episodes is not None:
            return len(self.episodes)
        return int(self.episode_summary["episodes"].sum())

    def returns_summary(self) -> dict[str, float | int | None]:
        """``episodes``, ``mean_all`` and ``last100`` of the training returns (``rundir.headline_metrics``;
        for a summarized run ``rundir.summary_headline_metrics``, equal to float rounding)."""
        if self.episodes is not None:
            return rundir.headline_metrics(self.episodes["r"].to_numpy(dtype=float))
        return rundir.summary_headline_metrics(self.episode_summary)

    def last100_at(self, timesteps: Sequence[float]) -> np.ndarray:
        """The mean return of the last 100 episodes finished at or before each of ``timesteps`` (NaN
        before the first). For a summarized run, the value of the latest update at or before each: exact
        at the updates' timesteps (``curve_grid``), a step function between them
        (``rundir.summary_last100_at``)."""
        if self.episodes is not None:
            return rundir.last_episodes_mean_at(self.episodes["r"], self.episodes["timestep"], timesteps)
        return rundir.summary_last100_at(self.episode_summary, timesteps)


@dataclass(frozen=True)
class ExcludedRun:
    """A run directory that the analysis does not count, and why.

    ``status`` is ``incomplete`` (no ``result.json``), ``failed`` (``result.json`` says so) or
    ``unreadable`` (a file is missing or malformed, or no training episode finished).
    """

    path: Path
    status: str
    reason: str


@dataclass
class LoadedRuns:
    """The runs found under one folder: those counted, and those excluded with their reason."""

    root: Path
    runs: list[Run]
    excluded: list[ExcludedRun]


class UnreadableRun(ValueError):
    """A run folder whose files cannot be read as a run."""
