"""Compaction of finished runs: their CSVs gzipped in place (``compress``), and a done run's
``monitor.csv`` replaced by one row per update (``summarize_episodes``, ``episodes_by_update.csv``),
both written atomically and byte-reproducibly, and read back as exactly as the runs wrote them."""

from __future__ import annotations

import gzip
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from clipdecay.rundir.files import (
    CSV_FILES,
    EPISODE_SUMMARY_COLUMNS,
    EPISODE_SUMMARY_FILE,
    GZIP_SUFFIX,
    LAST_EPISODES,
    MONITOR_FILE,
    RESULT_FILE,
    UPDATES_FILE,
    csv_path,
    existing_csv,
    read_monitor,
    read_updates,
)
from clipdecay.rundir.records import atomic_write_text, read_result


def compress(run_dir: Path) -> list[Path]:
    """Gzip the CSV files of a finished run in place; return the files written.

    Only a run whose ``result.json`` exists (done or failed) is touched: a running one is still
    appending rows. Each ``.gz`` is written atomically, then the plain file is removed, so a crash in
    between leaves both with the same rows. The gzip header carries no time stamp: the same run
    always compresses to the same bytes.
    """
    run_dir = Path(run_dir)
    if read_result(run_dir) is None:
        raise ValueError(f"{run_dir}: no {RESULT_FILE}; only a finished run is compressed")
    written = []
    for name in CSV_FILES:
        plain = run_dir / name
        if not plain.exists():
            continue
        target = run_dir / f"{name}{GZIP_SUFFIX}"
        _atomic_write_gzip(target, plain.read_bytes())
        plain.unlink()
        written.append(target)
    return written


def _atomic_write_gzip(target: Path, data: bytes) -> None:
    """Write ``data`` gzipped to ``target`` atomically, with no time stamp or file name in the header
    (the same bytes give the same file)."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as packed:
            packed.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def last_episodes_mean_at(
    returns: Sequence[float],
    episode_timesteps: Sequence[float],
    at_timesteps: Sequence[float],
    window: int = LAST_EPISODES,
) -> np.ndarray:
    """The mean return of the last ``window`` episodes finished at or before each of ``at_timesteps``.

    This is SB3's ``rollout/ep_rew_mean`` read at those step counts. NaN where no episode has
    finished yet. Defined here, not in the analysis, because ``episodes_by_update.csv`` stores it
    (``episodes_by_update``); ``clipdecay.analysis.metrics`` reads it from here.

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


def episodes_by_update(monitor: pd.DataFrame, updates: pd.DataFrame) -> pd.DataFrame:
    """The rows of ``episodes_by_update.csv`` (``EPISODE_SUMMARY_COLUMNS``) for a finished run.

    An episode counts for the first update whose ``timestep`` is at or after the step it ended at.
    ``last100`` is ``last_episodes_mean_at`` at each update's ``timestep``, the same floats the
    per-episode rows give there.

    :param monitor: the run's episodes as ``read_monitor`` gives them (``r`` and ``timestep``, in
        order of ``timestep``).
    :param updates: the run's ``updates.csv`` (``update`` and ``timestep``).
    :raises ValueError: the update timesteps do not increase, or an episode ended after the last
        update (its return would be in no row, and ``last100`` would not be the run's).
    """
    steps = updates["timestep"].to_numpy(dtype=np.int64)
    ends = monitor["timestep"].to_numpy(dtype=np.int64)
    returns = monitor["r"].to_numpy(dtype=float)
    if np.any(np.diff(steps) <= 0):
        raise ValueError(f"{UPDATES_FILE}: the update timesteps do not increase")
    late = int(np.sum(ends > steps[-1])) if len(steps) else len(ends)
    if late:
        last = f"the last update's timestep {steps[-1]}" if len(steps) else "any update (there is none)"
        raise ValueError(
            f"{MONITOR_FILE}: {late} episode(s) ended after {last}; a summary per update would lose them"
        )
    owner = np.searchsorted(steps, ends, side="left")  # index of the update each episode counts for
    return pd.DataFrame(
        {
            "update": updates["update"].to_numpy(dtype=np.int64),
            "timestep": steps,
            "episodes": np.bincount(owner, minlength=len(steps)).astype(np.int64),
            "return_sum": np.bincount(owner, weights=returns, minlength=len(steps)).astype(float),
            "last100": last_episodes_mean_at(returns, ends, steps),
        },
        columns=list(EPISODE_SUMMARY_COLUMNS),
    )


def episode_summary_text(summary: pd.DataFrame) -> str:
    """``summary`` as the text of ``episodes_by_update.csv``: floats as ``repr`` (read back exactly),
    an empty cell for a NaN ``last100``."""
    lines = [",".join(EPISODE_SUMMARY_COLUMNS)]
    for update, timestep, episodes, return_sum, last100 in summary[list(EPISODE_SUMMARY_COLUMNS)].itertuples(
        index=False
    ):
        mean = "" if np.isnan(last100) else repr(float(last100))
        lines.append(f"{int(update)},{int(timestep)},{int(episodes)},{float(return_sum)!r},{mean}")
    return "\n".join(lines) + "\n"


