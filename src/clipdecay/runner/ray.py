"""The Ray executor: one Ray task per job, trained on whichever node runs it.

A task trains in a temporary directory and returns the run's files; the driver writes them into the
output root, ``result.json`` last, so the output root need not be shared storage. Ray retries a
task whose worker or node dies (``RAY_MAX_RETRIES``); a run that raises is not retried (it would
fail again). Tasks report their env steps to a ``StepBoard`` actor, which the driver reads while it
waits. Ray itself is imported only when a grid uses it.
"""

from __future__ import annotations

import socket
import tempfile
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from clipdecay import rundir
from clipdecay.runner.interrupt import interrupts_deferred, sigterm_as_interrupt
from clipdecay.runner.jobs import Job, train_job
from clipdecay.runner.planning import prepare_job, start_order
from clipdecay.runner.progress import GridProgress, GridSummary

RAY_MAX_RETRIES = 3
"""Ray re-runs a task whose worker process or node died this many times before it counts as failed."""
RAY_REPORT_SECONDS = 0.5
"""A Ray task tells the driver its env steps at most this often (``StepReporter``)."""
RAY_CONNECT_SECONDS = 5.0
"""A Ray cluster's address counts as unreachable when a connection to it takes longer than this (the
same bound as Ray's own first attempt to reach a GCS)."""


