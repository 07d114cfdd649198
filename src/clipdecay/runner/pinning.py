"""CPU pinning of local workers: which cores each worker is kept on, and when they are kept at all."""

from __future__ import annotations

from collections.abc import Collection, Sequence


def worker_cores(workers: int, cores: Collection[int]) -> list[set[int]] | None:
    """The cores each local worker is kept on: ``cores`` dealt out into ``workers`` disjoint sets of
    equal size (leftover cores unused), or None (no pinning) when there are fewer cores than workers.
    ``worker_cores(2, [0, 1]) == [{0}, {1}]``, ``worker_cores(2, [0, 1, 2, 3, 4]) == [{0, 1}, {2, 3}]``.

    :param workers: the local worker processes.
    :param cores: the cores this process may use (``os.sched_getaffinity(0)``).
    """
    per_worker = len(cores) // workers
    if per_worker == 0:
        return None
    ordered = sorted(cores)
    return [set(ordered[i * per_worker : (i + 1) * per_worker]) for i in range(workers)]


def pins_workers(job_runs: Sequence[int], job_timesteps: Sequence[int], workers: int) -> bool:
    """Whether local workers are kept on their own cores (``worker_cores``): only when every job is a
    single run and none has more env steps than a worker's share of the grid (all of them /
    ``workers``).

    A single run stepped from Python gains when pinned, as its torch or XLA threads then do not
    contend with the other worker's env steps; a jax group is one XLA program that may use every
    core its process sees, and gains nothing; a job longer than its share would be left alone at the
    end on its share of the cores. Measured: ``benchmarks/measured/grid-scaling-pinned-epyc.md`` and
    ``benchmarks/measured/grid-scaling-jax-cartpole-repeats-epyc.md``.
    ``pins_workers([1, 1, 1], [5, 5, 5], 2)`` is True; ``pins_workers([15, 15], [15, 15], 2)`` and
    ``pins_workers([1, 1, 1], [3, 30, 60], 2)`` are False.

    :param job_runs: the runs of each job.
    :param job_timesteps: the env steps of each job (all its runs).
    :param workers: the local worker processes.
    """
    single_runs = all(runs == 1 for runs in job_runs)
    return single_runs and max(job_timesteps, default=0) * workers <= sum(job_timesteps)