def read_episode_summary(run_dir: Path) -> pd.DataFrame:
    """A summarized run's ``episodes_by_update.csv`` (plain or gzipped), floats exactly as written."""
    frame = pd.read_csv(existing_csv(run_dir, EPISODE_SUMMARY_FILE), float_precision="round_trip")
    missing = [column for column in EPISODE_SUMMARY_COLUMNS if column not in frame.columns]
    if missing:
        raise ValueError(f"{EPISODE_SUMMARY_FILE} lacks columns {missing}")
    return frame.astype({"update": int, "timestep": int, "episodes": int, "return_sum": float, "last100": float})


def summary_headline_metrics(summary: pd.DataFrame) -> dict[str, float | int | None]:
    """``headline_metrics`` from ``episodes_by_update.csv``: ``episodes`` (exact), ``mean_all`` (the sum
    of returns over the count: equal to the per-episode mean to float rounding, about 1e-15 relative)
    and ``last100`` (the last row's: to float rounding too, since that row's mean is taken from
    running sums)."""
    count = int(summary["episodes"].sum())
    if count == 0:
        return {"episodes": 0, "mean_all": None, "last100": None}
    return {
        "episodes": count,
        "mean_all": float(summary["return_sum"].sum() / count),
        "last100": float(summary["last100"].iloc[-1]),
    }


def summary_last100_at(summary: pd.DataFrame, at_timesteps: Sequence[float]) -> np.ndarray:
    """The last-100 curve of ``episodes_by_update.csv`` read at ``at_timesteps``: the ``last100`` of the
    latest update at or before each step count, NaN before the first update (or its first episode).

    At an update's ``timestep`` this is ``last_episodes_mean_at`` of the per-episode rows, exactly;
    between updates it is a step function (the episodes that ended since are not known).
    """
    steps = summary["timestep"].to_numpy(dtype=float)
    latest = np.searchsorted(steps, np.asarray(at_timesteps, dtype=float), side="right") - 1
    values = summary["last100"].to_numpy(dtype=float)
    return np.where(latest >= 0, values[np.maximum(latest, 0)], np.nan)


def summarize_episodes(run_dir: Path) -> Path | None:
    """Replace a done run's ``monitor.csv`` by ``episodes_by_update.csv``; return the file written.

    The summary is written in the monitor's form (gzipped, with no time stamp, when the monitor was),
    atomically, and only then is the monitor removed: a crash in between leaves both, and running
    this again rewrites the same bytes. A run already summarized (no monitor, a summary) is left as
    it is (None). Kept: per update, the episodes ended, their return sum and the last-100 mean, so
    ``episodes``, ``mean_all``, ``last100`` and ``curve_mean`` stay. Lost: each episode's own return,
    length, wall time and vector index, and the monitor header's ``t_start``.

    :raises ValueError: no ``result.json`` (the run may still be writing), a run that is not done (a
        failed run keeps its episodes, which may show why), or no ``updates.csv``; also as
        ``episodes_by_update``.
    :raises FileNotFoundError: neither ``monitor.csv`` nor ``episodes_by_update.csv`` is there.
    """
    run_dir = Path(run_dir)
    result = read_result(run_dir)
    if result is None:
        raise ValueError(f"{run_dir}: no {RESULT_FILE}; only a finished run is summarized")
    if result.get("status") != "done":
        raise ValueError(
            f"{run_dir}: {RESULT_FILE} says {result.get('status')!r}; only a done run is summarized "
            "(a failed run keeps its episodes)"
        )
    monitors = [path for path in (run_dir / MONITOR_FILE, run_dir / f"{MONITOR_FILE}{GZIP_SUFFIX}") if path.exists()]
    if not monitors:
        if csv_path(run_dir, EPISODE_SUMMARY_FILE) is not None:
            return None
        raise FileNotFoundError(f"{run_dir / MONITOR_FILE} (nor {MONITOR_FILE}{GZIP_SUFFIX} or {EPISODE_SUMMARY_FILE})")
    if csv_path(run_dir, UPDATES_FILE) is None:
        raise ValueError(f"{run_dir}: no {UPDATES_FILE}; the episodes are summarized per update")
    try:
        summary = episodes_by_update(read_monitor(run_dir), read_updates(run_dir))
    except ValueError as err:
        raise ValueError(f"{run_dir}: {err}") from err
    text = episode_summary_text(summary)
    packed = csv_path(run_dir, MONITOR_FILE).name.endswith(GZIP_SUFFIX)
    target = run_dir / (f"{EPISODE_SUMMARY_FILE}{GZIP_SUFFIX}" if packed else EPISODE_SUMMARY_FILE)
    if packed:
        _atomic_write_gzip(target, text.encode())
    else:
        atomic_write_text(target, text)
    other = run_dir / (EPISODE_SUMMARY_FILE if packed else f"{EPISODE_SUMMARY_FILE}{GZIP_SUFFIX}")
    other.unlink(missing_ok=True)  # a stale copy in the other form must not be read instead
    for path in monitors:
        path.unlink()
    return target
