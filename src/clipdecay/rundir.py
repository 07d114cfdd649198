"""The run directory: the one contract between engines, runner and analysis (docs/design.md).

One directory per run, ``<out>/<suite>/<engine>/<env_id>/<schedule>/seed_<k>/``, holding

* ``spec.json``        first: ``{"spec": <RunSpec as JSON>, "versions": {package: version}}``
* ``monitor.csv``      during: SB3 Monitor format plus ``timestep`` and ``env`` columns
* ``updates.csv``      during: one row per PPO update (``UPDATE_COLUMNS``, defined here only)
* ``evaluations.csv``  during, when the spec asks: ``timestep, episode, return, length``
* ``result.json``      last, atomically: ``status`` done/failed and the headline metrics
* ``episodes_by_update.csv``  after, optionally: a done run's episodes per update, instead of ``monitor.csv``

A directory without ``result.json`` is incomplete. A finished run's CSV files may be gzipped
(``compress``: ``monitor.csv.gz`` and so on, to keep committed results small); every reader here
takes either form. A done run's ``monitor.csv`` may be replaced by ``episodes_by_update.csv``
(``summarize_episodes``: one row per update instead of one per episode, which keeps the headline
metrics and the last-100 curve at every update; ``EPISODE_SUMMARY_COLUMNS``). This module writes and
reads those files; it knows nothing of engines or statistics beyond the two headline metrics that
``result.json`` carries and the last-100 rolling mean that ``episodes_by_update.csv`` carries.

Engines write a run only through ``start(run_dir, spec, versions)``, which returns a ``RunWriter``
(``write_episode``, ``write_update``, ``write_evaluation``, then ``write_done`` or ``write_failed``);
the runner records runs that never reached an engine with ``write_failed(run_dir, error)``.
"""

from __future__ import annotations

import csv
import gzip
import json
import os
import platform
import shutil
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

SPEC_FILE = "spec.json"
MONITOR_FILE = "monitor.csv"
UPDATES_FILE = "updates.csv"
EVALUATIONS_FILE = "evaluations.csv"
EPISODE_SUMMARY_FILE = "episodes_by_update.csv"  # replaces monitor.csv in a summarized run (summarize_episodes)
RESULT_FILE = "result.json"
MODEL_FILE = "model.zip"  # the trained policy as SB3's PPO (PPO.load), written before result.json
VECNORMALIZE_FILE = "vecnormalize.pkl"  # its VecNormalize statistics, when the run normalizes

UPDATE_METRICS: tuple[str, ...] = (
    "progress_remaining",
    "clip_range",
    "clip_fraction",
    "approx_kl",
    "entropy",
    "policy_loss",
    "value_loss",
    "learning_rate",
    "explained_variance",
)
"""The columns of ``updates.csv`` that PPO's update logs (the jax engine's ``ppo.UpdateInfo`` has these fields)."""
UPDATE_COLUMNS: tuple[str, ...] = ("update", "timestep", *UPDATE_METRICS, "fps")
"""The ``updates.csv`` schema: the update's number, env steps so far, its metrics, env steps per second."""
EVALUATION_COLUMNS: tuple[str, ...] = ("timestep", "episode", "return", "length")
MONITOR_EXTRA_COLUMNS: tuple[str, ...] = ("timestep", "env")
EPISODE_SUMMARY_COLUMNS: tuple[str, ...] = ("update", "timestep", "episodes", "return_sum", "last100")
"""The ``episodes_by_update.csv`` schema, one row per row of ``updates.csv``: the update's number and
``timestep``; ``episodes``, the training episodes that ended after the previous update's timestep and
at or before this one; ``return_sum``, the sum of their raw returns; ``last100``, the mean return of
the last ``LAST_EPISODES`` episodes ended at or before ``timestep`` (SB3's ``rollout/ep_rew_mean``;
empty before the first episode)."""

