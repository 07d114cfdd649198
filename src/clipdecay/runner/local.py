"""The local executor: one fresh worker process per job, at most ``workers`` at a time.

A process per job isolates everything: a run that raises writes ``status: failed`` with its
traceback; a process that dies (segfault, ``kill -9``, out of memory) is recorded as failed by the
driver with its exit signal. Neither stops the grid.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import signal
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from clipdecay import rundir
from clipdecay.runner.interrupt import EXIT_INTERRUPTED, interrupt_once, interrupts_deferred, sigterm_as_interrupt
from clipdecay.runner.jobs import Job, train_job
from clipdecay.runner.pinning import pins_workers, worker_cores
from clipdecay.runner.planning import prepare_job, start_order
from clipdecay.runner.progress import GridProgress, GridSummary


@contextmanager
def local_slots(workers: int | None) -> Iterator[int]:
    """The local executor's worker processes: ``workers``, or the number of cores."""
    yield workers or multiprocessing.cpu_count()


def local_worker_cores(jobs: Sequence[Job], workers: int) -> list[set[int]] | None:
    """The cores each local worker is kept on (``worker_cores`` of this process's usable cores), or
    None when the grid's jobs are not pinned (``pins_workers``)."""
    if not pins_workers([len(job.specs) for job in jobs], [job.timesteps for job in jobs], workers):
        return None
    return worker_cores(workers, os.sched_getaffinity(0))


def run_local(
    jobs: Sequence[Job],
    workers: int,
    gym_packages: list[str],
    progress: GridProgress,
    summary: GridSummary,
    pinned: Sequence[set[int]] | None,
) -> None:
    """Train ``jobs`` on ``workers`` local processes, longest first (``start_order``), into ``summary``.

    :param gym_packages: modules each worker imports before training.
    :param pinned: the cores of each worker (``local_worker_cores``), or None: every worker on every core.
    """
    # Workers come from a fork server that has imported the runner and the torch/SB3 engine once
    # (otherwise every worker would import them again): each job still gets a fresh process, forked
    # from a parent that never trained, ran XLA or started a thread pool. JAX is not preloaded: it
    # must not be imported before a fork (its runtime is multithreaded), so the jax engine imports
    # in the worker.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["clipdecay.runner", "clipdecay.engines.sb3"])
    waiting = start_order(jobs)
    running: dict[Any, tuple[Any, Job, set[int] | None]] = {}  # process sentinel -> (process, job, its cores)
    free_cores: list[set[int] | None] = list(pinned) if pinned else [None] * workers  # one entry per slot
    try:
        with sigterm_as_interrupt():
            while waiting or running:
                while waiting and len(running) < workers:
                    with interrupts_deferred():  # an interrupt finds the job waiting or running, not between
                        job, done_since = prepare_job(waiting.pop(0))
                        progress.found_done(done_since, summary)
                        if job is None:
                            continue
                        cores = free_cores.pop(0)
                        process = context.Process(
                            target=_local_worker, args=(job, gym_packages, cores), name=job.label
                        )
                        process.start()
                        running[process.sentinel] = (process, job, cores)
                for sentinel in multiprocessing.connection.wait(list(running), timeout=1.0):
                    process, job, cores = running.pop(sentinel)
                    free_cores.append(cores)
                    process.join()
                    _record_dead_worker(job, process.exitcode)
                    progress.finished(job, summary)
                progress.running(sum(_logged_steps(job) for _, job, _ in running.values()))
    except KeyboardInterrupt:
        _stop_workers([process for process, _, _ in running.values()])
        for _, job, _ in running.values():
            progress.interrupted(job, summary, started=True)
        for job in waiting:
            progress.interrupted(job, summary, started=False)


def _local_worker(job: Job, gym_packages: Sequence[str], cores: set[int] | None) -> None:
    # Ctrl-C reaches the whole process group: the engine sees KeyboardInterrupt and leaves its run
    # incomplete. SIGTERM (sent by the driver when it stops) is turned into the same interrupt.
    interrupt_once()
    try:
        # Pinned first, before JAX is imported: XLA sizes its CPU thread pool from the cores the
        # process may use, so a pinned jax worker computes on its own cores only (docs/usage.md,
        # "Running a grid").
        if cores is not None:
            os.sched_setaffinity(0, cores)
        train_job(job, gym_packages)
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)  # no traceback: the driver reports the interrupted runs


def _record_dead_worker(job: Job, exitcode: int | None) -> None:
    """A worker that ended without ``result.json`` for a run died: say so in that run's result."""
    for run_dir in job.run_dirs:
        if rundir.read_result(run_dir) is None:
            if exitcode and exitcode < 0:
                ended = f"killed by signal {signal.Signals(-exitcode).name}"
            else:
                ended = "interrupted" if exitcode == EXIT_INTERRUPTED else f"exit code {exitcode}"
            rundir.write_failed(run_dir, f"WorkerDied: the worker process ended ({ended}) before the run finished")


def _stop_workers(processes: Sequence[Any], grace_seconds: float = 10.0) -> None:
    """Interrupt the workers (they leave their runs incomplete), then kill what is still alive after
    ``grace_seconds`` or at a second Ctrl-C."""
    for process in processes:
        if process.is_alive():
            process.terminate()  # SIGTERM -> KeyboardInterrupt in the worker
    deadline = time.time() + grace_seconds
    try:
        for process in processes:
            process.join(max(deadline - time.time(), 0))
    except KeyboardInterrupt:
        pass  # asked again: wait no longer
    for process in processes:
        if process.is_alive():
            process.kill()
            process.join()


def _logged_steps(job: Job) -> int:
    """Env steps a running job has logged: the last ``updates.csv`` row's timestep, per member."""
    return rundir.logged_timestep(job.run_dirs[0]) * len(job.specs)
