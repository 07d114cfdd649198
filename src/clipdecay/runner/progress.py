"""What a grid shows while it runs and what it did: the progress bar and per-run lines, the summary."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from clipdecay import rundir
from clipdecay.runner.jobs import Job
from clipdecay.spec import RunSpec


@dataclass
class GridSummary:
    """What a grid did. ``failed`` maps run directories to the first line of their error."""

    done: list[Path] = field(default_factory=list)
    failed: dict[Path, str] = field(default_factory=dict)
    skipped: list[Path] = field(default_factory=list)
    interrupted: list[Path] = field(default_factory=list)

    @property
    def exit_code(self) -> int:
        """0 when every run is done, 130 after an interrupt, 1 when any run failed."""
        if self.interrupted:
            return 130
        return 1 if self.failed else 0

    def describe(self) -> str:
        total = len(self.done) + len(self.failed) + len(self.skipped) + len(self.interrupted)
        lines = [
            f"grid: {total} runs: {len(self.done)} done, {len(self.failed)} failed, "
            f"{len(self.skipped)} skipped (already done)"
            + (f", {len(self.interrupted)} interrupted (rerun to finish them)" if self.interrupted else "")
        ]
        for run_dir, error in self.failed.items():
            lines.append(f"  failed: {run_dir}: {error} (traceback in {run_dir / rundir.RESULT_FILE})")
        return "\n".join(lines)


class GridProgress:
    """Progress of a grid: a tqdm bar over env steps (ETA and steps/s from tqdm), one line per run.

    The executors say how far their running jobs are (``running``): local jobs by the last row of
    their ``updates.csv`` (no channel from the workers is needed, so a killed worker cannot break it),
    Ray jobs through the ``StepBoard`` their tasks report to. ``steps`` never goes back (a retried Ray
    task starts again from 0).

    :param jobs: the grid's jobs still to run.
    :param skipped: the runs found done when the grid was planned.
    :param quiet: no bar (the per-run lines are still printed).
    :param on_steps: called with ``steps`` whenever it advances.
    """

    def __init__(
        self, jobs: Sequence[Job], skipped: int, quiet: bool, on_steps: Callable[[int], None] | None = None
    ):
        from tqdm import tqdm

        self.runs_total = sum(len(job.specs) for job in jobs) + skipped
        self.runs_finished = skipped
        self.failures = 0
        self.steps = 0  # env steps of the grid so far: finished runs and what the running ones have taken
        self._total_steps = sum(job.timesteps for job in jobs)
        self._finished_steps = 0
        self._on_steps = on_steps
        self._bar = tqdm(
            total=self._total_steps,
            unit="step",
            unit_scale=True,
            dynamic_ncols=True,
            disable=quiet,
            desc="grid",
        )
        self._show_counts()

    def running(self, steps: int) -> None:
        """Move the bar to the steps of finished runs plus ``steps``, those the running jobs have taken."""
        reached = min(self._finished_steps + steps, self._total_steps)
        if reached > self.steps:
            self._bar.update(reached - self.steps)
            self.steps = reached
            if self._on_steps is not None:
                self._on_steps(reached)

    def finished(self, job: Job, summary: GridSummary) -> None:
        """Count the runs of a finished ``job`` and print one line per run (results from disk)."""
        for spec, run_dir in zip(job.specs, job.run_dirs, strict=True):
            result = rundir.read_result(run_dir) or {}
            self.runs_finished += 1
            label = run_label(spec)
            if result.get("status") == "done":
                summary.done.append(run_dir)
                line = (
                    f"done    {label}: last100 {format_metric(result.get('last100'))}, mean_all "
                    f"{format_metric(result.get('mean_all'))}, {result.get('wall_seconds', 0):.0f}s"
                )
            else:
                self.failures += 1
                error = str(result.get("error") or "no result.json").splitlines()[0]
                summary.failed[run_dir] = error
                line = f"FAILED  {label}: {error}"
            self._bar.write(f"[{self.runs_finished}/{self.runs_total}] {line}")
        self._finished_steps += job.timesteps
        self.running(0)
        self._show_counts()

    def found_done(self, runs: Sequence[tuple[RunSpec, Path]], summary: GridSummary) -> None:
        """Count planned runs that were found done when their job was about to start (``prepare_job``)."""
        for spec, run_dir in runs:
            summary.skipped.append(run_dir)
            self.runs_finished += 1
            self._finished_steps += spec.total_timesteps
            self._bar.write(
                f"[{self.runs_finished}/{self.runs_total}] skipped {run_label(spec)}: "
                "done since the plan (another process on this directory), left as it is"
            )
            self.running(0)
            self._show_counts()

    def interrupted(self, job: Job, summary: GridSummary, started: bool) -> None:
        """Count the runs of a ``job`` that the grid's interrupt stopped (``started``) or kept from
        starting, and print one line per run; a run of a started job that was done by then is done."""
        for spec, run_dir in zip(job.specs, job.run_dirs, strict=True):
            if started and rundir.is_done(run_dir):
                summary.done.append(run_dir)
                continue
            summary.interrupted.append(run_dir)
            self._bar.write(f"interrupted {run_label(spec)}: {'stopped while training' if started else 'not started'}")

    def _show_counts(self) -> None:
        self._bar.set_postfix_str(f"runs {self.runs_finished}/{self.runs_total}, failed {self.failures}")

    def write(self, line: str) -> None:
        """Print ``line`` above the bar (also with ``quiet``)."""
        self._bar.write(line)

    def close(self) -> None:
        self._bar.close()


def run_label(spec: RunSpec) -> str:
    """A run as its lines name it: ``CartPole-v1 linear seed 0``."""
    return f"{spec.env_id} {spec.schedule} seed {spec.seed}"


def format_metric(value: float | None) -> str:
    """A headline metric of ``result.json`` as the command line prints it (``n/a`` when absent)."""
    return "n/a" if value is None else f"{value:.2f}"
