"""CPU pinning of local workers: the cores each one gets, when they are pinned, and that they are."""

import contextlib
import os
import threading
import time

import psutil
import pytest
from runner_grids import tiny_grid

from clipdecay import runner


@pytest.mark.parametrize(
    "workers, cores, pinned",
    [
        (2, [0, 1], [{0}, {1}]),
        (1, [0, 1], [{0, 1}]),
        (2, [3, 1, 2, 0], [{0, 1}, {2, 3}]),  # sorted, then dealt out in contiguous blocks
        (2, [0, 1, 2, 3, 4], [{0, 1}, {2, 3}]),  # the fifth core is left unused
        (3, [0, 1], None),  # fewer cores than workers: no pinning
    ],
)
def test_worker_cores_deals_the_cores_out_in_equal_disjoint_sets(workers, cores, pinned) -> None:
    assert runner.worker_cores(workers, cores) == pinned


@pytest.mark.parametrize(
    "job_runs, job_timesteps, workers, pinned",
    [
        ([1, 1], [15, 15], 2, True),  # 2 single runs, both workers busy to the end
        ([1, 1, 1], [5, 5, 5], 2, True),  # the last one runs alone for a third of the time
        ([15, 15], [15, 15], 2, False),  # a jax group cut in two: XLA programs take every core
        ([1, 1, 1], [3, 30, 60], 2, False),  # the longest job is 65% of the grid
        ([1], [10], 2, False),  # one job, two workers
        ([1], [10], 1, True),
    ],
)
def test_workers_are_pinned_only_for_single_runs_none_longer_than_its_share(
    job_runs, job_timesteps, workers, pinned
) -> None:
    assert runner.pins_workers(job_runs, job_timesteps, workers) is pinned


def watch_worker_affinities(stop: threading.Event, seen: dict[int, frozenset[int]]) -> None:
    """Every 20 ms, the cores each worker (a child of the fork server) may run on, by pid. The last
    sighting of a pid counts: just after its fork a worker still has the server's cores."""
    while not stop.is_set():
        for server in psutil.Process().children():
            if "forkserver" in " ".join(server.cmdline()):
                for worker in server.children():
                    with contextlib.suppress(psutil.Error):
                        seen[worker.pid] = frozenset(worker.cpu_affinity())
        time.sleep(0.02)


@pytest.mark.slow
@pytest.mark.parametrize("pin_workers", [True, False])
def test_each_local_worker_is_kept_on_its_own_cores(tmp_path, pin_workers, capsys) -> None:
    usable = sorted(os.sched_getaffinity(0))
    pinned = runner.worker_cores(2, usable)
    expected = {frozenset(cores) for cores in pinned} if pin_workers and pinned else {frozenset(usable)}
    stop, seen = threading.Event(), {}
    watcher = threading.Thread(target=watch_worker_affinities, args=(stop, seen))
    watcher.start()
    try:
        summary = runner.run_grid(tiny_grid(), tmp_path, workers=2, quiet=True, pin_workers=pin_workers)
    finally:
        stop.set()
        watcher.join()
    assert summary.exit_code == 0 and len(summary.done) == 4
    assert len(seen) >= 2, f"saw {len(seen)} of the grid's 4 worker processes"
    assert set(seen.values()) == expected
    # the plan line says so: "...; workers pinned to cores 0 | 1" on 2 cores
    said = "; workers pinned to cores " + " | ".join(",".join(map(str, sorted(cores))) for cores in pinned or [])
    assert (said in capsys.readouterr().out) is bool(pin_workers and pinned)
