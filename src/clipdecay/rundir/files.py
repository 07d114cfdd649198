"""The run directory's files: their names, their columns, and reading them back (plain or gzipped).

The layout and what each file holds is ``clipdecay.rundir``'s docstring; the records ``spec.json``
and ``result.json`` are ``records``; writing a run is ``write``; compaction is ``compact``.
"""

from __future__ import annotations

from pathlib import Path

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
    frame = pd.read_csv(existing_csv(run_dir, MONITOR_FILE), skiprows=1)
    frame = frame.astype({"r": float, "l": int, "t": float, "timestep": int, "env": int})  # typed when empty too
    return frame.sort_values(["timestep", "env"], kind="stable").reset_index(drop=True)


def read_updates(run_dir: Path) -> pd.DataFrame:
    return pd.read_csv(existing_csv(run_dir, UPDATES_FILE))


def read_evaluations(run_dir: Path) -> pd.DataFrame | None:
    path = csv_path(run_dir, EVALUATIONS_FILE)
    return pd.read_csv(path) if path is not None else None


def existing_csv(run_dir: Path, name: str) -> Path:
    path = csv_path(run_dir, name)
    if path is None:
        raise FileNotFoundError(f"{Path(run_dir) / name} (nor {name}{GZIP_SUFFIX})")
    return path


def logged_timestep(run_dir: Path) -> int:
    """The ``timestep`` of the last complete row of a running run's ``updates.csv`` (0 before the first)."""
    try:
        text = (Path(run_dir) / UPDATES_FILE).read_text()
    except OSError:
        return 0
    # ``CsvLog`` ends every row with a newline: text after the last one is a row being written
    lines = text[: text.rfind("\n") + 1].splitlines()
    if len(lines) < 2:
        return 0
    try:
        return int(lines[-1].split(",")[UPDATE_COLUMNS.index("timestep")])
    except (IndexError, ValueError):
        return 0
