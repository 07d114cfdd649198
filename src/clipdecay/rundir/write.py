"""Writing a run, from ``spec.json`` to ``result.json``: ``start`` opens a ``RunWriter``, which the
engines call once per episode, update and evaluation, then ``write_done`` or ``write_failed``."""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from clipdecay.rundir.files import (
    EVALUATION_COLUMNS,
    EVALUATIONS_FILE,
    MONITOR_EXTRA_COLUMNS,
    MONITOR_FILE,
    RESULT_FILE,
    UPDATE_COLUMNS,
    UPDATES_FILE,
    read_monitor,
)
from clipdecay.rundir.records import headline_metrics, write_failed, write_result, write_spec


class CsvLog:
    """Append rows with fixed columns to a CSV file, flushed after every row (a crash keeps them)."""

    def __init__(self, path: Path, columns: Sequence[str]):
        self.columns = tuple(columns)
        self._handle = open(path, "w", buffering=1)
        self._handle.write(",".join(self.columns) + "\n")

    def write(self, row: Mapping[str, Any]) -> None:
        self._handle.write(",".join(_csv_cell(row[column]) for column in self.columns) + "\n")
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


def _csv_cell(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


class MonitorLog:
    """``monitor.csv`` as SB3's ``Monitor`` / ``ResultsWriter`` writes it (``load_results`` reads it):
    a ``#{json header}`` line, then ``r,l,t`` and the extra columns, one flushed row per episode."""

    def __init__(self, path: Path, header: Mapping[str, Any]):
        self._handle = open(path, "w", newline="\n")
        self._rows = csv.DictWriter(self._handle, fieldnames=("r", "l", "t", *MONITOR_EXTRA_COLUMNS))
        self._handle.write(f"#{json.dumps(dict(header))}\n")
        self._rows.writeheader()
        self._handle.flush()

    def write(self, row: Mapping[str, Any]) -> None:
        self._rows.writerow(row)
        self._handle.flush()

    def close(self) -> None:
        self._handle.close()


class RunWriter:
    """One run directory, open for writing from ``spec.json`` to ``result.json``; made by ``start``.

    :param run_dir: the run directory.
    :param spec: the fully resolved spec (``RunSpec.to_json()``).
    :param versions: library versions for ``spec.json``.
    :param monitor: write ``monitor.csv`` from ``write_episode``; False when the engine's env stack
        writes it itself (SB3's ``VecMonitor``).
    :param evaluations: open ``evaluations.csv`` for ``write_evaluation``.
    """

    def __init__(
        self, run_dir: Path, spec: Mapping[str, Any], versions: Mapping[str, str], monitor: bool, evaluations: bool
    ):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / RESULT_FILE).unlink(missing_ok=True)  # a stale result must not mark this run complete
        write_spec(self.run_dir, spec, versions)
        self.started = time.time()
        self.total_timesteps = 0  # env steps of the last update written
        self.finished = False  # result.json written (done or failed)
        self._monitor = None
        if monitor:
            self._monitor = MonitorLog(
                self.run_dir / MONITOR_FILE, {"t_start": self.started, "env_id": spec["env_id"]}
            )
        self._updates = CsvLog(self.run_dir / UPDATES_FILE, UPDATE_COLUMNS)
        self._evaluations = CsvLog(self.run_dir / EVALUATIONS_FILE, EVALUATION_COLUMNS) if evaluations else None
        self._closed = False

    def write_episode(self, ret: float, length: int, timestep: int, env: int) -> None:
        """A finished training episode (raw return) ending at global env step ``timestep``, in vector env ``env``."""
        assert self._monitor is not None, "write_episode needs start(..., monitor=True)"
        t = round(time.time() - self.started, 6)
        self._monitor.write({"r": round(float(ret), 6), "l": int(length), "t": t, "timestep": timestep, "env": env})

    def write_update(self, row: Mapping[str, Any]) -> None:
        """One ``updates.csv`` row: exactly the keys ``UPDATE_COLUMNS``."""
        if set(row) != set(UPDATE_COLUMNS):
            missing, extra = sorted(set(UPDATE_COLUMNS) - set(row)), sorted(set(row) - set(UPDATE_COLUMNS))
            raise ValueError(
                f"updates.csv row: missing {missing}, unknown {extra}; give exactly rundir.UPDATE_COLUMNS"
            )
        self._updates.write(row)
        self.total_timesteps = int(row["timestep"])

    def write_evaluation(self, timestep: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        """One periodic evaluation at env step ``timestep``: one ``evaluations.csv`` row per episode."""
        assert self._evaluations is not None, "write_evaluation needs start(..., evaluations=True)"
        for episode, (ret, length) in enumerate(zip(returns, lengths, strict=True)):
            self._evaluations.write({"timestep": timestep, "episode": episode, "return": ret, "length": length})

    def close(self) -> None:
        """Close the CSV files (``write_done`` and ``write_failed`` do; closing twice is harmless)."""
        if self._closed:
            return
        self._closed = True
        for log in (self._monitor, self._updates, self._evaluations):
            if log is not None:
                log.close()

    def write_done(self, total_timesteps: int, save_model: Callable[[Path], None] | None = None) -> None:
        """Close the files, check the returns, let ``save_model(run_dir)`` write ``model.zip``, then write
        ``result.json`` done with the headline metrics.

        Raises ``FloatingPointError`` (and writes nothing) when an episode return is not finite: the
        caller records that with ``write_failed``.
        """
        self.close()
        returns = read_monitor(self.run_dir)["r"].to_numpy()
        if not np.all(np.isfinite(returns)):
            raise FloatingPointError(f"{int(np.sum(~np.isfinite(returns)))} episode return(s) are not finite")
        if save_model is not None:
            save_model(self.run_dir)
        write_result(
            self.run_dir,
            {
                "status": "done",
                "error": None,
                "wall_seconds": time.time() - self.started,
                "total_timesteps": int(total_timesteps),
                **headline_metrics(returns),
            },
        )
        self.finished = True

    def write_failed(self, error: BaseException | str, total_timesteps: int | None = None) -> None:
        """Close the files and write ``result.json`` failed (``total_timesteps``: default, the last update's)."""
        self.close()
        steps = self.total_timesteps if total_timesteps is None else int(total_timesteps)
        write_failed(self.run_dir, error, time.time() - self.started, steps)
        self.finished = True


def start(
    run_dir: Path,
    spec: Mapping[str, Any],
    versions: Mapping[str, str],
    *,
    monitor: bool = True,
    evaluations: bool = False,
) -> RunWriter:
    """Open ``run_dir`` for a run of ``spec``: remove a stale ``result.json``, write ``spec.json``, open
    ``updates.csv`` (and ``monitor.csv``, ``evaluations.csv`` as asked). See ``RunWriter``."""
    return RunWriter(run_dir, spec, versions, monitor=monitor, evaluations=evaluations)
