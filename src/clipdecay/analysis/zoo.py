"""SB3 / rl-zoo3 log folders as runs: monitor files, config and args, TensorBoard, schedule fitting.

rl-zoo3 writes ``logs/<algo>/<env_id>_<run_id>/`` with ``0.monitor.csv``, ``1.monitor.csv``, ...
(one per env rank), ``evaluations.npz``, ``<env_id>/config.yml`` and ``<env_id>/args.yml``, and
with ``-tb`` TensorBoard events (``docs/analysis.md``, "Loading"). The monitor files of one folder
are merged by SB3's ``load_results`` (in order of absolute time, ``t_start + t``); the schedule is
the one the run's logged clip range follows (``fit_clip_schedule``), else what ``args.yml`` or
``config.yml`` names.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml
from stable_baselines3.common.monitor import load_results

from clipdecay import rundir
from clipdecay.analysis.runs import Run, UnreadableRun
from clipdecay.schedules import ConstantClip, ExponentialClip, LinearClip, Schedule

ZOO_SUITE = "zoo"
ZOO_ENGINE = "rl-zoo3"
UNKNOWN_SCHEDULE = "unknown"
SB3_DEFAULT_N_STEPS = 2048  # PPO's n_steps when a zoo config.yml does not set it
ZOO_DEFAULT_N_ENVS = 1  # rl-zoo3's n_envs when its config.yml does not set it

_ZOO_RUN_FOLDER = re.compile(r"^(?P<env_id>.+)_(?P<run_id>\d+)$")
_SCHEDULE_WORDS = {  # folder-name tokens and args.yml's `schedule` (the authors' fork: const, lin, exp)
    "constant": "constant",
    "const": "constant",
    "linear": "linear",
    "lin": "linear",
    "exponential": "exponential",
    "expo": "exponential",
    "exp": "exponential",
}
_NUMBER = r"[0-9.e+-]+"
CLIP_FIT_TOLERANCE = 1e-3  # fit_clip_schedule: largest distance of a logged clip range, relative to eps0
# updates.csv columns from SB3's TensorBoard scalars: (tag, sign); entropy is minus SB3's entropy loss
_TENSORBOARD_UPDATE_TAGS: dict[str, tuple[str, float]] = {
    "clip_range": ("train/clip_range", 1.0),
    "clip_fraction": ("train/clip_fraction", 1.0),
    "approx_kl": ("train/approx_kl", 1.0),
    "entropy": ("train/entropy_loss", -1.0),
    "policy_loss": ("train/policy_gradient_loss", 1.0),
    "value_loss": ("train/value_loss", 1.0),
    "learning_rate": ("train/learning_rate", 1.0),
    "explained_variance": ("train/explained_variance", 1.0),
}


@dataclass(frozen=True)
class ZooMonitors:
    """The episodes of one zoo folder's ``*monitor.csv`` files, merged by SB3's ``load_results``.

    ``episodes`` has columns ``r, l, t, timestep`` (``t``: seconds since ``started``) in order of
    absolute end time; ``started`` is the earliest ``t_start`` (seconds since the epoch).
    """

    episodes: pd.DataFrame
    env_id: str | None
    started: float

    @property
    def wall_seconds(self) -> float | None:
        """Seconds from the first ``t_start`` to the end of the last episode (None: no episode)."""
        return float(self.episodes["t"].max()) if len(self.episodes) else None


def read_zoo_monitors(folder: Path) -> ZooMonitors:
    """Read the ``*monitor.csv`` files of one folder with SB3's ``load_results``.

    Each file starts with ``#{"t_start": ..., "env_id": ...}`` and has columns ``r, l, t`` (``t``
    in seconds since its ``t_start``); ``load_results`` merges the rows of all files in order of
    ``t_start + t``. ``timestep`` is then the cumulative sum of ``l``: the env steps of all finished
    episodes, a lower bound of the global step count when the episode ended (steps of episodes
    still running on other envs are not counted).

    :param folder: the folder holding the monitor files.
    :raises UnreadableRun: a file lacks the ``#{...}`` header or one of the columns ``r, l, t``.
    """
    headers = [_monitor_header(path) for path in sorted(Path(folder).glob("*monitor.csv"))]
    merged = load_results(str(folder))
    episodes = merged[["r", "l", "t"]].astype({"r": float, "l": int, "t": float}).reset_index(drop=True)
    episodes["timestep"] = episodes["l"].cumsum()
    env_ids = [str(header["env_id"]) for header in headers if header.get("env_id") not in (None, "None")]
    return ZooMonitors(
        episodes=episodes,
        env_id=env_ids[0] if env_ids else None,
        started=min(float(header["t_start"]) for header in headers),
    )


def _monitor_header(path: Path) -> dict[str, Any]:
    """The JSON header of one monitor file, after checking that its CSV has ``r, l, t``."""
    with open(path) as handle:
        first_line, columns = handle.readline(), handle.readline().strip().split(",")
    if not first_line.startswith("#"):
        raise UnreadableRun(f"{path.name}: first line is not a '#{{...}}' monitor header")
    missing = [column for column in ("r", "l", "t") if column not in columns]
    if missing:
        raise UnreadableRun(f"{path.name} lacks columns {missing}")
    header = json.loads(first_line[1:])
    if "t_start" not in header:
        raise UnreadableRun(f"{path.name}: the monitor header has no t_start")
    return header


def read_zoo_config(path: Path) -> dict[str, Any]:
    """Read an rl-zoo ``config.yml`` or ``args.yml`` as a plain dict, with no code execution.

    rl-zoo dumps an ``OrderedDict``, which PyYAML writes as a
    ``!!python/object/apply:collections.OrderedDict`` list of pairs (rl-zoo3 writes each pair over
    two lines, the 2020 zoo as ``[key, value]`` with some pairs over several lines); that one tag is
    read as a dict. Any other Python tag is refused.

    :param path: the YAML file.
    """
    return yaml.load(Path(path).read_text(), Loader=_ZooConfigLoader) or {}


class _ZooConfigLoader(yaml.SafeLoader):
    pass


def _ordered_dict_pairs(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {str(key): value for key, value in pairs}


_ZooConfigLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", _ordered_dict_pairs)


def _read_optional_zoo_config(path: Path) -> dict[str, Any] | None:
    return read_zoo_config(path) if path.exists() else None


def schedule_from_zoo_clip_range(clip_range: Any) -> str | None:
    """The schedule that rl-zoo trains for a ``clip_range`` hyperparameter, or None when it names none.

    A number (``0.2``, or the text ``'0.2'``) is constant. rl-zoo (2020 to rl_zoo3 2.9) reads every
    ``'<name>_<x>'`` string as a linear schedule from ``x``, whatever the name: ``'lin_0.2'`` (its
    notation) is linear, and so is ``'exp_0.2'``.

    :param clip_range: the value under ``clip_range`` in ``config.yml``.
    """
    if isinstance(clip_range, bool):
        return None
    if isinstance(clip_range, (int, float)):
        return "constant"
    text = str(clip_range).strip().lower()
    if re.fullmatch(_NUMBER, text):
        return "constant"
    return "linear" if re.fullmatch(rf"[a-z]+_{_NUMBER}", text) else None


def schedule_from_folder(relative_path: Path) -> str | None:
    """The schedule named by a token of a folder path (``logs/linear/ppo/...``), or None.

    Path parts are split on ``/``, ``_``, ``-`` and ``.``; the tokens constant/const,
    linear/lin and exponential/expo/exp name a schedule. Two different ones give None.

    :param relative_path: the run folder's path relative to the loaded root.
    """
    tokens = re.split(r"[/_.\-]+", relative_path.as_posix().lower())
    found = {_SCHEDULE_WORDS[token] for token in tokens if token in _SCHEDULE_WORDS}
    return found.pop() if len(found) == 1 else None


def fit_clip_schedule(progress_remaining: np.ndarray, clip_range: np.ndarray) -> Schedule | None:
    """The schedule that logged clip ranges follow: constant, linear or exponential (alpha 0.99).

    Each schedule is its initial value times a fixed shape of ``progress_remaining``
    (``clipdecay.schedules``); the initial value is fitted by least squares and the schedule fits
    when no logged value is further than ``CLIP_FIT_TOLERANCE`` times that initial value from it.

    :param progress_remaining: SB3's ``progress_remaining`` when each value was used.
    :param clip_range: the clip range each update used (TensorBoard's ``train/clip_range``).
    :returns: the one schedule that fits, with its fitted initial value; None when none fits or
        several do (too few updates to tell them apart).
    """
    progress = np.asarray(progress_remaining, dtype=float)
    values = np.asarray(clip_range, dtype=float)
    fits = []
    for schedule_type in (ConstantClip, LinearClip, ExponentialClip):  # the zoo's logs ran the paper's three
        unit = schedule_type(1.0)
        shape = np.array([unit(p) for p in progress])
        if not shape @ shape > 0:
            continue
        initial = float(shape @ values / (shape @ shape))
        if initial > 0 and np.max(np.abs(values - initial * shape)) <= CLIP_FIT_TOLERANCE * initial:
            fits.append(schedule_type(initial))
    return fits[0] if len(fits) == 1 else None


@dataclass(frozen=True)
class TensorBoardRun:
    """The TensorBoard scalars of one training run: per tag, the values indexed by step."""

    path: Path
    scalars: dict[str, pd.Series]


def zoo_tensorboard_dirs(folder: Path, env_id: str, args: Mapping[str, Any] | None) -> list[Path]:
    """The folders that may hold a zoo run's TensorBoard events (``events.out.tfevents.*``).

    Two places: ``<run folder>/<env_id>/<name>_<k>/`` (the layout of the authors' published logs),
    and ``<tensorboard_log>/<env_id>/<name>_<k>/`` when ``args.yml`` names a ``tensorboard_log``
    (rl-zoo's ``-tb``; SB3 numbers the runs there ``PPO_1``, ``PPO_2``, ...). A relative
    ``tensorboard_log`` is taken from the directory rl-zoo ran in, which is the run folder minus
    ``<log_folder>/<algo>/<env_id>_<run_id>`` (both from ``args.yml``).

    :param folder: the run folder.
    :param env_id: the run's env id.
    :param args: its ``args.yml``, if any.
    """
    roots = [folder / env_id]
    tensorboard_log = Path(str((args or {}).get("tensorboard_log") or ""))
    if tensorboard_log.is_absolute():
        roots.append(tensorboard_log / env_id)
    elif tensorboard_log.parts and (working_dir := _zoo_working_dir(folder, args or {})) is not None:
        roots.append(working_dir / tensorboard_log / env_id)
    return sorted({events.parent for root in roots if root.is_dir() for events in root.glob("*/events.out.tfevents.*")})


def _zoo_working_dir(folder: Path, args: Mapping[str, Any]) -> Path | None:
    """The directory rl-zoo ran in: ``folder`` is ``<it>/<log_folder>/<algo>/<env_id>_<run_id>``."""
    log_folder = Path(str(args.get("log_folder") or ""))
    if log_folder.is_absolute() or ".." in log_folder.parts or folder.parent.name != str(args.get("algo")):
        return None
    logs = folder.parent.parent
    depth = len(log_folder.parts)
    if depth >= len(logs.parts) or logs.parts[len(logs.parts) - depth :] != log_folder.parts:
        return None
    return logs.parents[depth - 1] if depth else logs


def find_zoo_tensorboard(
    folder: Path, env_id: str, args: Mapping[str, Any] | None, monitors: ZooMonitors
) -> tuple[TensorBoardRun | None, list[str]]:
    """The TensorBoard run that logged this zoo run, read with tensorboard's event reader.

    A run's events start while it trains: after its environments were made (the earliest monitor
    ``t_start``) and before its last episode ended. Event folders of ``zoo_tensorboard_dirs`` that
    start at another time belong to another run and are not read.

    :param folder: the run folder.
    :param env_id: the run's env id.
    :param args: its ``args.yml``, if any.
    :param monitors: its episodes (for the time span of the run).
    :returns: the run's scalars (None when no event folder, or more than one, starts during this
        run, or the ``tensorboard`` package is missing), and notes that say why.
    """
    candidates = zoo_tensorboard_dirs(folder, env_id, args)
    if not candidates:
        return None, []
    try:
        from tensorboard.backend.event_processing import event_accumulator, event_file_loader
    except ImportError:
        return None, ["TensorBoard events not read: no tensorboard package (pip install 'clipdecay[tensorboard]')"]
    ended = monitors.started + (monitors.wall_seconds or 0.0)
    matching, notes = [], []
    for path in candidates:
        loaders = (event_file_loader.EventFileLoader(str(f)).Load() for f in path.glob("events.out.tfevents.*"))
        starts = [first.wall_time for first in (next(iter(events), None) for events in loaders) if first is not None]
        if starts and monitors.started <= min(starts) <= ended:
            matching.append(path)
        elif path.is_relative_to(folder):
            when = f"at {min(starts) - monitors.started:+.0f} s" if starts else "with no event"
            notes.append(
                f"TensorBoard events in {_shown(path, folder)} start {when} from this run's first monitor, "
                f"outside its {ended - monitors.started:.0f} s: another run's, not used"
            )
    if len(matching) > 1:
        shown = ", ".join(_shown(path, folder) for path in matching)
        notes.append(f"TensorBoard: {len(matching)} event folders start during this run ({shown}); none used")
    if len(matching) != 1:
        return None, notes
    accumulator = event_accumulator.EventAccumulator(str(matching[0]), size_guidance={event_accumulator.SCALARS: 0})
    accumulator.Reload()
    scalars = {}
    for tag in accumulator.Tags()["scalars"]:
        events = accumulator.Scalars(tag)
        series = pd.Series([event.value for event in events], index=[event.step for event in events], dtype=float)
        scalars[tag] = series[~series.index.duplicated(keep="last")].sort_index()
    return TensorBoardRun(matching[0], scalars), notes


def _shown(path: Path, folder: Path) -> str:
    """``path`` relative to the run folder when inside it, else in full."""
    return path.relative_to(folder).as_posix() if path.is_relative_to(folder) else str(path)


def zoo_updates_from_tensorboard(scalars: Mapping[str, pd.Series], rollout: int, total_timesteps: int) -> pd.DataFrame:
    """One row per logged PPO update (``rundir.UPDATE_COLUMNS``) from SB3's TensorBoard scalars.

    SB3 records an update's ``train/*`` values when the update runs and writes them at its next
    dump, after the next rollout, at step ``num_timesteps``: the update that ran at env step ``t``
    (``progress_remaining = 1 - t / total_timesteps``, when the clip range was evaluated) is logged
    at step ``t + rollout``. ``fps`` is left empty (SB3 logs it at the dump, not at the update).

    :param scalars: per TensorBoard tag, values indexed by step; ``train/clip_range`` is needed.
    :param rollout: env steps per rollout (``n_envs * n_steps``).
    :param total_timesteps: the run's budget.
    """
    steps = scalars["train/clip_range"].index.to_numpy()
    timestep = steps - rollout
    frame = pd.DataFrame(
        {
            "update": np.arange(1, len(steps) + 1),
            "timestep": timestep,
            "progress_remaining": 1.0 - timestep / total_timesteps,
        }
    )
    for column, (tag, sign) in _TENSORBOARD_UPDATE_TAGS.items():
        frame[column] = sign * scalars[tag].reindex(steps).to_numpy() if tag in scalars else np.nan
    return frame.reindex(columns=list(rundir.UPDATE_COLUMNS))


def load_zoo_run(folder: Path, root: Path, schedule_labels: Mapping[str, str] | None = None) -> Run:
    """Read one SB3 / rl-zoo log folder as a run.

    The env id comes from the monitor header (else the folder name ``<env_id>_<run_id>``); the
    ``seed`` field holds the zoo's run id (its experiment counter, not the RL seed). The schedule
    comes from, in this order: ``schedule_labels``; the clip range the run logged to TensorBoard
    (``train/clip_range``, ``fit_clip_schedule``); ``args.yml``'s ``schedule`` (the authors' fork);
    ``config.yml``'s ``clip_range``; a folder-name token; else ``unknown``. The TensorBoard scalars
    also give the per-update clip fraction and clip range (``updates``). The budget is ``args.yml``'s
    ``n_timesteps`` when positive (rl-zoo's ``-n``), else ``config.yml``'s. The last-100 curve for
    ``curve_mean`` is read at the rollout boundaries ``k * n_envs * n_steps`` from the config
    (defaults 1 and 2048), or at every episode end when there is no config.

    :param folder: the run folder (holding ``*.monitor.csv``).
    :param root: the folder that was loaded (for relative names and labels).
    :param schedule_labels: schedule per run folder name or relative path (see ``load_runs``).
    """
    folder = Path(folder)
    relative = folder.relative_to(root) if folder != root else Path(folder.name)
    monitors = read_zoo_monitors(folder)
    episodes = monitors.episodes
    match = _ZOO_RUN_FOLDER.match(folder.name)
    env_id = monitors.env_id or (match["env_id"] if match else folder.name)
    run_id = int(match["run_id"]) if match else 0
    config = _read_optional_zoo_config(folder / env_id / "config.yml")
    args = _read_optional_zoo_config(folder / env_id / "args.yml")

    hyperparams = config or {}
    total = int(float(hyperparams.get("n_timesteps", episodes["timestep"].iloc[-1] if len(episodes) else 0)))
    if args is not None and int(args.get("n_timesteps") or -1) > 0:
        total = int(args["n_timesteps"])
    rollout = int(hyperparams.get("n_envs", ZOO_DEFAULT_N_ENVS)) * int(hyperparams.get("n_steps", SB3_DEFAULT_N_STEPS))

    tensorboard, notes = find_zoo_tensorboard(folder, env_id, args, monitors)
    updates = None
    if tensorboard is not None and "train/clip_range" in tensorboard.scalars:
        updates = zoo_updates_from_tensorboard(tensorboard.scalars, rollout, total)
        notes.append(f"clip fraction and clip range per update from TensorBoard ({_shown(tensorboard.path, folder)})")
    else:
        notes.append("no TensorBoard train/clip_range: no clip-fraction or clip-range curve for this run")
    labels = dict(schedule_labels or {})
    label = labels.get(relative.as_posix()) or labels.get(folder.name)
    schedule, schedule_notes = _zoo_schedule(label, updates, args, config, relative)
    notes += schedule_notes

    if config is not None:
        grid = np.arange(rollout, max(total, rollout) + 1, rollout, dtype=float)
        notes.append(f"curve_mean read every rollout of {rollout} steps (n_envs x n_steps from config.yml)")
    else:
        grid = episodes["timestep"].to_numpy(dtype=float)
        notes.append("curve_mean read at every episode end (no config.yml, so no rollout size)")

    return Run(
        suite=ZOO_SUITE,
        engine=ZOO_ENGINE,
        env_id=env_id,
        schedule=schedule,
        seed=run_id,
        path=folder,
        source="zoo",
        episodes=episodes[["r", "l", "timestep"]],
        updates=updates,
        evaluations=_read_zoo_evaluations(folder / "evaluations.npz"),
        curve_grid=grid,
        total_timesteps=total,
        wall_seconds=monitors.wall_seconds,
        bootstrap_timeouts=None,
        versions={},
        notes=notes,
    )


def _zoo_schedule(
    label: str | None,
    updates: pd.DataFrame | None,
    args: Mapping[str, Any] | None,
    config: Mapping[str, Any] | None,
    relative: Path,
) -> tuple[str, list[str]]:
    """A zoo run's schedule from its first source that names one (``load_zoo_run``), with notes."""
    if label:
        return label, [f"schedule {label!r} from the user-supplied mapping"]
    notes = []
    if updates is not None:
        fitted = fit_clip_schedule(updates["progress_remaining"], updates["clip_range"])
        if fitted is not None:
            return fitted.type_name, [
                f"schedule {fitted.type_name!r} from TensorBoard train/clip_range: its {len(updates)} updates "
                f"follow {fitted!r}"
            ]
        notes.append("TensorBoard train/clip_range follows no constant, linear or exponential (alpha 0.99) schedule")
    schedule_arg = (args or {}).get("schedule")
    named = _SCHEDULE_WORDS.get(str(schedule_arg).lower())
    if named:
        return named, [*notes, f"schedule {named!r} from args.yml schedule={schedule_arg!r}"]
    clip_range = (config or {}).get("clip_range")
    named = schedule_from_zoo_clip_range(clip_range)
    if named:
        return named, [*notes, f"schedule {named!r} from config.yml clip_range={clip_range!r}"]
    named = schedule_from_folder(relative)
    if named:
        return named, [*notes, f"schedule {named!r} from the folder name {relative.as_posix()!r}"]
    return UNKNOWN_SCHEDULE, [
        *notes,
        "schedule unknown: no mapping, no TensorBoard clip range, no schedule in args.yml, no clip_range in "
        "config.yml, no schedule in the folder name",
    ]


def _read_zoo_evaluations(path: Path) -> pd.DataFrame | None:
    """rl-zoo's ``evaluations.npz`` (timesteps [n_eval], results and ep_lengths [n_eval, n_ep])
    as the long ``timestep, episode, return, length`` table of ``evaluations.csv``. SB3 0.10 stored
    ``results`` as [n_eval, n_ep, 1] (a reward array per episode); that last axis is dropped."""
    if not path.exists():
        return None
    with np.load(path) as data:
        timesteps, results, lengths = data["timesteps"], data["results"], data["ep_lengths"]
    if results.ndim == 3 and results.shape[2] == 1:
        results = results[..., 0]
    if results.ndim != 2 or results.shape != lengths.shape or len(timesteps) != len(results):
        raise UnreadableRun(
            f"{path.name}: results {results.shape}, ep_lengths {lengths.shape} and timesteps {timesteps.shape} "
            "do not make [n_eval, n_episodes]"
        )
    n_eval, n_episodes = results.shape
    return pd.DataFrame(
        {
            "timestep": np.repeat(timesteps, n_episodes),
            "episode": np.tile(np.arange(n_episodes), n_eval),
            "return": results.reshape(-1),
            "length": lengths.reshape(-1),
        }
    )
