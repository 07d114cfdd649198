"""``spec.json`` and ``result.json``: a run's two records, written atomically, and the run's status read
from them (done, failed, incomplete, pending), with the headline metrics ``result.json`` carries."""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
import traceback
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from clipdecay.rundir.files import LAST_EPISODES, RESULT_FILE, SPEC_FILE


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
