"""Run a grid of RunSpecs on local worker processes or on a Ray cluster: resumable, failure-isolated.

``run_grid(specs, out)`` is what ``clipdecay run`` calls:

1. **Plan.** Every spec and run directory is checked before any work starts: a spec its engine
   cannot run is an error naming the field (the engine's ``check_spec``); a directory (``rundir.status``)
   that holds another spec is an error naming the fields; done runs are skipped; failed and
   incomplete ones are redone from scratch. The pending runs become *jobs*: one spec each, or, for
   an engine with ``train_group`` (the JAX engine), one job per group of specs with the same
   ``engines.group_key`` (equal but for seed, schedule and clip_range), trained as one program; a
   spec its engine cannot batch (``can_batch``: the jax engine's host-stepped envs) is a job of its
   own. Groups are cut into contiguous parts where they reach past a worker's share of the grid's env
   steps (``part_sizes``), so that no worker is left idle while another trains a long group.
2. **Execute.** ``local``: one fresh worker process per job (forked from a fork server that has
   imported torch and SB3, never from a process that trained), at most ``workers`` at a time, each
   on its own cores when ``pins_workers`` says so. A process per job isolates
   everything: a run that raises writes ``status: failed`` with its traceback; a process that dies
   (segfault, ``kill -9``, out of memory) is recorded as failed by the driver with its exit signal.
   Neither stops the grid. ``ray``: one Ray task per job with a CPU request, trained in a temporary
   directory on whichever node runs it; the task returns the files, and the driver writes them into
   ``out``, ``result.json`` last, so ``out`` need not be shared storage. Ray retries a task whose
   worker or node dies (``max_retries``); a run that raises is not retried (it would fail again).
3. **Report.** A progress bar over the grid's env steps (runs done of total, failures, steps/s and
   ETA from tqdm), one line per finished run with its headline metric, and a ``GridSummary``. Local
   jobs are followed through their ``updates.csv``; Ray tasks report their steps to a ``StepBoard``
   actor, which the driver reads while it waits.

Ctrl-C (or SIGTERM) stops the grid: finished runs stay, interrupted ones are left without
``result.json`` and are redone by the next ``run``. Nothing is ever written into a finished run.
"""

from __future__ import annotations

import importlib
import math
import multiprocessing
import multiprocessing.connection
import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from clipdecay import rundir
from clipdecay.engines import get_check_spec, get_train, get_train_group, group_key
from clipdecay.spec import RunSpec, counted

EXECUTORS = ("local", "ray")
RAY_MAX_RETRIES = 3
"""Ray re-runs a task whose worker process or node died this many times before it counts as failed."""
RAY_REPORT_SECONDS = 0.5
"""A Ray task tells the driver its env steps at most this often (``StepReporter``)."""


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


# --- plan -----------------------------------------------------------------------------------------


def plan(specs: Sequence[RunSpec], out: Path, workers: int = 1) -> tuple[list[Job], list[Path]]:
    """The jobs still to run and the run directories already done, checked before any work.

    Raises ``ValueError`` naming the run and the field when a spec's engine cannot run it, and
    ``rundir.RunDirMismatch`` listing every directory that holds another spec; nothing is created.

    :param workers: jobs the executor runs at once; groups are cut where they reach past a worker's
        share of the env steps (``part_sizes``). 1 keeps every group whole.
    """
    pending, skipped = _pending(specs, out)
    return _jobs(pending, Path(out), workers), skipped


def _pending(specs: Sequence[RunSpec], out: Path) -> tuple[list[RunSpec], list[Path]]:
    """The specs not yet done and the run directories already done (``plan`` without the jobs)."""
    for spec in specs:
        try:
            get_check_spec(spec.engine)(spec)
        except ValueError as err:
            raise ValueError(f"{spec.env_id} {spec.schedule} seed {spec.seed}: {err}") from None
    out = Path(out)
    pending: list[RunSpec] = []
    skipped: list[Path] = []
    mismatches: list[str] = []
    for spec in specs:
        try:
            state = rundir.status(spec.run_dir(out), spec.to_json())
        except rundir.RunDirMismatch as err:
            mismatches.append(str(err))
            continue
        if state == "done":
            skipped.append(spec.run_dir(out))
        else:
            pending.append(spec)
    if mismatches:
        raise rundir.RunDirMismatch("\n".join(mismatches))
    return pending, skipped