@contextmanager
def ray_session(workers: int | None, address: str | None) -> Iterator[int]:
    """Ray for the grid: a new local instance (``workers`` CPUs) or the cluster at ``address``, unless
    this process is connected already. Yields the cluster's CPUs; shuts down what it started.

    Raises ``ValueError`` (one line) when ``address`` cannot be reached (``check_ray_address``) or Ray
    refuses the connection (e.g. a cluster that wants an authentication token).
    """
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address is not None:
            check_ray_address(address)
        try:
            ray.init(  # "local": always a new instance, never one an earlier process left running
                address=address or "local",
                num_cpus=workers if address is None else None,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
        except ConnectionError as err:  # ray.exceptions.AuthenticationError is one too
            if address is None:
                raise
            raise ValueError(f"ray address {address!r}: {str(err).splitlines()[0]}") from None
    try:
        yield int(ray.cluster_resources().get("CPU", 1))
    finally:
        if started_here:
            ray.shutdown()


def check_ray_address(address: str, timeout: float = RAY_CONNECT_SECONDS) -> None:
    """Raise ``ValueError`` (one line) unless a Ray cluster's address accepts a connection in ``timeout`` s.

    ``ray.init(address=...)`` does not bound its wait for a cluster that is not there: it retries its
    connection to the cluster's GCS (the head node's control store, the port ``ray start --head``
    prints) 20 times by default, each try waiting out Ray's connection and cluster-id timeouts, so a
    wrong address would hang the grid for many minutes. Ray offers no documented option to shorten
    that wait (only internal ``RAY_...`` environment variables, which would change Ray's behaviour
    for the whole process), so the address is probed first with a plain TCP connection to the GCS
    port, bounded by ``timeout``. The address probed is the one ``ray.init`` would use: ``auto`` is
    looked up as Ray does (``RAY_ADDRESS``, or the cluster the last ``ray start`` on this machine
    made), and ``localhost`` becomes this node's address, on which the GCS listens. A Ray Client
    address (``ray://host:port``) is probed at its host and port. A port that accepts connections but
    is not a Ray cluster still gets Ray's wait.

    :param address: as ``ray.init`` takes it: ``host:port``, ``auto`` or ``ray://host:port``.
    :param timeout: seconds a connection may take.
    """
    from ray._private.services import canonicalize_bootstrap_address_or_die  # what ray.init resolves with

    client_prefix = "ray://"
    try:
        if address.startswith(client_prefix):
            target = address[len(client_prefix) :]
        else:
            target = canonicalize_bootstrap_address_or_die(address)
        host, _, port = target.rpartition(":")
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as err:  # ConnectionError (nothing found for auto) is an OSError
        reason = f"nothing answered within {timeout:g} s" if isinstance(err, TimeoutError) else str(err)
        raise ValueError(
            f"ray address {address!r}: no Ray cluster reachable ({reason}); expected the address of a running "
            "cluster's head node (host:port, as `ray start --head` prints it), or auto for one started here"
        ) from None


class StepBoard:
    """A Ray actor (on the driver's node) that the tasks tell their env steps and the driver reads."""

    def __init__(self) -> None:
        self._steps: dict[int, int] = {}

    def report(self, job: int, steps: int) -> None:
        """Job number ``job`` (its index in the grid) has taken ``steps`` env steps."""
        self._steps[job] = steps

    def steps(self) -> dict[int, int]:
        """The last report of every job that has reported."""
        return dict(self._steps)


class StepReporter:
    """A Ray task's progress callback: tells the ``StepBoard`` its job's env steps, at most every
    ``RAY_REPORT_SECONDS`` (the call does not wait for the actor).

    :param board: the ``StepBoard`` actor's handle.
    :param job: the job's index in the grid.
    """

    def __init__(self, board: Any, job: int):
        self.board = board
        self.job = job
        self._last_report = -float("inf")

    def __call__(self, steps: int) -> None:
        now = time.monotonic()
        if now - self._last_report >= RAY_REPORT_SECONDS:
            self._last_report = now
            self.board.report.remote(self.job, steps)


def ray_job(job: Job, gym_packages: Sequence[str], report_steps: StepReporter | None = None) -> list[dict[str, bytes]]:
    """A Ray task: train ``job`` in a temporary directory on this node, return each run's files."""
    with tempfile.TemporaryDirectory(prefix="clipdecay-") as scratch:
        local = Job(job.specs, tuple(Path(scratch) / f"run_{k}" for k in range(len(job.specs))))
        for spec, run_dir in zip(local.specs, local.run_dirs, strict=True):
            rundir.prepare(run_dir, spec.to_json())
        train_job(local, gym_packages, report_steps)
        return [
            {path.name: path.read_bytes() for path in sorted(run_dir.iterdir()) if path.is_file()}
            for run_dir in local.run_dirs
        ]


def write_returned_files(run_dir: Path, files: dict[str, bytes]) -> None:
    """Write a run's files that came back from a Ray task; ``result.json`` last, atomically."""
    for name, content in files.items():
        if name != rundir.RESULT_FILE:
            (run_dir / name).write_bytes(content)
    if rundir.RESULT_FILE in files:
        rundir.atomic_write_text(run_dir / rundir.RESULT_FILE, files[rundir.RESULT_FILE].decode())


def run_ray(jobs: Sequence[Job], gym_packages: list[str], progress: GridProgress, summary: GridSummary) -> None:
    """Train ``jobs`` as Ray tasks on the connected cluster (``ray_session``), into ``summary``.

    :param gym_packages: modules each task imports before training.
    """
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    task = ray.remote(ray_job)
    # on the driver's node, which the grid cannot outlive anyway; it takes no CPU from the runs
    here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
    board = ray.remote(StepBoard).options(num_cpus=0, scheduling_strategy=here).remote()
    waiting = list(enumerate(start_order(jobs)))  # (index in the grid, job) not yet submitted
    pending: dict[Any, tuple[int, Job]] = {}
    reported: dict[int, int] = {}  # env steps of the jobs that have reported, by index
    try:
        with sigterm_as_interrupt():
            while waiting:
                with interrupts_deferred():  # an interrupt finds the job waiting or submitted, not between
                    index, planned = waiting.pop(0)
                    job, done_since = prepare_job(planned)
                    progress.found_done(done_since, summary)
                    if job is None:
                        continue
                    cpus = max(spec.torch_threads for spec in job.specs)
                    ref = task.options(num_cpus=cpus, max_retries=RAY_MAX_RETRIES, retry_exceptions=False).remote(
                        job, gym_packages, StepReporter(board, index)
                    )
                    pending[ref] = (index, job)
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                for ref in ready:
                    _, job = pending.pop(ref)
                    try:
                        for run_dir, files in zip(job.run_dirs, ray.get(ref), strict=True):
                            write_returned_files(run_dir, files)
                    except ray.exceptions.RayError as err:  # the worker or node died, retries used up
                        for run_dir in job.run_dirs:
                            rundir.write_failed(run_dir, f"{type(err).__name__}: {str(err).splitlines()[0]}")
                    progress.finished(job, summary)
                reported = ray.get(board.steps.remote())
                progress.running(sum(reported.get(index, 0) for index, _ in pending.values()))
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref, force=True)
        for index, job in pending.values():
            progress.interrupted(job, summary, started=index in reported)
        for _, job in waiting:
            progress.interrupted(job, summary, started=False)
