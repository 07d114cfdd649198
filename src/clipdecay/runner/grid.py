"""``run_grid``: plan a grid, run it on the chosen executor, report what it did."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from clipdecay.runner.jobs import Job
from clipdecay.runner.local import local_slots, local_worker_cores, run_local
from clipdecay.runner.planning import describe_plan, make_jobs, pending_runs
from clipdecay.runner.progress import GridProgress, GridSummary
from clipdecay.runner.ray import ray_session, run_ray
from clipdecay.spec import RunSpec

EXECUTORS = ("local", "ray")


def run_grid(
    specs: Sequence[RunSpec],
    out: Path,
    *,
    executor: str = "local",
    workers: int | None = None,
    ray_address: str | None = None,
    gym_packages: Sequence[str] = (),
    quiet: bool = False,
    on_start: Callable[[Sequence[Job]], None] | None = None,
    on_progress: Callable[[int], None] | None = None,
    pin_workers: bool = True,
) -> GridSummary:
    """Run every spec not yet done under ``out``; return what happened.

    :param specs: the grid (e.g. ``load_suite("paper").expand()``).
    :param out: the output root; run ``k`` goes to ``specs[k].run_dir(out)``.
    :param executor: ``local`` (worker processes on this machine) or ``ray``.
    :param workers: local: processes at a time (default: the number of cores); ray without
        ``ray_address``: the CPUs of the local Ray instance started here (default: all cores). The
        grid's groups are cut at the workers' shares of the env steps (``plan``); on Ray the workers are the
        cluster's CPUs when the grid starts, divided by the CPUs a job asks for (``torch_threads``).
    :param ray_address: a Ray cluster to join (``auto``: the one ``ray start`` made on this machine);
        None starts a local Ray instance for the grid.
    :param gym_packages: modules to import in every worker before training (custom Gymnasium ids).
    :param quiet: no progress bar (the per-run lines are still printed).
    :param on_start: called with the jobs once planning is done (tests use it to watch the grid).
    :param on_progress: called with the grid's env steps so far whenever the progress bar advances.
    :param pin_workers: local: keep each worker on its own share of the cores (``worker_cores``) when
        there are at least as many cores as workers and the jobs are single runs of about equal
        length (``pins_workers``); False lets every worker use every core.
    """
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {list(EXECUTORS)}, got {executor!r}")
    if workers is not None and workers <= 0:
        raise ValueError(f"workers: expected a positive number of processes, got {workers}")
    out = Path(out)
    pending, skipped = pending_runs(specs, out)  # every check, before Ray starts or anything is created
    summary = GridSummary(skipped=list(skipped))
    session = local_slots(workers) if executor == "local" else ray_session(workers, ray_address)
    with session as cpus:
        # a local worker is one process, whatever its threads; a Ray job asks for torch_threads CPUs
        threads = max((spec.torch_threads for spec in pending), default=1)
        slots = cpus if executor == "local" else max(cpus // threads, 1)
        jobs = make_jobs(pending, out, slots)
        cores = local_worker_cores(jobs, slots) if executor == "local" and pin_workers else None
        if on_start is not None:
            on_start(jobs)
        progress = GridProgress(jobs, len(skipped), quiet, on_progress)
        if jobs:
            progress.write(describe_plan(jobs, slots, cores))
        try:
            if executor == "local":
                run_local(jobs, slots, list(gym_packages), progress, summary, cores)
            else:
                run_ray(jobs, list(gym_packages), progress, summary)
        finally:
            progress.close()
    return summary
