"""The run directory: the one contract between engines, runner and analysis (docs/design.md).

One directory per run, ``<out>/<suite>/<engine>/<env_id>/<schedule>/seed_<k>/``, holding

* ``spec.json``        first: ``{"spec": <RunSpec as JSON>, "versions": {package: version}}``
* ``monitor.csv``      during: SB3 Monitor format plus ``timestep`` and ``env`` columns
* ``updates.csv``      during: one row per PPO update (``UPDATE_COLUMNS``)
* ``evaluations.csv``  during, when the spec asks: ``timestep, episode, return, length``
* ``result.json``      last, atomically: ``status`` done/failed and the headline metrics

A directory without ``result.json`` is incomplete. A finished run's CSV files may be gzipped
(``compress``: ``monitor.csv.gz`` and so on, to keep committed results small); every reader here
takes either form. This module writes and reads those files; it knows nothing of engines or
statistics beyond the two headline metrics that ``result.json`` carries.
"""

from __future__ import annotations

import gzip
import json
import os
import platform
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

SPEC_FILE = "spec.json"
MONITOR_FILE = "monitor.csv"
UPDATES_FILE = "updates.csv"
EVALUATIONS_FILE = "evaluations.csv"
RESULT_FILE = "result.json"
MODEL_FILE = "model.zip"  # the trained policy as SB3's PPO (PPO.load), written before result.json
VECNORMALIZE_FILE = "vecnormalize.pkl"  # its VecNormalize statistics, when the run normalizes

UPDATE_COLUMNS: tuple[str, ...] = (
    "update",
    "timestep",
    "progress_remaining",
    "clip_range",
    "clip_fraction",
    "approx_kl",
    "entropy",
    "policy_loss",
    "value_loss",
    "learning_rate",
    "explained_variance",
    "fps",
)
EVALUATION_COLUMNS: tuple[str, ...] = ("timestep", "episode", "return", "length")
MONITOR_EXTRA_COLUMNS: tuple[str, ...] = ("timestep", "env")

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


CSV_FILES: tuple[str, ...] = (MONITOR_FILE, UPDATES_FILE, EVALUATIONS_FILE)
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
        fd, tmp = tempfile.mkstemp(dir=run_dir, prefix=f".{target.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as raw, gzip.GzipFile(filename="", mode="wb", fileobj=raw, mtime=0) as packed:
            packed.write(plain.read_bytes())
        os.chmod(tmp, 0o644)
        os.replace(tmp, target)
        plain.unlink()
        written.append(target)
    return written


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