def _jobs(specs: Sequence[RunSpec], out: Path, workers: int) -> list[Job]:
    """Single-spec jobs in the order of ``specs``, then each group's parts (``part_sizes``), in order."""
    groups: dict[str, list[RunSpec]] = {}
    jobs: list[Job] = []
    for spec in specs:
        key = group_key(spec)
        if key is None:
            jobs.append(Job((spec,), (spec.run_dir(out),)))
        else:
            groups.setdefault(key, []).append(spec)
    members = list(groups.values())
    sizes = part_sizes([len(group) for group in members], workers - len(jobs), [g[0].total_timesteps for g in members])
    for group, parts in zip(members, sizes, strict=True):
        start = 0
        for size in parts:
            part = group[start : start + size]
            start += size
            jobs.append(Job(tuple(part), tuple(spec.run_dir(out) for spec in part)))
    return jobs


MIN_PART = 2
"""No group is cut into parts of fewer specs. A group of one rounds differently in training (after 8
updates its parameters differ by 1e-7 to 4e-7 from the same member's in a group), so cutting off
single specs would change their runs. In groups of two or more a member trains identically (bit for
bit, measured: CartPole-v1 members of groups of 2, 3, 7 and 15 against the same runs in a group of
30, Pendulum-v0 groups of 2 against 5, and the classic grid with Pendulum-v0's group of 30 cut into
23 + 7, `benchmarks/measured/classic-grid-cut-epyc.md`); in that last one the exponential members'
evaluation returns and logged loss means still differed in the last float32 digits."""


def part_sizes(members: Sequence[int], slots: int, steps: Sequence[int] | None = None) -> list[list[int]]:
    """How groups are split over workers: the sizes of each group's contiguous parts, largest first.

    Group ``i`` has ``members[i]`` specs of ``steps[i]`` env steps each (default: 1). The groups,
    most env steps first, are laid end to end over ``slots`` workers of an equal share of all the env
    steps, and a group that reaches past a worker's share is cut there, at the nearest whole spec
    (McNaughton's wrap-around rule; 1959, for jobs that may be split): at most ``slots - 1`` cuts,
    and each worker's parts end within a few specs of its share. No part has fewer than ``MIN_PART``
    specs: a cut that would leave one moves to the next worker's share or takes the whole rest. So a grid whose
    largest group is past a share is not left to one worker while the others idle: the classic
    grid's Pendulum-v0, Acrobot-v1 and CartPole-v1 groups of 30 (60M, 30M, 3M env steps) on 2
    workers are Pendulum 23 + 7 and the others whole. ``part_sizes([30], 2) == [[15, 15]]``,
    ``part_sizes([30, 30], 3) == [[20, 10], [20, 10]]``, ``part_sizes([3], 2) == [[3]]``.
    """
    steps = [1] * len(members) if steps is None else list(steps)
    if slots <= 1:
        return [[n] for n in members]
    total = sum(n * s for n, s in zip(members, steps, strict=True))
    parts: list[list[int]] = [[] for _ in members]
    placed = 0  # env steps laid out so far
    worker = 0
    for i in sorted(range(len(members)), key=lambda i: -members[i] * steps[i]):
        left = members[i]
        while left:
            share_end = (worker + 1) * total / slots
            take = left if worker == slots - 1 else min(left, math.floor((share_end - placed) / steps[i] + 0.5))
            if left - take < MIN_PART:
                take = left
            elif take < MIN_PART:
                take = 0
            if take:
                parts[i].append(take)
                placed += take * steps[i]
                left -= take
            if left or placed >= share_end:
                worker = min(worker + 1, slots - 1)
    return [sorted(sizes, reverse=True) for sizes in parts]


# --- one job, in whichever process runs it ----------------------------------------------------------


