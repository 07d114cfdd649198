"""Load finished runs: clipdecay run directories and SB3 / rl-zoo3 monitor-log folders.

Two layouts are read (``docs/analysis.md``, "Loading"):

* a clipdecay run directory (``spec.json`` present; format in ``clipdecay.rundir``). It counts
  only when ``result.json`` says ``done``; without ``result.json`` it is incomplete, and a
  ``failed`` one is failed: both are listed as excluded, never counted.
* an SB3 / rl-zoo3 log folder: any folder without ``spec.json`` that holds ``*monitor.csv``
  files. rl-zoo3 writes ``logs/<algo>/<env_id>_<run_id>/`` with ``0.monitor.csv``,
  ``1.monitor.csv``, ... (one per env rank), ``evaluations.npz`` and ``<env_id>/config.yml``.
  The monitor files of one folder are merged in order of absolute time (``t_start + t``).

Every loaded run becomes a ``Run`` with the same fields, so metrics and figures do not care where
it came from.
"""

from __future__ import annotations

import json
import re
import zipfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from clipdecay import rundir

ZOO_SUITE = "zoo"
ZOO_ENGINE = "rl-zoo3"
UNKNOWN_SCHEDULE = "unknown"
SB3_DEFAULT_N_STEPS = 2048  # PPO's n_steps when a zoo config.yml does not set it
ZOO_DEFAULT_N_ENVS = 1  # rl-zoo3's n_envs when its config.yml does not set it

_CLIPDECAY_SEED_FOLDER = re.compile(r"^seed_\d+$")
_ZOO_RUN_FOLDER = re.compile(r"^(?P<env_id>.+)_(?P<run_id>\d+)$")
_FOLDER_SCHEDULE_TOKENS = {
    "constant": "constant",
    "const": "constant",
    "linear": "linear",
    "lin": "linear",
    "exponential": "exponential",
    "expo": "exponential",
    "exp": "exponential",
}


@dataclass
class Run:
    """One finished training run, whatever its layout.

    ``episodes`` has one row per finished training episode in order of ``timestep`` with columns
    ``r`` (raw return), ``l`` (length) and ``timestep`` (global env steps when it ended).
    ``updates`` follows ``rundir.UPDATE_COLUMNS`` (None when the layout has none: zoo logs).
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
    episodes: pd.DataFrame
    updates: pd.DataFrame | None
    evaluations: pd.DataFrame | None
    curve_grid: np.ndarray
    total_timesteps: int
    wall_seconds: float | None
    bootstrap_timeouts: bool | None
    versions: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def group(self) -> str:
        """The label of the table this run belongs to: ``suite/engine``."""
        return f"{self.suite}/{self.engine}"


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


def load_runs(root: Path, schedule_labels: Mapping[str, str] | None = None) -> LoadedRuns:
    """Find and load every run under ``root`` (clipdecay run directories and zoo log folders).

    :param root: a folder searched recursively; it may itself be one run directory.
    :param schedule_labels: for zoo folders, the schedule of a run folder, keyed by the folder's
        name (``CartPole-v1_3``) or its path relative to ``root``; it wins over ``config.yml``.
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
    if loaded.episodes.empty:
        excluded.append(ExcludedRun(folder, "unreadable", "no training episode finished"))
        return
    runs.append(loaded)


class _NotCounted(Exception):
    def __init__(self, status: str, reason: str):
        super().__init__(reason)
        self.status = status


# --- clipdecay run directories ----------------------------------------------------------------