LAST_EPISODES = 100  # the paper's "last 100 episodes" (SB3's ep_info_buffer length)


class RunDirMismatch(RuntimeError):
    """The run directory holds another experiment than the spec that would run there."""


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the new one, never half of one."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; run files are meant to be read by others
        with os.fdopen(fd, "w") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: Path, payload: Mapping[str, Any]) -> None:
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {value!r}")


def read_json(path: Path) -> dict[str, Any]:
    return json.loads(Path(path).read_text())


# --- spec.json ----------------------------------------------------------------------------------


def write_spec(run_dir: Path, spec: Mapping[str, Any], versions: Mapping[str, str]) -> None:
    """Write ``spec.json``: the fully resolved spec (a JSON-able mapping) and library versions."""
    write_json(Path(run_dir) / SPEC_FILE, {"spec": dict(spec), "versions": dict(versions)})


def library_versions(packages: Sequence[str]) -> dict[str, str]:
    """Versions of python and of ``packages`` (as installed), for ``spec.json``'s ``versions``."""
    versions = {"python": platform.python_version()}
    for name in packages:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def read_spec(run_dir: Path) -> dict[str, Any]:
    """The stored spec mapping (without the versions)."""
    return read_json(Path(run_dir) / SPEC_FILE)["spec"]


def spec_differences(stored: Mapping[str, Any], wanted: Mapping[str, Any]) -> list[str]:
    """Names of the fields whose values differ, as ``field: stored -> wanted`` strings."""
    keys = sorted(set(stored) | set(wanted))
    return [
        f"{key}: {stored.get(key, '<absent>')!r} -> {wanted.get(key, '<absent>')!r}"
        for key in keys
        if stored.get(key, "<absent>") != wanted.get(key, "<absent>")
    ]


# --- result.json --------------------------------------------------------------------------------


def write_result(run_dir: Path, result: Mapping[str, Any]) -> None:
    """Write ``result.json`` atomically; it marks the run complete (``status`` done or failed)."""
    assert result.get("status") in ("done", "failed"), "result.json needs status 'done' or 'failed'"
    write_json(Path(run_dir) / RESULT_FILE, result)


def read_result(run_dir: Path) -> dict[str, Any] | None:
    """The run's ``result.json``, or None when the run is incomplete."""
    path = Path(run_dir) / RESULT_FILE
    return read_json(path) if path.exists() else None


def failure_text(error: BaseException | str) -> str:
    """The ``error`` of a failed ``result.json``: ``Type: message`` and the traceback, when there is one;
    a string is taken as it is (a worker that died has no exception to show)."""
    if isinstance(error, str):
        return error
    trace = "".join(traceback.format_exception(error)) if error.__traceback__ is not None else ""
    return f"{type(error).__name__}: {error}\n{trace}"


def write_failed(
    run_dir: Path, error: BaseException | str, wall_seconds: float | None = None, total_timesteps: int = 0
) -> None:
    """Write ``result.json`` with ``status: failed``: the one shape of a failed run's record."""
    write_result(
        run_dir,
        {
            "status": "failed",
            "error": failure_text(error),
            "wall_seconds": wall_seconds,
            "total_timesteps": total_timesteps,
        },
    )


def is_done(run_dir: Path) -> bool:
    result = read_result(run_dir)
    return result is not None and result.get("status") == "done"


def status(run_dir: Path, spec: Mapping[str, Any]) -> str:
    """``done``, ``failed``, ``incomplete`` or ``pending`` (no directory) for ``spec`` at ``run_dir``.

    A stored ``spec.json`` that differs from ``spec`` raises ``RunDirMismatch`` naming the fields:
    a different experiment is never skipped or overwritten silently. Nothing is changed on disk.
    """
    run_dir = Path(run_dir)
    if (run_dir / SPEC_FILE).exists():
        differences = spec_differences(read_spec(run_dir), spec)
        if differences:
            raise RunDirMismatch(
                f"{run_dir} holds a run of another spec ({'; '.join(differences)}). "
                "Use another --out, or delete that directory to replace it."
            )
    result = read_result(run_dir)
    if result is not None:
        return "done" if result.get("status") == "done" else "failed"
    return "incomplete" if run_dir.exists() else "pending"