def train_job(
    job: Job, gym_packages: Sequence[str] = (), report_steps: Callable[[int], None] | None = None
) -> None:
    """Train ``job`` into its (prepared) run directories; never raises for a failing run.

    The engine writes ``status: failed`` for a run that raises; anything that goes wrong before the
    engine gets that far (an import, a custom env package) is written here, so every run of the job
    ends with a ``result.json`` unless the process itself dies or is interrupted.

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
    """Import modules that register extra Gymnasium ids (rl-zoo3's ``--gym-packages``)."""
    for module in modules:
        importlib.import_module(module)


def worker_cores(workers: int, cores: Collection[int]) -> list[set[int]] | None:
    """The cores each local worker is kept on: ``cores`` dealt out into ``workers`` disjoint sets of
    equal size (leftover cores unused), or None (no pinning) when there are fewer cores than workers.
    ``worker_cores(2, [0, 1]) == [{0}, {1}]``, ``worker_cores(2, [0, 1, 2, 3, 4]) == [{0, 1}, {2, 3}]``."""
    per_worker = len(cores) // workers
    if per_worker == 0:
        return None
    ordered = sorted(cores)
    return [set(ordered[i * per_worker : (i + 1) * per_worker]) for i in range(workers)]


def pins_workers(job_runs: Sequence[int], job_timesteps: Sequence[int], workers: int) -> bool:
    """Whether local workers are kept on their own cores (``worker_cores``), from each job's runs and
    env steps: when every job is a single run and none has more env steps than a worker's share of
    the grid (all of them / ``workers``). Measured on 2 cores (README, "Running a grid"): single
    PyBullet runs, stepped from Python, gain 12-17% pinned, since an unpinned worker's XLA or torch
    threads only contend with the other worker's env step; a jax group is one XLA program that may
    use every core its pool sees, and 2 pinned CartPole groups ran at 0.87-1.02x of sharing. A job longer
    than its share would be left alone at the end on its share of the cores.
    ``pins_workers([1, 1, 1], [5, 5, 5], 2)`` is True; ``pins_workers([15, 15], [15, 15], 2)`` and
    ``pins_workers([1, 1, 1], [3, 30, 60], 2)`` are False."""
    single_runs = all(runs == 1 for runs in job_runs)
    return single_runs and max(job_timesteps, default=0) * workers <= sum(job_timesteps)


def start_order(jobs: Sequence[Job]) -> list[Job]:
    """The order in which the workers take the jobs: most env steps first (``Job.timesteps``, all of a
    job's runs), ties in the grid's order. This is Graham's LPT rule (longest processing time first;
    1969, within 4/3 of the shortest possible grid): the longest job never starts last, to run alone
    on one worker at the end. The classic grid's jobs are CartPole's, Acrobot's and Pendulum's groups,
    3M, 30M and 60M env steps; in the grid's order Pendulum's would start only when CartPole's is done."""
    return sorted(jobs, key=lambda job: -job.timesteps)


def _local_worker_cores(jobs: Sequence[Job], workers: int) -> list[set[int]] | None:
    """The cores each local worker is kept on (``worker_cores`` of this process's usable cores), or
    None when the grid's jobs are not pinned (``pins_workers``)."""
    if not pins_workers([len(job.specs) for job in jobs], [job.timesteps for job in jobs], workers):
        return None
    return worker_cores(workers, os.sched_getaffinity(0))


def _local_worker(job: Job, gym_packages: Sequence[str], cores: set[int] | None) -> None:
    # Pinned first, before JAX is imported: XLA sizes its CPU thread pool from the cores the process
    # may use, so a pinned jax worker computes on its own cores only (README, "Running a grid").
    if cores is not None:
        os.sched_setaffinity(0, cores)
    # Ctrl-C reaches the whole process group: the engine sees KeyboardInterrupt and leaves its run
    # incomplete. SIGTERM (sent by the driver when it stops) is turned into the same interrupt.
    signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    train_job(job, gym_packages)


def _raise_keyboard_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


# --- progress -------------------------------------------------------------------------------------


class GridProgress:
    """Progress of a grid: a tqdm bar over env steps (ETA and steps/s from tqdm), one line per run.

    The executors say how far their running jobs are (``running``): local jobs by the last row of
    their ``updates.csv`` (no channel from the workers is needed, so a killed worker cannot break it),
    Ray jobs through the ``StepBoard`` their tasks report to. ``steps`` never goes back (a retried Ray
    task starts again from 0).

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
            label = f"{spec.env_id} {spec.schedule} seed {spec.seed}"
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

    def found_done(self, spec: RunSpec, run_dir: Path, summary: GridSummary) -> None:
        """Count a planned run that was found done when its job was about to start."""
        summary.skipped.append(run_dir)
        self.runs_finished += 1
        self._finished_steps += spec.total_timesteps
        self._bar.write(
            f"[{self.runs_finished}/{self.runs_total}] skipped {spec.env_id} {spec.schedule} seed {spec.seed}: "
            "done since the plan (another process on this directory), left as it is"
        )
        self.running(0)
        self._show_counts()

    def _show_counts(self) -> None:
        self._bar.set_postfix_str(f"runs {self.runs_finished}/{self.runs_total}, failed {self.failures}")

    def write(self, line: str) -> None:
        """Print ``line`` above the bar (also with ``quiet``)."""
        self._bar.write(line)

    def close(self) -> None:
        self._bar.close()


def _logged_steps(job: Job) -> int:
    """Env steps a running job has logged: the last ``updates.csv`` row's timestep, per member."""
    return rundir.logged_timestep(job.run_dirs[0]) * len(job.specs)


def format_metric(value: float | None) -> str:
    """A headline metric of ``result.json`` as the command line prints it (``n/a`` when absent)."""
    return "n/a" if value is None else f"{value:.2f}"


# --- the grid ---------------------------------------------------------------------------------------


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
    pending, skipped = _pending(specs, out)  # every check, before Ray starts or anything is created
    summary = GridSummary(skipped=list(skipped))
    session = _local_slots(workers) if executor == "local" else _ray_session(workers, ray_address)
    with session as cpus:
        # a local worker is one process, whatever its threads; a Ray job asks for torch_threads CPUs
        threads = max((spec.torch_threads for spec in pending), default=1)
        slots = cpus if executor == "local" else max(cpus // threads, 1)
        jobs = _jobs(pending, out, slots)
        cores = _local_worker_cores(jobs, slots) if executor == "local" and pin_workers else None
        if on_start is not None:
            on_start(jobs)
        progress = GridProgress(jobs, len(skipped), quiet, on_progress)
        if jobs:
            progress.write(describe_plan(jobs, slots, cores))
        try:
            if executor == "local":
                _run_local(jobs, slots, list(gym_packages), progress, summary, cores)
            else:
                _run_ray(jobs, list(gym_packages), progress, summary)
        finally:
            progress.close()
    return summary


def describe_plan(jobs: Sequence[Job], workers: int, cores: Sequence[set[int]] | None = None) -> str:
    """One line: the runs to train, as how many jobs on how many workers, how each group was cut, and
    the cores each worker is kept on when they are pinned (``cores``, one set per worker)."""
    runs = sum(len(job.specs) for job in jobs)
    line = f"plan: {counted(runs, 'run')} to train as {counted(len(jobs), 'job')}, {workers} at a time"
    parts: dict[str, list[str]] = {}
    for job in jobs:
        if len(job.specs) > 1:
            parts.setdefault(f"{job.specs[0].env_id} ({job.specs[0].engine})", []).append(str(len(job.specs)))
    if parts:
        line += "; groups: " + ", ".join(f"{task} {' + '.join(sizes)}" for task, sizes in parts.items())
    if cores:
        line += "; workers pinned to cores " + " | ".join(",".join(map(str, sorted(own))) for own in cores)
    return line


@contextmanager
def _local_slots(workers: int | None) -> Iterator[int]:
    yield workers or multiprocessing.cpu_count()


@contextmanager
def _ray_session(workers: int | None, address: str | None) -> Iterator[int]:
    """Ray for the grid: a new local instance (``workers`` CPUs) or the cluster at ``address``, unless
    this process is connected already. Yields the cluster's CPUs; shuts down what it started."""
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        ray.init(  # "local": always a new instance, never one an earlier process left running
            address=address or "local",
            num_cpus=workers if address is None else None,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
        )
    try:
        yield int(ray.cluster_resources().get("CPU", 1))
    finally:
        if started_here:
            ray.shutdown()


def _run_local(
    jobs: Sequence[Job],
    workers: int,
    gym_packages: list[str],
    progress: GridProgress,
    summary: GridSummary,
    pinned: Sequence[set[int]] | None,
) -> None:
    # Workers come from a fork server that has imported the runner and the torch/SB3 engine once
    # (about 4 s per process otherwise): each job still gets a fresh process, forked from a parent
    # that never trained, ran XLA or started a thread pool. JAX is not preloaded: it must not be
    # imported before a fork (its runtime is multithreaded), so the jax engine imports in the worker.
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["clipdecay.runner", "clipdecay.engines.sb3"])
    waiting = start_order(jobs)
    running: dict[Any, tuple[Any, Job, set[int] | None]] = {}  # process sentinel -> (process, job, its cores)
    free_cores: list[set[int] | None] = list(pinned) if pinned else [None] * workers  # one entry per slot
    try:
        with _sigterm_as_interrupt():
            while waiting or running:
                while waiting and len(running) < workers:
                    job = _prepare_job(waiting.pop(0), progress, summary)
                    if job is None:
                        continue
                    cores = free_cores.pop(0)
                    process = context.Process(target=_local_worker, args=(job, gym_packages, cores), name=job.label)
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
            for run_dir in job.run_dirs:
                (summary.done if rundir.is_done(run_dir) else summary.interrupted).append(run_dir)
        summary.interrupted.extend(run_dir for job in waiting for run_dir in job.run_dirs)


def _prepare_job(job: Job, progress: GridProgress, summary: GridSummary) -> Job | None:
    """``job`` as it can start now: each run directory prepared (emptied) for its spec, except the runs
    found done, which another process on the same ``--out`` finished since the plan was made. Those
    are left untouched, counted as skipped and dropped from the job; None when no run is left.

    A job can wait long after the plan (a local grid starts each job when a worker is free), and
    training into a done run's directory would overwrite it.
    """
    specs, run_dirs = [], []
    for spec, run_dir in zip(job.specs, job.run_dirs, strict=True):
        if rundir.prepare(run_dir, spec.to_json()):
            progress.found_done(spec, run_dir, summary)
        else:
            specs.append(spec)
            run_dirs.append(run_dir)
    return Job(tuple(specs), tuple(run_dirs)) if specs else None


def _record_dead_worker(job: Job, exitcode: int | None) -> None:
    """A worker that ended without ``result.json`` for a run died: say so in that run's result."""
    for run_dir in job.run_dirs:
        if rundir.read_result(run_dir) is None:
            how = f"killed by signal {signal.Signals(-exitcode).name}" if exitcode and exitcode < 0 else None
            ended = how or f"exit code {exitcode}"
            rundir.write_failed(run_dir, f"WorkerDied: the worker process ended ({ended}) before the run finished")


def _stop_workers(processes: Sequence[Any], grace_seconds: float = 10.0) -> None:
    """Interrupt the workers (they leave their runs incomplete), then kill what is still alive."""
    for process in processes:
        if process.is_alive():
            process.terminate()  # SIGTERM -> KeyboardInterrupt in the worker
    deadline = time.time() + grace_seconds
    for process in processes:
        process.join(max(deadline - time.time(), 0))
        if process.is_alive():
            process.kill()
            process.join()


@contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Treat SIGTERM to the driver like Ctrl-C, so that ``kill`` stops the grid cleanly.

    Only the main thread can install a handler; a grid driven from another thread keeps the default.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_keyboard_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


# --- Ray --------------------------------------------------------------------------------------------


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


def _run_ray(jobs: Sequence[Job], gym_packages: list[str], progress: GridProgress, summary: GridSummary) -> None:
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    task = ray.remote(ray_job)
    # on the driver's node, which the grid cannot outlive anyway; it takes no CPU from the runs
    here = NodeAffinitySchedulingStrategy(ray.get_runtime_context().get_node_id(), soft=False)
    board = ray.remote(StepBoard).options(num_cpus=0, scheduling_strategy=here).remote()
    pending: dict[Any, tuple[int, Job]] = {}
    try:
        for index, planned in enumerate(start_order(jobs)):
            job = _prepare_job(planned, progress, summary)
            if job is None:
                continue
            cpus = max(spec.torch_threads for spec in job.specs)
            ref = task.options(num_cpus=cpus, max_retries=RAY_MAX_RETRIES, retry_exceptions=False).remote(
                job, gym_packages, StepReporter(board, index)
            )
            pending[ref] = (index, job)
        with _sigterm_as_interrupt():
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
        summary.interrupted.extend(run_dir for _, job in pending.values() for run_dir in job.run_dirs)