def load_run_dir(run_dir: Path) -> Run:
    """Read one clipdecay run directory that finished with status ``done``.

    :param run_dir: the directory holding ``spec.json``, ``monitor.csv``, ``result.json`` ...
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
    if not (run_dir / rundir.MONITOR_FILE).exists():
        raise UnreadableRun(f"{rundir.MONITOR_FILE} is missing")
    header = pd.read_csv(run_dir / rundir.MONITOR_FILE, skiprows=1, nrows=0)
    _require_columns(header, ("r", "l", "t", *rundir.MONITOR_EXTRA_COLUMNS), rundir.MONITOR_FILE)
    monitor = rundir.read_monitor(run_dir)
    updates = rundir.read_updates(run_dir) if (run_dir / rundir.UPDATES_FILE).exists() else None
    notes = []
    if updates is None:
        notes.append(f"no {rundir.UPDATES_FILE}: no clip-fraction curve for this run")
        grid = monitor["timestep"].to_numpy(dtype=float)
    else:
        _require_columns(
            updates, ("timestep", "progress_remaining", "clip_range", "clip_fraction"), rundir.UPDATES_FILE
        )
        grid = updates["timestep"].to_numpy(dtype=float)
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
        episodes=monitor[["r", "l", "timestep"]].reset_index(drop=True),
        updates=updates,
        evaluations=evaluations,
        curve_grid=grid,
        total_timesteps=int(result.get("total_timesteps") or spec["total_timesteps"]),
        wall_seconds=_optional_float(result.get("wall_seconds")),
        bootstrap_timeouts=spec.get("bootstrap_timeouts"),
        versions={str(k): str(v) for k, v in payload.get("versions", {}).items()},
        notes=notes,
    )


def _require_columns(frame: pd.DataFrame, columns: tuple[str, ...], name: str) -> None:
    missing = [column for column in columns if column not in frame.columns]
    if missing:
        raise UnreadableRun(f"{name} lacks columns {missing}")


def _optional_float(value: Any) -> float | None:
    return None if value is None else float(value)


# --- SB3 / rl-zoo3 log folders ----------------------------------------------------------------


def read_zoo_monitors(folder: Path) -> tuple[pd.DataFrame, str | None, float | None]:
    """Merge the ``*monitor.csv`` files of one folder in order of absolute time.

    Each file starts with ``#{"t_start": ..., "env_id": ...}`` and has columns ``r, l, t`` with
    ``t`` in seconds since its ``t_start``; rows of all files are sorted by ``t_start + t``.
    ``timestep`` is then the cumulative sum of ``l``: the env steps of all finished episodes, a
    lower bound of the global step count when the episode ended (steps of episodes still running
    on other envs are not counted).

    :param folder: the folder holding the monitor files.
    :returns: the episodes (``r, l, t_abs, timestep``), the env id of the first header that names
        one, and the wall seconds from the first ``t_start`` to the last episode.
    """
    frames = []
    env_id = None
    for path in sorted(Path(folder).glob("*monitor.csv")):
        with open(path) as handle:
            first_line = handle.readline()
        if not first_line.startswith("#"):
            raise UnreadableRun(f"{path.name}: first line is not a '#{{...}}' monitor header")
        header = json.loads(first_line[1:])
        frame = pd.read_csv(path, skiprows=1)
        _require_columns(frame, ("r", "l", "t"), path.name)
        frame["t_abs"] = float(header["t_start"]) + frame["t"].astype(float)
        frames.append((float(header["t_start"]), frame[["r", "l", "t_abs"]]))
        env_id = env_id or header.get("env_id")
    merged = pd.concat([frame for _, frame in frames], ignore_index=True)
    merged = merged.sort_values("t_abs", kind="stable").reset_index(drop=True)
    merged["timestep"] = merged["l"].cumsum()
    t_start = min(start for start, _ in frames)
    wall = float(merged["t_abs"].max() - t_start) if len(merged) else None
    return merged, (str(env_id) if env_id not in (None, "None") else None), wall


def read_zoo_config(path: Path) -> dict[str, Any]:
    """Read an rl-zoo3 ``config.yml`` (or ``args.yml``) as a plain dict, with no code execution.

    rl-zoo3 dumps an ``OrderedDict``, which PyYAML writes as a
    ``!!python/object/apply:collections.OrderedDict`` list of pairs; that one tag is read as a
    dict. Any other Python tag is refused.

    :param path: the YAML file.
    """
    return yaml.load(Path(path).read_text(), Loader=_ZooConfigLoader) or {}


class _ZooConfigLoader(yaml.SafeLoader):
    pass


def _ordered_dict_pairs(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {str(key): value for key, value in pairs}


_ZooConfigLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict_pairs)


def schedule_from_zoo_clip_range(clip_range: Any) -> str | None:
    """The schedule named by a zoo ``clip_range`` hyperparameter, or None when it names none.

    A number (``0.2``) or ``'constant_0.2'`` is constant; ``'lin_0.2'`` / ``'linear_0.2'`` is
    linear (rl-zoo3's own notation); ``'exp_0.2'`` / ``'exponential_0.2'`` is exponential.

    :param clip_range: the value under ``clip_range`` in ``config.yml``.
    """
    if isinstance(clip_range, bool):
        return None
    if isinstance(clip_range, (int, float)):
        return "constant"
    text = str(clip_range).strip().lower()
    if re.fullmatch(r"(const(ant)?_)?[0-9.e+-]+", text):
        return "constant"
    match = re.fullmatch(r"(?P<kind>lin|linear|exp|expo|exponential)_[0-9.e+-]+", text)
    return _FOLDER_SCHEDULE_TOKENS[match["kind"]] if match else None


def schedule_from_folder(relative_path: Path) -> str | None:
    """The schedule named by a token of a folder path (``logs/linear/ppo/...``), or None.

    Path parts are split on ``/``, ``_``, ``-`` and ``.``; the tokens constant/const,
    linear/lin and exponential/expo/exp name a schedule. Two different ones give None.

    :param relative_path: the run folder's path relative to the loaded root.
    """
    tokens = re.split(r"[/_.\-]+", relative_path.as_posix().lower())
    found = {_FOLDER_SCHEDULE_TOKENS[token] for token in tokens if token in _FOLDER_SCHEDULE_TOKENS}
    return found.pop() if len(found) == 1 else None


def load_zoo_run(folder: Path, root: Path, schedule_labels: Mapping[str, str] | None = None) -> Run:
    """Read one SB3 / rl-zoo3 log folder as a run.

    The env id comes from the monitor header (else the folder name ``<env_id>_<run_id>``); the
    ``seed`` field holds the zoo's run id (its experiment counter, not the RL seed); the schedule
    from ``schedule_labels``, else the config's ``clip_range``, else a folder-name token, else
    ``unknown``. The last-100 curve for ``curve_mean`` is read at the rollout boundaries
    ``k * n_envs * n_steps`` from the config (defaults 1 and 2048), or at every episode end when
    there is no config.

    :param folder: the run folder (holding ``*.monitor.csv``).
    :param root: the folder that was loaded (for relative names and labels).
    :param schedule_labels: schedule per run folder name or relative path (see ``load_runs``).
    """
    folder = Path(folder)
    relative = folder.relative_to(root) if folder != root else Path(folder.name)
    episodes, header_env_id, wall_seconds = read_zoo_monitors(folder)
    match = _ZOO_RUN_FOLDER.match(folder.name)
    env_id = header_env_id or (match["env_id"] if match else folder.name)
    run_id = int(match["run_id"]) if match else 0
    notes = ["zoo log: no updates.csv, so no clip-fraction or clip-range curve for this run"]

    config_path = folder / env_id / "config.yml"
    config = read_zoo_config(config_path) if config_path.exists() else None
    labels = dict(schedule_labels or {})
    schedule = labels.get(relative.as_posix()) or labels.get(folder.name)
    if schedule:
        notes.append(f"schedule {schedule!r} from the user-supplied mapping")
    elif config is not None and schedule_from_zoo_clip_range(config.get("clip_range")):
        schedule = schedule_from_zoo_clip_range(config.get("clip_range"))
        notes.append(f"schedule {schedule!r} from config.yml clip_range={config.get('clip_range')!r}")
    elif schedule_from_folder(relative):
        schedule = schedule_from_folder(relative)
        notes.append(f"schedule {schedule!r} from the folder name {relative.as_posix()!r}")
    else:
        schedule = UNKNOWN_SCHEDULE
        notes.append("schedule unknown: no mapping, no clip_range in config.yml, no schedule in the folder name")

    total = int(episodes["timestep"].iloc[-1]) if len(episodes) else 0
    if config is not None:
        rollout = int(config.get("n_envs", ZOO_DEFAULT_N_ENVS)) * int(config.get("n_steps", SB3_DEFAULT_N_STEPS))
        total = int(float(config.get("n_timesteps", total)))
        grid = np.arange(rollout, max(total, rollout) + 1, rollout, dtype=float)
        notes.append(f"curve_mean read every rollout of {rollout} steps (n_envs x n_steps from config.yml)")
    else:
        grid = episodes["timestep"].to_numpy(dtype=float)
        notes.append("curve_mean read at every episode end (no config.yml, so no rollout size)")

    evaluations = _read_zoo_evaluations(folder / "evaluations.npz")
    return Run(
        suite=ZOO_SUITE,
        engine=ZOO_ENGINE,
        env_id=env_id,
        schedule=schedule,
        seed=run_id,
        path=folder,
        source="zoo",
        episodes=episodes[["r", "l", "timestep"]],
        updates=None,
        evaluations=evaluations,
        curve_grid=grid,
        total_timesteps=total,
        wall_seconds=wall_seconds,
        bootstrap_timeouts=None,
        versions={},
        notes=notes,
    )


def _read_zoo_evaluations(path: Path) -> pd.DataFrame | None:
    """rl-zoo3's ``evaluations.npz`` (timesteps [n_eval], results and ep_lengths [n_eval, n_ep])
    as the long ``timestep, episode, return, length`` table of ``evaluations.csv``."""
    if not path.exists():
        return None
    with np.load(path) as data:
        timesteps, results, lengths = data["timesteps"], data["results"], data["ep_lengths"]
    n_eval, n_episodes = results.shape
    return pd.DataFrame(
        {
            "timestep": np.repeat(timesteps, n_episodes),
            "episode": np.tile(np.arange(n_episodes), n_eval),
            "return": results.reshape(-1),
            "length": lengths.reshape(-1),
        }
    )
