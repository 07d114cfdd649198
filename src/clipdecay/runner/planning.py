"""The plan of a grid: which runs are pending, the jobs they make, how groups are cut, the start order.

Everything here is checked or decided before any training starts, and nothing is created but by
``prepare_job``, when a job is about to start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from clipdecay import rundir
from clipdecay.engines import get_check_spec, group_key
from clipdecay.runner.jobs import Job
from clipdecay.spec import RunSpec, counted


def plan(specs: Sequence[RunSpec], out: Path, workers: int = 1) -> tuple[list[Job], list[Path]]:
    """The jobs still to run and the run directories already done, checked before any work.

    Raises ``ValueError`` naming the run and the field when a spec's engine cannot run it, and
    ``rundir.RunDirMismatch`` listing every directory that holds another spec; nothing is created.

    :param specs: the grid.
    :param out: the output root; run ``k`` goes to ``specs[k].run_dir(out)``.
    :param workers: jobs the executor runs at once; groups are cut where they reach past a worker's
        share of the env steps (``part_sizes``). 1 keeps every group whole.
    """
    pending, skipped = pending_runs(specs, out)
    return make_jobs(pending, Path(out), workers), skipped


def pending_runs(specs: Sequence[RunSpec], out: Path) -> tuple[list[RunSpec], list[Path]]:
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


def make_jobs(specs: Sequence[RunSpec], out: Path, workers: int) -> list[Job]:
    """The jobs of pending ``specs``: single-spec jobs in the order of ``specs``, then each group's
    parts (``part_sizes`` over ``workers``), in order."""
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
"""No group is cut into parts of fewer specs: a group of one is a different program (XLA's kernels
for a batch of one round differently), so a spec cut off alone would not train as it does as a
group's member, while a member of a group of two or more trains the same in any such group.
Measured: docs/jax_engine.md (a group of one against groups of 2 to 30, parameters after 8 updates)
and ``benchmarks/measured/classic-grid-cut-epyc.md`` (whole grids, and what still differs there:
evaluation returns and logged loss means, in the last float32 digits)."""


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

    :param members: the number of specs of each group.
    :param slots: the workers the groups are laid over (1 or fewer: every group whole).
    :param steps: the env steps of one spec of each group.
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


def start_order(jobs: Sequence[Job]) -> list[Job]:
    """The order in which the workers take the jobs: most env steps first (``Job.timesteps``, all of a
    job's runs), ties in the grid's order. This is Graham's LPT rule (longest processing time first;
    1969, within 4/3 of the shortest possible grid): the longest job never starts last, to run alone
    on one worker at the end. The classic grid's jobs are CartPole's, Acrobot's and Pendulum's groups,
    3M, 30M and 60M env steps; in the grid's order Pendulum's would start only when CartPole's is done."""
    return sorted(jobs, key=lambda job: -job.timesteps)


def prepare_job(job: Job) -> tuple[Job | None, list[tuple[RunSpec, Path]]]:
    """``job`` as it can start now, and the runs dropped from it as done since the plan.

    Each run directory is prepared (emptied) for its spec, except the runs found done, which another
    process on the same output root finished since the plan was made: those are left untouched and
    dropped from the job (the job is None when no run is left). A job can wait long after the plan
    (a local grid starts each job when a worker is free), and training into a done run's directory
    would overwrite it.
    """
    specs, run_dirs, done = [], [], []
    for spec, run_dir in zip(job.specs, job.run_dirs, strict=True):
        if rundir.prepare(run_dir, spec.to_json()):
            done.append((spec, run_dir))
        else:
            specs.append(spec)
            run_dirs.append(run_dir)
    return (Job(tuple(specs), tuple(run_dirs)) if specs else None), done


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
