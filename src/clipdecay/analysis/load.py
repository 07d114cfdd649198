"""Load finished runs: clipdecay run directories, and through ``zoo`` SB3 / rl-zoo3 log folders.

Two layouts are read (``docs/analysis.md``, "Loading"):

* a clipdecay run directory (``spec.json`` present; format in ``clipdecay.rundir``). It counts
  only when ``result.json`` says ``done``; without ``result.json`` it is incomplete, and a
  ``failed`` one is failed: both are listed as excluded, never counted.
* an SB3 / rl-zoo3 log folder: any folder without ``spec.json`` that holds ``*monitor.csv``
  files, read by ``zoo.load_zoo_run``.

Every loaded run becomes a ``runs.Run`` with the same fields.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from clipdecay import rundir
from clipdecay.analysis.runs import ExcludedRun, LoadedRuns, Run, UnreadableRun
from clipdecay.analysis.zoo import load_zoo_run

_CLIPDECAY_SEED_FOLDER = re.compile(r"^seed_\d+$")


def load_runs(root: Path, schedule_labels: Mapping[str, str] | None = None) -> LoadedRuns:
    """Find and load every run under ``root`` (clipdecay run directories and zoo log folders).

    :param root: a folder searched recursively; it may itself be one run directory.
    :param schedule_labels: for zoo folders, the schedule of a run folder, keyed by the folder's
        name (``CartPole-v1_3``) or its path relative to ``root``; it wins over what the folder's
        own files say.
    :returns: the counted runs (sorted by group, task, schedule, seed) and the excluded ones.
    """
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"{root}: not a directory")
    runs: list[Run] = []
    excluded: list[ExcludedRun] = []
    run_dirs = sorted({path.parent for path in root.rglob(rundir.SPEC_FILE)})
    for run_dir in run_dirs:
        _load_into(run_dir, load_run_dir, runs, excluded)
    for folder in sorted({path.parent for path in root.rglob("*monitor.csv")} - set(run_dirs)):
        if _CLIPDECAY_SEED_FOLDER.match(folder.name) and (folder / rundir.MONITOR_FILE).exists():
            excluded.append(ExcludedRun(folder, "unreadable", f"{rundir.SPEC_FILE} is missing"))
            continue
        _load_into(folder, lambda f: load_zoo_run(f, root, schedule_labels), runs, excluded)
    runs.sort(key=lambda run: (run.group, run.env_id, run.schedule, run.seed, str(run.path)))
    return LoadedRuns(root=root, runs=runs, excluded=excluded)


def _load_into(folder: Path, loader: Callable[[Path], Run], runs: list[Run], excluded: list[ExcludedRun]) -> None:
    try:
        loaded = loader(folder)
    except _NotCounted as err:
        excluded.append(ExcludedRun(folder, err.status, str(err)))
        return
    except (UnreadableRun, OSError, ValueError, KeyError, yaml.YAMLError, zipfile.BadZipFile) as err:
        excluded.append(ExcludedRun(folder, "unreadable", f"{type(err).__name__}: {err}"))
        return
    if loaded.episode_count == 0:
        excluded.append(ExcludedRun(folder, "unreadable", "no training episode finished"))
        return
    runs.append(loaded)


class _NotCounted(Exception):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status = status


def load_run_dir(run_dir: Path) -> Run:
    """Read one clipdecay run directory that finished with status ``done``.

    :param run_dir: the directory holding ``spec.json``, ``monitor.csv`` (or, summarized,
        ``episodes_by_update.csv``: ``Run.episode_summary``), ``result.json`` ...
    :raises UnreadableRun, ValueError, OSError: a file is missing or malformed; a run without
        ``result.json`` or with status ``failed`` raises too (the caller lists it as excluded).
    """
    run_dir = Path(run_dir)
    payload = rundir.read_json(run_dir / rundir.SPEC_FILE)
    spec = payload["spec"]
    result = rundir.read_result(run_dir)
    if result is None:
        raise _NotCounted("incomplete", "no result.json: the run did not finish")
    if result.get("status") != "done":
        first_line = str(result.get("error") or "no error message").strip().splitlines()
        raise _NotCounted("failed", f"status {result.get('status')!r}: {first_line[0] if first_line else ''}")
    monitor_path = rundir.csv_path(run_dir, rundir.MONITOR_FILE)  # plain or gzipped (rundir.compress)
    summarized = monitor_path is None and rundir.csv_path(run_dir, rundir.EPISODE_SUMMARY_FILE) is not None
    if monitor_path is None and not summarized:
        raise UnreadableRun(f"{rundir.MONITOR_FILE} is missing (and no {rundir.EPISODE_SUMMARY_FILE})")
    monitor = summary = None
    if not summarized:
        header = pd.read_csv(monitor_path, skiprows=1, nrows=0)
        _require_columns(header, ("r", "l", "t", *rundir.MONITOR_EXTRA_COLUMNS), rundir.MONITOR_FILE)
        monitor = rundir.read_monitor(run_dir)
    updates = rundir.read_updates(run_dir) if rundir.csv_path(run_dir, rundir.UPDATES_FILE) else None
    notes = []
    if updates is None:
        if summarized:
            raise UnreadableRun(f"{rundir.UPDATES_FILE} is missing (an {rundir.EPISODE_SUMMARY_FILE} run needs it)")
        notes.append(f"no {rundir.UPDATES_FILE}: no clip-fraction curve for this run")
        grid = monitor["timestep"].to_numpy(dtype=float)
    else:
        _require_columns(
            updates, ("timestep", "progress_remaining", "clip_range", "clip_fraction"), rundir.UPDATES_FILE
        )
        grid = updates["timestep"].to_numpy(dtype=float)
    if summarized:
        summary = rundir.read_episode_summary(run_dir)
        if not np.array_equal(summary["timestep"].to_numpy(dtype=float), grid):
            raise UnreadableRun(f"{rundir.EPISODE_SUMMARY_FILE}: its timesteps are not those of {rundir.UPDATES_FILE}")
        notes.append(
            f"episodes summarized per update ({rundir.EPISODE_SUMMARY_FILE}): "
            "the last-100 curve is known at each update's timestep only"
        )
    evaluations = rundir.read_evaluations(run_dir)
    if evaluations is not None:
        _require_columns(evaluations, rundir.EVALUATION_COLUMNS, rundir.EVALUATIONS_FILE)
    return Run(
        suite=str(spec["suite"]),
        engine=str(spec["engine"]),
        env_id=str(spec["env_id"]),
        schedule=str(spec["schedule"]),
        seed=int(spec["seed"]),
        path=run_dir,
        source="clipdecay",
        episodes=None if monitor is None else monitor[["r", "l", "timestep"]].reset_index(drop=True),
        updates=updates,
        evaluations=evaluations,
        curve_grid=grid,
        total_timesteps=int(result.get("total_timesteps") or spec["total_timesteps"]),
        wall_seconds=_optional_float(result.get("wall_seconds")),
        bootstrap_timeouts=spec.get("bootstrap_timeouts"),
        versions={str(k): str(v) for k, v in payload.get("versions", {}).items()},
        notes=notes,
        episode_summary=summary,
    )


def _require_columns(frame: pd.DataFrame, columns: tuple[str, ...], name: str) -> None:
    missing = [column for column in columns if column not in frame.columns]
    if missing:
        raise UnreadableRun(f"{name} lacks columns {missing}")


def _optional_float(value: Any) -> float | None:
    return None if value is None else float(value)
