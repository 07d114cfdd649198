"""A job, the runner's unit of work, and training it in whichever process runs it."""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from clipdecay import rundir
from clipdecay.engines import get_train, get_train_group
from clipdecay.spec import RunSpec


@dataclass(frozen=True)
class Job:
    """One unit of work: a single spec, or a group an engine trains as one program.

    :param specs: the runs of the job (one, or the members of a group).
    :param run_dirs: their run directories, in the same order.
    """

    specs: tuple[RunSpec, ...]
    run_dirs: tuple[Path, ...]

    @property
    def label(self) -> str:
        first = self.specs[0]
        if len(self.specs) == 1:
            return f"{first.env_id} {first.schedule} seed {first.seed}"
        return f"{first.env_id} group of {len(self.specs)} ({first.engine})"

    @property
    def timesteps(self) -> int:
        """The env-step budget of all its runs together."""
        return sum(spec.total_timesteps for spec in self.specs)


def train_job(
    job: Job, gym_packages: Sequence[str] = (), report_steps: Callable[[int], None] | None = None
) -> None:
    """Train ``job`` into its (prepared) run directories; never raises for a failing run.

    The engine writes ``status: failed`` for a run that raises; anything that goes wrong before the
    engine gets that far (an import, a custom env package) is written here, so every run of the job
    ends with a ``result.json`` unless the process itself dies or is interrupted.

    :param gym_packages: modules to import first (``import_gym_packages``).
    :param report_steps: called after every update with the env steps the job's runs have taken.
    """
    started = time.time()
    members = len(job.specs)
    progress = None if report_steps is None else lambda row: report_steps(row["timestep"] * members)
    try:
        import_gym_packages(gym_packages)
        engine = job.specs[0].engine
        train_group = get_train_group(engine)
        if train_group is not None:
            train_group(list(job.specs), list(job.run_dirs), progress=progress)
        else:
            get_train(engine)(job.specs[0], job.run_dirs[0], progress=progress)
    except Exception as err:
        for run_dir in job.run_dirs:
            if rundir.read_result(run_dir) is None:
                rundir.write_failed(run_dir, err, wall_seconds=time.time() - started)


def import_gym_packages(modules: Sequence[str]) -> None:
    """Import modules that register extra Gymnasium ids (rl-zoo3's ``--gym-packages``).

    :param modules: importable module names, e.g. ``["my_envs"]``.
    """
    for module in modules:
        importlib.import_module(module)