def prepare(run_dir: Path, spec: Mapping[str, Any]) -> bool:
    """Get ``run_dir`` ready for ``spec``; return True when the run is already done there.

    Raises ``RunDirMismatch`` as ``status`` does. An incomplete or failed run of the same spec is
    removed, to be redone from scratch.
    """
    run_dir = Path(run_dir)
    if status(run_dir, spec) == "done":
        return True
    if run_dir.exists():
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True)
    return False


# --- monitor.csv, updates.csv, evaluations.csv ----------------------------------------------------


CSV_FILES: tuple[str, ...] = (MONITOR_FILE, UPDATES_FILE, EVALUATIONS_FILE, EPISODE_SUMMARY_FILE)
GZIP_SUFFIX = ".gz"


def csv_path(run_dir: Path, name: str) -> Path | None:
    """The file holding CSV ``name`` of ``run_dir``: ``name`` itself or its gzipped form, or None."""
    for candidate in (Path(run_dir) / name, Path(run_dir) / f"{name}{GZIP_SUFFIX}"):
        if candidate.exists():
            return candidate
    return None


def read_monitor(run_dir: Path) -> pd.DataFrame:
    """Episodes of a run, in order of ``timestep`` (ties: by vector index)."""
    frame = pd.read_csv(_existing_csv(run_dir, MONITOR_FILE), skiprows=1)
    frame = frame.astype({"r": float, "l": int, "t": float, "timestep": int, "env": int})  # typed when empty too
    return frame.sort_values(["timestep", "env"], kind="stable").reset_index(drop=True)


def read_updates(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(_existing_csv(run_dir, UPDATES_FILE))


def read_evaluations(run_dir: Path) -> pd.DataFrame | None:
    path = csv_path(run_dir, EVALUATIONS_FILE)
    return pd.read_csv(path) if path is not None else None


def _existing_csv(run_dir: Path, name: str) -> Path:
    path = csv_path(run_dir, name)
    if path is None:
        raise FileNotFoundError(f"{Path(run_dir) / name} (nor {name}{GZIP_SUFFIX})")
    return path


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


# --- episodes_by_update.csv: a done run's episodes summarized per update ---------------------------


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
    frame = pd.read_csv(_existing_csv(run_dir, EPISODE_SUMMARY_FILE), float_precision="round_trip")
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


def logged_timestep(run_dir: Path) -> int:
    """The ``timestep`` of the last complete row of a running run's ``updates.csv`` (0 before the first)."""
    try:
        lines = (Path(run_dir) / UPDATES_FILE).read_text().splitlines()
    except OSError:
        return 0
    if len(lines) < 2:
        return 0
    try:
        return int(lines[-1].split(",")[UPDATE_COLUMNS.index("timestep")])
    except (IndexError, ValueError):  # a row being written
        return 0


# --- writing a run --------------------------------------------------------------------------------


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


# --- headline metrics ---------------------------------------------------------------------------


def headline_metrics(returns: Sequence[float]) -> dict[str, float | int | None]:
    """``mean_all`` and ``last100`` of training-episode returns given in order of ``timestep``.

    ``mean_all`` is the mean over every finished episode; ``last100`` the mean of the last 100
    (SB3's final ``rollout/ep_rew_mean``). None when no episode finished.
    """
    values = np.asarray(returns, dtype=float)
    if values.size == 0:
        return {"episodes": 0, "mean_all": None, "last100": None}
    return {
        "episodes": int(values.size),
        "mean_all": float(values.mean()),
        "last100": float(values[-LAST_EPISODES:].mean()),
    }
