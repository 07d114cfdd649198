"""The grid runner: local worker processes and Ray, resume, failure isolation, kills, node loss."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pandas as pd
import psutil
import pytest
import ray

import grid_envs
from clipdecay import rundir, runner
from clipdecay.cli import main
from clipdecay.spec import load_suite

TINY = {"total_timesteps": 2048, "eval_freq": 1024, "eval_episodes": 2}  # 8 updates of CartPole's 8 x 32


def tiny_grid(**overrides):
    """quick suite (the paper's CartPole): 2 schedules x 2 seeds, 2,048 env steps each."""
    return load_suite("quick").expand(schedules=["constant", "linear"], seeds=[0, 1], overrides={**TINY, **overrides})


def file_bytes(run_dir: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(run_dir.iterdir())}


def returns(run_dir: Path) -> list[float]:
    return rundir.read_monitor(run_dir)["r"].tolist()


@pytest.fixture(scope="module")
def local_grid(tmp_path_factory):
    """The tiny grid, once, on the local executor: the reference the other executors must match."""
    out = tmp_path_factory.mktemp("local")
    specs = tiny_grid()
    summary = runner.run_grid(specs, out, workers=2, quiet=True)
    return specs, out, summary


@pytest.mark.slow
def test_local_grid_runs_every_cell(local_grid) -> None:
    specs, out, summary = local_grid
    assert summary.exit_code == 0 and not summary.failed and not summary.skipped
    assert sorted(summary.done) == sorted(spec.run_dir(out) for spec in specs)
    for spec in specs:
        directory = spec.run_dir(out)
        result = rundir.read_result(directory)
        assert result["status"] == "done" and result["total_timesteps"] == 2048
        assert rundir.read_spec(directory) == spec.to_json()
        assert len(rundir.read_updates(directory)) == 8
        assert len(rundir.read_evaluations(directory)) == 2 * 2  # evaluations at 1,024 and 2,048 steps
    # seeds and schedules are really different runs
    assert len({tuple(returns(spec.run_dir(out))) for spec in specs}) == len(specs)


@pytest.mark.slow
def test_a_rerun_skips_done_runs_and_touches_nothing(local_grid) -> None:
    specs, out, _ = local_grid
    before = {spec.run_dir(out): file_bytes(spec.run_dir(out)) for spec in specs}
    summary = runner.run_grid(specs, out, quiet=True)
    assert summary.exit_code == 0 and not summary.done and len(summary.skipped) == len(specs)
    assert {spec.run_dir(out): file_bytes(spec.run_dir(out)) for spec in specs} == before


@pytest.mark.slow
def test_a_run_finished_by_another_process_after_the_plan_is_left_as_it_is(local_grid, tmp_path, capsys) -> None:
    """Two grids on one directory: the second planned a run that the first finishes before the second
    gets to it. Its files must survive, not be trained over (this lost a finished run once)."""
    specs, reference, _ = local_grid
    late = specs[-1]  # one job per sb3 spec; with 1 worker the last starts last

    def finish_it_elsewhere(jobs) -> None:
        assert late.run_dir(tmp_path) in [d for job in jobs for d in job.run_dirs]  # it was planned
        shutil.copytree(late.run_dir(reference), late.run_dir(tmp_path))

    summary = runner.run_grid(specs, tmp_path, workers=1, on_start=finish_it_elsewhere)
    assert summary.exit_code == 0 and summary.skipped == [late.run_dir(tmp_path)]
    assert sorted(summary.done) == sorted(spec.run_dir(tmp_path) for spec in specs[:-1])
    assert file_bytes(late.run_dir(tmp_path)) == file_bytes(late.run_dir(reference))
    assert "done since the plan" in capsys.readouterr().out


def test_grid_runs_match_single_train_runs(local_grid, tmp_path) -> None:
    """A run in a grid worker is the same run as ``clipdecay train`` of its spec (same seed, same numbers)."""
    specs, out, _ = local_grid
    spec = specs[-1]
    assert main(["train", "--suite", "quick", "--env", spec.env_id, "--schedule", spec.schedule, "--seed",
                 str(spec.seed), "--out", str(tmp_path), "--quiet",
                 *[arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]]) == 0  # fmt: skip
    assert returns(spec.run_dir(tmp_path)) == returns(spec.run_dir(out))


@pytest.mark.slow
def test_a_failing_run_is_isolated_and_reported(tmp_path, capsys) -> None:
    suite = load_suite("quick")
    task = {**TINY, "n_envs": 8, "n_steps": 32, "batch_size": 256}
    specs = [
        suite.spec(grid_envs.EXPLODING, "constant", 0, task),
        suite.spec(grid_envs.NAN_REWARD, "constant", 0, task),
        *tiny_grid()[:2],
    ]
    summary = runner.run_grid(specs, tmp_path, workers=2, gym_packages=["grid_envs"], quiet=True)
    assert summary.exit_code == 1
    assert set(summary.failed) == {specs[0].run_dir(tmp_path), specs[1].run_dir(tmp_path)}
    assert "the simulator blew up" in summary.failed[specs[0].run_dir(tmp_path)]
    assert rundir.read_result(specs[0].run_dir(tmp_path))["error"].count("Traceback") == 1
    assert sorted(summary.done) == sorted(spec.run_dir(tmp_path) for spec in specs[2:])
    described = summary.describe()
    assert "2 done, 2 failed" in described and grid_envs.EXPLODING in described
    assert "FAILED" in capsys.readouterr().out  # the per-run line


def _workers_of(driver: psutil.Process) -> list[psutil.Process]:
    """The grid's worker processes: children of the driver's multiprocessing fork server.

    A process may end while it is looked at; one that is gone is simply not a worker any more."""
    workers = []
    for child in driver.children():
        with contextlib.suppress(psutil.NoSuchProcess):
            if "forkserver" in " ".join(child.cmdline()):
                workers.extend(child.children())
    return workers


def _signal_all(processes: list[psutil.Process], signum: int) -> None:
    """Send ``signum`` to each process; one that has already ended counts as signalled."""
    for process in processes:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.send_signal(signum)


def _freeze_tree(root: psutil.Process) -> list[psutil.Process]:
    """SIGSTOP ``root`` and every descendant, so nothing in the tree can finish, fork or write.

    The root stops first (no new workers are asked for), then its descendants, twice over to catch a
    fork that was under way. Returns the frozen processes."""
    frozen: list[psutil.Process] = []
    for _ in range(2):
        with contextlib.suppress(psutil.NoSuchProcess):
            tree = [root, *root.children(recursive=True)]
            _signal_all([p for p in tree if p not in frozen], signal.SIGSTOP)
            frozen.extend(p for p in tree if p not in frozen)
    return frozen


def _wait_for(condition, timeout: float = 120.0, what: str = "condition") -> None:
    deadline = time.time() + timeout
    while not condition():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def _cli_run(out: Path, *extra: str) -> subprocess.Popen:
    args = ["run", "quick", "--schedules", "constant", "linear", "--seed-list", "0", "1", "--out", str(out), "--quiet"]
    args += [arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]
    # SIGINT back to Python's handler, as in a terminal's foreground job: a command that a
    # non-interactive shell starts in the background (`make test &`, `nohup ... &`, some CI
    # runners) inherits SIGINT ignored, and Python keeps an ignored SIGINT ignored, so the driver
    # would not see the test's Ctrl-C at all (the cause of the Ctrl-C test's failures on two CI runs)
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from clipdecay.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    return subprocess.Popen([sys.executable, "-c", code, *args, *extra], stdout=subprocess.PIPE, text=True)


def _done_dirs(out: Path) -> list[Path]:
    return [path.parent for path in out.rglob(rundir.RESULT_FILE) if rundir.is_done(path.parent)]


@pytest.mark.slow
def test_kill_9_of_a_worker_then_rerun_completes_each_run_exactly_once(tmp_path, local_grid) -> None:
    specs, reference_out, _ = local_grid
    grid = _cli_run(tmp_path, "--workers", "1")
    driver = psutil.Process(grid.pid)
    _wait_for(lambda: len(_done_dirs(tmp_path)) == 1, what="the first run to finish")
    finished_before = {path: file_bytes(path) for path in _done_dirs(tmp_path)}
    # kill the worker of a run that is training, the hard way. A tiny run can finish between being
    # seen and being killed, so the grid is frozen first and the kill goes ahead only for a worker
    # whose run is still without result.json; otherwise the next run is the target.
    victim_run = None
    while victim_run is None:
        training = lambda: [  # noqa: E731
            spec.run_dir(tmp_path)
            for spec in specs
            if (spec.run_dir(tmp_path) / rundir.UPDATES_FILE).exists() and not rundir.is_done(spec.run_dir(tmp_path))
        ]
        _wait_for(lambda: training() or grid.poll() is not None, what="a run to train")
        assert grid.poll() is None, "the grid ended before a worker could be killed"
        frozen = _freeze_tree(driver)
        workers, runs = _workers_of(driver), training()
        if len(workers) == 1 and len(runs) == 1 and rundir.read_result(runs[0]) is None:
            victim_run = runs[0]
            workers[0].send_signal(signal.SIGKILL)
        _signal_all(frozen, signal.SIGCONT)
    output, _ = grid.communicate(timeout=300)
    assert grid.returncode == 1, output  # the grid went on, and says a run failed
    killed = [spec.run_dir(tmp_path) for spec in specs if not rundir.is_done(spec.run_dir(tmp_path))]
    assert killed == [victim_run] and "killed by signal SIGKILL" in rundir.read_result(victim_run)["error"]
    assert "3 done, 1 failed" in output

    rerun = _cli_run(tmp_path)
    output, _ = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, output
    assert "1 done, 0 failed, 3 skipped" in output
    for path, content in finished_before.items():
        assert file_bytes(path) == content  # byte for byte: a finished run is never touched again
    for spec in specs:  # every run complete, once: the same numbers as the uninterrupted grid
        assert rundir.is_done(spec.run_dir(tmp_path))
        assert returns(spec.run_dir(tmp_path)) == returns(spec.run_dir(reference_out))


@pytest.mark.slow
def test_kill_9_of_the_whole_grid_then_rerun_redoes_only_incomplete_runs(tmp_path, local_grid) -> None:
    specs, reference_out, _ = local_grid
    grid = _cli_run(tmp_path, "--workers", "2")
    driver = psutil.Process(grid.pid)
    _wait_for(lambda: len(_done_dirs(tmp_path)) >= 1, what="a run to finish")
    frozen = _freeze_tree(driver)  # nothing finishes between looking at the runs and the kill
    finished_before = {path: file_bytes(path) for path in _done_dirs(tmp_path)}
    _signal_all(frozen, signal.SIGKILL)  # as an out-of-memory killer or a lost machine would: no clean-up
    grid.wait(timeout=60)
    incomplete = [spec.run_dir(tmp_path) for spec in specs if not rundir.is_done(spec.run_dir(tmp_path))]
    assert incomplete, "the kill came too late to interrupt anything"

    summary = runner.run_grid(specs, tmp_path, quiet=True)
    assert summary.exit_code == 0 and sorted(summary.done) == sorted(incomplete)
    for path, content in finished_before.items():
        assert file_bytes(path) == content
    for spec in specs:
        assert returns(spec.run_dir(tmp_path)) == returns(spec.run_dir(reference_out))


@pytest.mark.slow
def test_ctrl_c_leaves_interrupted_runs_incomplete(tmp_path) -> None:
    # 200,000 steps a run (minutes): no run can finish between the signal and the driver's exit, so
    # an exit within the timeout is the interrupt's doing (the driver gives its workers 10 s)
    grid = _cli_run(tmp_path, "--workers", "2", "--set", "total_timesteps=200000")
    _wait_for(lambda: any(tmp_path.rglob(rundir.UPDATES_FILE)), what="training to start")
    grid.send_signal(signal.SIGINT)  # the driver stops its workers, as Ctrl-C in a terminal does
    output, _ = grid.communicate(timeout=120)
    assert grid.returncode == 130, output
    assert "interrupted (rerun to finish them)" in output
    results = [rundir.read_result(path.parent) for path in tmp_path.rglob(rundir.SPEC_FILE)]
    assert all(result is None or result["status"] == "done" for result in results)  # nothing marked failed


def test_bad_input_fails_before_any_work(tmp_path, capsys) -> None:
    assert main(["run", "quick", "--envs", "Nope-v9", "--out", str(tmp_path)]) == 2
    assert "unknown env(s) ['Nope-v9']" in capsys.readouterr().err
    assert main(["run", "quick", "--workers", "0", "--out", str(tmp_path)]) == 2
    assert "--workers" in capsys.readouterr().err
    assert main(["run", "quick", "--ray-address", "auto", "--out", str(tmp_path)]) == 2
    assert "--executor ray" in capsys.readouterr().err
    assert main(["run", "quick", "--set", "n_steps=-1", "--out", str(tmp_path)]) == 2
    assert "n_steps" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_a_different_spec_in_the_way_is_an_error_naming_the_field(local_grid, capsys) -> None:
    _, out, _ = local_grid
    args = ["run", "quick", "--schedules", "constant", "--seed-list", "0", "--out", str(out), "--set", "n_epochs=3"]
    args += [arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]
    assert main(args) == 2
    assert "n_epochs: 20 -> 3" in capsys.readouterr().err


# --- Ray -------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_ray_executor_on_a_local_ray_instance_matches_the_local_executor(tmp_path, local_grid) -> None:
    specs, reference_out, _ = local_grid
    summary = runner.run_grid(specs, tmp_path, executor="ray", workers=2, quiet=True)
    assert summary.exit_code == 0 and len(summary.done) == len(specs)
    assert not ray.is_initialized()  # the instance the runner started is shut down again
    for spec in specs:
        directory = spec.run_dir(tmp_path)
        assert sorted(path.name for path in directory.iterdir()) == sorted(
            path.name for path in spec.run_dir(reference_out).iterdir()
        )
        assert returns(directory) == returns(spec.run_dir(reference_out))


@pytest.mark.slow
def test_a_ray_grid_shows_the_steps_of_runs_while_they_train(tmp_path) -> None:
    """A Ray task reports its env steps to the driver's StepBoard as it trains, so the grid's progress
    moves before the run returns: a count between 0 and the budget can only have come from there."""
    spec = load_suite("quick").spec("CartPole-v1", "constant", 0, {"total_timesteps": 20480, "eval_freq": 0})
    seen: list[int] = []
    summary = runner.run_grid([spec], tmp_path, executor="ray", workers=1, quiet=True, on_progress=seen.append)
    assert summary.exit_code == 0 and seen[-1] == spec.total_timesteps
    during = seen[:-1]
    assert during, "no step count reached the driver before the run returned"
    assert all(0 < steps < spec.total_timesteps and steps % 256 == 0 for steps in during)  # whole updates
    assert during == sorted(during)


@pytest.mark.slow
def test_ray_two_node_cluster_survives_losing_a_worker_node(tmp_path, local_grid) -> None:
    from ray.cluster_utils import Cluster
    from ray.util.state import list_tasks

    specs, reference_out, _ = local_grid
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    worker_node = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    outcome: dict = {}
    try:
        ray.init(address=cluster.address)
        thread = threading.Thread(
            target=lambda: outcome.update(summary=runner.run_grid(specs, tmp_path, executor="ray", quiet=True))
        )
        thread.start()

        def running_on_worker_node() -> bool:
            tasks = list_tasks(filters=[("state", "=", "RUNNING")])
            return any(task.node_id == worker_node.node_id for task in tasks)

        _wait_for(running_on_worker_node, what="a run on the worker node")
        cluster.remove_node(worker_node)  # its raylet and workers die mid-run
        thread.join(timeout=600)
        assert not thread.is_alive()
    finally:
        ray.shutdown()
        cluster.shutdown()
    summary = outcome["summary"]
    assert summary.exit_code == 0 and len(summary.done) == len(specs)
    for spec in specs:  # the run that lost its node was retried on the head and is the same run
        assert returns(spec.run_dir(tmp_path)) == returns(spec.run_dir(reference_out))


# --- jobs: groups, their parts, host-stepped specs ---------------------------------------------------


@pytest.mark.parametrize(
    ("members", "slots", "parts"),
    [
        ([30], 1, [[30]]),
        ([30], 2, [[15, 15]]),
        ([30], 3, [[10, 10, 10]]),
        ([7], 2, [[4, 3]]),  # balanced: sizes differ by at most one, the larger first
        ([7], 3, [[3, 2, 2]]),
        ([3], 2, [[3]]),  # never parts of one spec (runner.MIN_PART)
        ([5], 8, [[3, 2]]),
        ([2, 6], 4, [[2], [2, 2, 2]]),
        ([30, 30], 2, [[30], [30]]),  # as many groups as workers: nothing is cut
        ([30, 30], 3, [[20, 10], [20, 10]]),  # a share is 20 specs: each group is cut once
        ([30, 30, 30], 2, [[30], [15, 15], [30]]),  # 3 groups on 2 workers: the middle one is cut
        ([30, 10], 3, [[14, 13, 3], [10]]),  # shares of 13.3 specs, cut at the nearest whole spec
        ([30, 10], 4, [[10, 10, 10], [10]]),
        ([1, 5], 3, [[1], [3, 2]]),  # a group of one cannot be cut, the other is
        ([4], 0, [[4]]),  # the single-spec jobs took every worker
        ([], 2, []),
    ],
)
def test_groups_are_cut_where_they_reach_past_a_workers_share(members, slots, parts) -> None:
    assert runner.part_sizes(members, slots) == parts


@pytest.mark.parametrize("slots", [1, 2, 3, 5, 8])
def test_every_spec_is_in_one_part_and_there_are_at_most_one_cut_per_worker_boundary(slots) -> None:
    cases = [([30, 30, 30], [100_000, 1_000_000, 2_000_000]), ([7, 3, 12, 2, 1], [5, 1, 2, 40, 3]), ([2] * 9, [1] * 9)]
    for members, steps in cases:
        parts = runner.part_sizes(members, slots, steps)
        assert [sum(sizes) for sizes in parts] == members
        whole_or_cuttable = [sizes for sizes, n in zip(parts, members, strict=True) if n >= runner.MIN_PART]
        assert all(size >= runner.MIN_PART for sizes in whole_or_cuttable for size in sizes)
        assert sum(len(sizes) - 1 for sizes in parts) <= slots - 1


def test_shares_are_of_env_steps_not_specs() -> None:
    # 11M env steps on 3 workers: shares of 3.67M, so the 1M-step group is cut at 4 and 7 specs
    assert runner.part_sizes([10, 10], 3, steps=[100_000, 1_000_000]) == [[10], [4, 3, 3]]
    assert runner.part_sizes([10, 4], 3, steps=[100_000, 1_000_000]) == [[10], [2, 2]]
    # the classic grid on 2 workers: CartPole's, Acrobot's and Pendulum's groups of 30 (3M, 30M, 60M
    # env steps); Pendulum's fills the first share (46.5M) with 23 specs, the rest share the second
    assert runner.part_sizes([30, 30, 30], 2, steps=[100_000, 1_000_000, 2_000_000]) == [[30], [30], [23, 7]]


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


def test_jobs_start_with_the_most_env_steps_ties_in_the_grid_order(tmp_path) -> None:
    suite = load_suite("quick")
    short, long, short_too = (suite.spec("CartPole-v1", "constant", seed, {**TINY, "total_timesteps": steps})
                              for seed, steps in ((0, 2048), (1, 4096), (2, 2048)))
    group = (suite.spec("CartPole-v1", "linear", 0, TINY), suite.spec("CartPole-v1", "linear", 1, TINY))
    jobs = [runner.Job((spec,), (spec.run_dir(tmp_path),)) for spec in (short, long, short_too)]
    jobs.append(runner.Job(group, tuple(spec.run_dir(tmp_path) for spec in group)))  # 2 x 2048 steps
    assert [job.timesteps for job in runner.start_order(jobs)] == [4096, 4096, 2048, 2048]
    assert runner.start_order(jobs) == [jobs[1], jobs[3], jobs[0], jobs[2]]


@pytest.mark.slow
def test_one_worker_trains_the_longest_job_first(tmp_path) -> None:
    suite = load_suite("quick")
    specs = [suite.spec("CartPole-v1", "constant", seed, {**TINY, "total_timesteps": steps})
             for seed, steps in ((0, 2048), (1, 4096))]
    summary = runner.run_grid(specs, tmp_path, workers=1, quiet=True)
    assert summary.exit_code == 0 and len(summary.done) == 2
    finished = [(spec.run_dir(tmp_path) / "result.json").stat().st_mtime_ns for spec in specs]
    assert finished[1] < finished[0], "seed 1 (4,096 steps) should have been trained before seed 0 (2,048)"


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


def test_the_classic_grid_on_two_workers_cuts_pendulums_group_at_the_first_share(tmp_path) -> None:
    """The paper arm's 90 classic runs: Pendulum-v0's group (60M of the 93M env steps) would keep one
    worker busy while the other ran Acrobot's and CartPole's (33M) and then idled; cut at the first
    worker's share (46.5M), each worker gets 46-47M."""
    specs = load_suite("paper").expand(envs=["CartPole-v1", "Acrobot-v1", "Pendulum-v0"], seeds=range(10), engine="jax")
    jobs, _ = runner.plan(specs, tmp_path, workers=2)
    line = runner.describe_plan(jobs, 2)
    assert line.endswith("groups: CartPole-v1 (jax) 30, Acrobot-v1 (jax) 30, Pendulum-v0 (jax) 23 + 7"), line
    assert [job.timesteps for job in runner.start_order(jobs)] == [46_000_000, 30_000_000, 14_000_000, 3_000_000]
    assert not any(path.exists() for job in jobs for path in job.run_dirs)  # planning trains nothing


def test_a_one_task_jax_grid_is_planned_as_one_contiguous_part_per_worker(tmp_path) -> None:
    specs = load_suite("quick").expand(schedules=["constant", "linear"], seeds=[0, 1, 2], overrides=TINY, engine="jax")
    for workers, sizes in ((1, [6]), (2, [3, 3]), (3, [2, 2, 2]), (9, [2, 2, 2])):
        jobs, skipped = runner.plan(specs, tmp_path, workers=workers)
        assert not skipped and [len(job.specs) for job in jobs] == sizes
        assert [spec for job in jobs for spec in job.specs] == specs  # contiguous, in the grid's order
        assert [job.run_dirs for job in jobs] == [tuple(spec.run_dir(tmp_path) for spec in job.specs) for job in jobs]
    assert not any(tmp_path.iterdir())


@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")  # v0: a discrete env that is not JAX
def test_host_stepped_jax_specs_are_one_job_each(tmp_path) -> None:
    """A group on a host-stepped env would train its members one after another: each is a job, so
    that the workers run them side by side; the grid's JAX-env specs are still one group."""
    suite = load_suite("quick")
    schedules = ["constant", "linear"]
    host = [suite.spec("CartPole-v0", schedule, seed, TINY, engine="jax") for schedule in schedules for seed in (0, 1)]
    compiled = suite.expand(schedules=schedules, seeds=[0, 1], overrides=TINY, engine="jax")
    jobs, _ = runner.plan([*compiled, *host], tmp_path, workers=2)
    assert [job.specs for job in jobs] == [(spec,) for spec in host] + [tuple(compiled)]
    line = runner.describe_plan(jobs, 2)
    assert line == "plan: 8 runs to train as 5 jobs, 2 at a time; groups: CartPole-v1 (jax) 4"
    pinned = runner.describe_plan(jobs, 2, [{0, 1}, {3, 2}])
    assert pinned == line + "; workers pinned to cores 0,1 | 2,3"


def same_run(a: Path, b: Path) -> None:
    """Two run directories of the same spec hold the same run: every number but times and speeds."""
    for read, timed in ((rundir.read_monitor, "t"), (rundir.read_updates, "fps")):
        pd.testing.assert_frame_equal(read(a).drop(columns=timed), read(b).drop(columns=timed))
    pd.testing.assert_frame_equal(rundir.read_evaluations(a), rundir.read_evaluations(b))
    untimed = [{k: v for k, v in rundir.read_result(d).items() if k != "wall_seconds"} for d in (a, b)]
    assert untimed[0] == untimed[1] and rundir.read_spec(a) == rundir.read_spec(b)


def jax_grid():
    """One task of the quick suite on the jax engine: 3 schedules x 2 seeds, one group of 6."""
    return load_suite("quick").expand(seeds=[0, 1], overrides=TINY, engine="jax")


@pytest.fixture(scope="module")
def jax_one_worker(tmp_path_factory):
    """The jax grid on one worker: one job, one program of its 6 members (the reference)."""
    out, specs, jobs = tmp_path_factory.mktemp("jax1"), jax_grid(), []
    summary = runner.run_grid(specs, out, workers=1, quiet=True, on_start=jobs.extend)
    assert summary.exit_code == 0 and sorted(summary.done) == sorted(spec.run_dir(out) for spec in specs)
    assert [job.specs for job in jobs] == [tuple(specs)]
    return out


@pytest.mark.slow
def test_a_one_task_jax_grid_split_over_two_workers_gives_the_runs_of_one_group(tmp_path, jax_one_worker, capsys):
    specs = jax_grid()
    args = ["run", "quick", "--engine", "jax", "--seed-list", "0", "1", "--workers", "2", "--out", str(tmp_path)]
    assert main([*args, "--quiet", *[arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]]) == 0
    output = capsys.readouterr().out
    assert "plan: 6 runs to train as 2 jobs, 2 at a time; groups: CartPole-v1 (jax) 3 + 3" in output
    assert "grid: 6 runs: 6 done, 0 failed, 0 skipped" in output
    for spec in specs:
        directory = spec.run_dir(tmp_path)
        assert rundir.read_spec(directory) == spec.to_json() and "/jax/" in str(directory)
        assert len(rundir.read_updates(directory)) == 8 and len(rundir.read_evaluations(directory)) == 2 * 2
        same_run(directory, spec.run_dir(jax_one_worker))
    assert len({tuple(returns(spec.run_dir(tmp_path))) for spec in specs}) == len(specs)

    # resume: the groups are formed from the pending runs, 4 of them here: 2 + 2
    for spec in specs[2:]:
        (spec.run_dir(tmp_path) / rundir.RESULT_FILE).unlink()
    jobs: list = []
    summary = runner.run_grid(specs, tmp_path, workers=2, quiet=True, on_start=jobs.extend)
    assert summary.exit_code == 0 and summary.skipped == [spec.run_dir(tmp_path) for spec in specs[:2]]
    assert [job.specs for job in jobs] == [tuple(specs[2:4]), tuple(specs[4:])]
    for spec in specs:
        same_run(spec.run_dir(tmp_path), spec.run_dir(jax_one_worker))


@pytest.mark.slow
def test_a_jax_grid_on_ray_is_split_over_its_cpus(tmp_path, jax_one_worker) -> None:
    specs, jobs, seen = jax_grid(), [], []
    summary = runner.run_grid(
        specs, tmp_path, executor="ray", workers=2, quiet=True, on_start=jobs.extend, on_progress=seen.append
    )
    assert summary.exit_code == 0 and len(summary.done) == len(specs)
    assert [job.specs for job in jobs] == [tuple(specs[:3]), tuple(specs[3:])]  # 2 CPUs, 1 each
    assert seen[-1] == sum(spec.total_timesteps for spec in specs)
    for spec in specs:
        same_run(spec.run_dir(tmp_path), spec.run_dir(jax_one_worker))


def monitor_start(run_dir: Path) -> float:
    """When a run's env was made: ``t_start`` in the first line of its ``monitor.csv`` (SB3's header)."""
    with open(run_dir / rundir.MONITOR_FILE) as monitor:
        return json.loads(monitor.readline().lstrip("#"))["t_start"]


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")
def test_host_stepped_jax_runs_train_side_by_side(tmp_path) -> None:
    suite = load_suite("quick")
    task = {**TINY, "n_envs": 8, "n_steps": 32, "batch_size": 256}  # the suite's defaults for an id it lacks
    specs = [suite.spec("CartPole-v0", "constant", seed, task, engine="jax") for seed in (0, 1)]
    jobs: list = []
    summary = runner.run_grid(specs, tmp_path, workers=2, quiet=True, on_start=jobs.extend)
    assert summary.exit_code == 0 and sorted(summary.done) == sorted(spec.run_dir(tmp_path) for spec in specs)
    assert [job.specs for job in jobs] == [(spec,) for spec in specs]
    a, b = (spec.run_dir(tmp_path) for spec in specs)
    ended = {d: (d / rundir.RESULT_FILE).stat().st_mtime for d in (a, b)}
    # each env was made before the other run ended: in a group, b's env would be made after a's end
    assert monitor_start(a) < ended[b] and monitor_start(b) < ended[a]
    for spec in specs:
        assert len(rundir.read_updates(spec.run_dir(tmp_path))) == 8


@pytest.mark.slow
def test_the_fork_server_holds_torch_but_no_jax_and_no_threads(local_grid) -> None:
    """Workers are forked from the fork server: it must be a single-threaded process without JAX.

    Forking a process with other threads copies their locks but not the threads (a child can wedge
    on a lock that no one will release), and JAX's runtime starts thread pools. The server preloads
    torch and SB3 only, and has forked the local grid's workers by now."""
    (server,) = [
        child for child in psutil.Process().children() if "forkserver" in " ".join(child.cmdline())
    ]
    mapped = [region.path for region in server.memory_maps()]
    assert any("libtorch" in path for path in mapped)  # the preload happened: this is the right process
    assert not any("jaxlib" in path or "xla_extension" in path for path in mapped), "JAX is loaded in the fork server"
    assert server.num_threads() == 1
