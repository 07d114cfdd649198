"""The local executor: every run of a grid, resume, failure isolation, kills, jax groups, the fork server."""

import contextlib
import json
import shutil
import signal
from pathlib import Path

import psutil
import pytest
from runner_grids import (
    TINY,
    cli_run,
    done_dirs,
    file_bytes,
    jax_grid,
    returns,
    same_run,
    tiny_args,
    tiny_grid,
    wait_for,
)

import grid_envs
from clipdecay import rundir, runner
from clipdecay.cli import main
from clipdecay.spec import load_suite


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
    gets to it. Its files must survive, not be trained over."""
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


@pytest.mark.slow
def test_grid_runs_match_single_train_runs(local_grid, tmp_path) -> None:
    """A run in a grid worker is the same run as ``clipdecay train`` of its spec (same seed, same numbers)."""
    specs, out, _ = local_grid
    spec = specs[-1]
    assert main(["train", "--suite", "quick", "--env", spec.env_id, "--schedule", spec.schedule, "--seed",
                 str(spec.seed), "--out", str(tmp_path), "--quiet", *tiny_args()]) == 0  # fmt: skip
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


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
def test_kill_9_of_a_worker_then_rerun_completes_each_run_exactly_once(tmp_path, local_grid) -> None:
    specs, reference_out, _ = local_grid
    grid = cli_run(tmp_path, "--workers", "1")
    driver = psutil.Process(grid.pid)
    wait_for(lambda: len(done_dirs(tmp_path)) == 1, what="the first run to finish")
    finished_before = {path: file_bytes(path) for path in done_dirs(tmp_path)}

    # kill the worker of a run that is training, the hard way. A tiny run can finish between being
    # seen and being killed, so the grid is frozen first and the kill goes ahead only for a worker
    # whose run is still without result.json; otherwise the next run is the target.
    def training() -> list[Path]:
        return [
            spec.run_dir(tmp_path)
            for spec in specs
            if (spec.run_dir(tmp_path) / rundir.UPDATES_FILE).exists() and not rundir.is_done(spec.run_dir(tmp_path))
        ]

    victim_run = None
    while victim_run is None:
        wait_for(lambda: training() or grid.poll() is not None, what="a run to train")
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

    rerun = cli_run(tmp_path)
    output, _ = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, output
    assert "1 done, 0 failed, 3 skipped" in output
    for path, content in finished_before.items():
        assert file_bytes(path) == content  # byte for byte: a finished run is never touched again
    for spec in specs:  # every run complete, once: the same numbers as the uninterrupted grid
        assert rundir.is_done(spec.run_dir(tmp_path))
        assert returns(spec.run_dir(tmp_path)) == returns(spec.run_dir(reference_out))


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
def test_kill_9_of_the_whole_grid_then_rerun_redoes_only_incomplete_runs(tmp_path, local_grid) -> None:
    specs, reference_out, _ = local_grid
    grid = cli_run(tmp_path, "--workers", "2")
    driver = psutil.Process(grid.pid)
    wait_for(lambda: len(done_dirs(tmp_path)) >= 1, what="a run to finish")
    frozen = _freeze_tree(driver)  # nothing finishes between looking at the runs and the kill
    finished_before = {path: file_bytes(path) for path in done_dirs(tmp_path)}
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
def test_one_worker_trains_the_longest_job_first(tmp_path) -> None:
    suite = load_suite("quick")
    specs = [
        suite.spec("CartPole-v1", "constant", seed, {**TINY, "total_timesteps": steps})
        for seed, steps in ((0, 2048), (1, 4096))
    ]
    summary = runner.run_grid(specs, tmp_path, workers=1, quiet=True)
    assert summary.exit_code == 0 and len(summary.done) == 2
    finished = [(spec.run_dir(tmp_path) / "result.json").stat().st_mtime_ns for spec in specs]
    assert finished[1] < finished[0], "seed 1 (4,096 steps) should have been trained before seed 0 (2,048)"


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
def test_a_one_task_jax_grid_split_over_two_workers_gives_the_runs_of_one_group(tmp_path, jax_one_worker, capsys):
    specs = jax_grid()
    args = ["run", "quick", "--engine", "jax", "--seed-list", "0", "1", "--workers", "2", "--out", str(tmp_path)]
    assert main([*args, "--quiet", *tiny_args()]) == 0
    output = capsys.readouterr().out
    assert "plan: 6 runs to train as 2 jobs, 2 at a time; groups: CartPole-v1 (jax) 3 + 3" in output
    assert "grid: 6 runs: 6 done, 0 failed, 0 skipped" in output
    for spec in specs:
        directory = spec.run_dir(tmp_path)
        assert rundir.read_spec(directory) == spec.to_json() and "/jax/" in str(directory)
        assert len(rundir.read_updates(directory)) == 8 and len(rundir.read_evaluations(directory)) == 2 * 2
        same_run(directory, spec.run_dir(jax_one_worker))
    assert len({tuple(returns(spec.run_dir(tmp_path))) for spec in specs}) == len(specs)

    # resume: the groups are formed from the pending runs, 4 of them here: 2 + 2 (planned only; that
    # groups of other sizes train the same runs is test_jax_driver's)
    resumed = tmp_path / "resumed"
    for spec in specs[:2]:
        shutil.copytree(spec.run_dir(tmp_path), spec.run_dir(resumed))
    jobs, skipped = runner.plan(specs, resumed, workers=2)
    assert skipped == [spec.run_dir(resumed) for spec in specs[:2]]
    assert [job.specs for job in jobs] == [tuple(specs[2:4]), tuple(specs[4:])]


def monitor_start(run_dir: Path) -> float:
    """When a run's env was made: ``t_start`` in the first line of its ``monitor.csv`` (SB3's header)."""
    with open(run_dir / rundir.MONITOR_FILE) as monitor:
        return json.loads(monitor.readline().lstrip("#"))["t_start"]


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")
def test_a_host_stepped_group_is_split_over_the_workers(tmp_path) -> None:
    suite = load_suite("quick")
    task = {**TINY, "n_envs": 8, "n_steps": 32, "batch_size": 256}  # the suite's defaults for an id it lacks
    specs = [suite.spec("CartPole-v0", "constant", seed, task, engine="jax") for seed in (0, 1, 2, 3)]
    jobs: list = []
    summary = runner.run_grid(specs, tmp_path, workers=2, quiet=True, on_start=jobs.extend)
    assert summary.exit_code == 0 and sorted(summary.done) == sorted(spec.run_dir(tmp_path) for spec in specs)
    assert sorted((job.specs for job in jobs), key=lambda s: s[0].seed) == [tuple(specs[:2]), tuple(specs[2:])]
    a, b = specs[0].run_dir(tmp_path), specs[2].run_dir(tmp_path)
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
    (server,) = [child for child in psutil.Process().children() if "forkserver" in " ".join(child.cmdline())]
    mapped = [region.path for region in server.memory_maps()]
    assert any("libtorch" in path for path in mapped)  # the preload happened: this is the right process
    assert not any("jaxlib" in path or "xla_extension" in path for path in mapped), "JAX is loaded in the fork server"
    assert server.num_threads() == 1
