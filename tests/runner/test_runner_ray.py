"""The Ray executor: a local Ray instance, progress reported from the tasks, node loss, jax groups."""

import contextlib
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest
import ray
from runner_grids import jax_grid, returns, same_run, tiny_grid, wait_for

from clipdecay import runner
from clipdecay.spec import load_suite

# one Ray instance at a time: under pytest-xdist these tests share one worker (make test: --dist loadgroup)
pytestmark = pytest.mark.xdist_group("many-processes")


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


@pytest.fixture(scope="class")
def two_cpu_ray():
    """One local Ray instance of 2 CPUs for the tests of a class: the runner uses an instance that is
    already up and leaves it running (starting and stopping its own is the first test's)."""
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    yield
    ray.shutdown()


@pytest.mark.usefixtures("two_cpu_ray")
class TestOnARunningRayInstance:
    @pytest.mark.slow
    def test_a_ray_grid_shows_the_steps_of_runs_while_they_train(self, tmp_path) -> None:
        """A Ray task reports its env steps to the driver's StepBoard as it trains, so the grid's progress
        moves before the run returns: a count between 0 and the budget can only have come from there."""
        spec = load_suite("quick").spec("CartPole-v1", "constant", 0, {"total_timesteps": 8192, "eval_freq": 0})
        seen: list[int] = []
        summary = runner.run_grid([spec], tmp_path, executor="ray", workers=1, quiet=True, on_progress=seen.append)
        assert summary.exit_code == 0 and seen[-1] == spec.total_timesteps
        during = seen[:-1]
        assert during, "no step count reached the driver before the run returned"
        assert all(0 < steps < spec.total_timesteps and steps % 256 == 0 for steps in during)  # whole updates
        assert during == sorted(during)

    @pytest.mark.slow
    def test_a_jax_grid_on_ray_is_split_over_its_cpus(self, tmp_path, jax_one_worker) -> None:
        specs, jobs, seen = jax_grid(), [], []
        summary = runner.run_grid(
            specs, tmp_path, executor="ray", workers=2, quiet=True, on_start=jobs.extend, on_progress=seen.append
        )
        assert summary.exit_code == 0 and len(summary.done) == len(specs)
        assert [job.specs for job in jobs] == [tuple(specs[:3]), tuple(specs[3:])]  # 2 CPUs, 1 each
        assert seen[-1] == sum(spec.total_timesteps for spec in specs)
        for spec in specs:
            same_run(spec.run_dir(tmp_path), spec.run_dir(jax_one_worker))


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

        wait_for(running_on_worker_node, what="a run on the worker node")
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


@contextlib.contextmanager
def unreachable_address() -> Iterator[str]:
    """A localhost port bound on every interface but not listening: connections to it are refused,
    and no other process can take it while the test runs."""
    with socket.socket() as blocker:
        blocker.bind(("", 0))
        yield f"127.0.0.1:{blocker.getsockname()[1]}"


def test_run_grid_on_an_unreachable_ray_address_raises_before_anything_is_created(tmp_path) -> None:
    with unreachable_address() as address, pytest.raises(ValueError, match="no Ray cluster reachable") as raised:
        runner.run_grid(tiny_grid(), tmp_path / "grid", executor="ray", ray_address=address, quiet=True)
    assert address in str(raised.value) and "\n" not in str(raised.value)
    assert not ray.is_initialized() and not any(tmp_path.iterdir())


@pytest.mark.slow
def test_an_unreachable_ray_address_is_a_one_line_error_and_creates_nothing(tmp_path) -> None:
    with unreachable_address() as address:
        out = tmp_path / "grid"
        # with token authentication on and no token Ray refuses at once; with it off (or a token) Ray
        # waits minutes for the cluster: the address is checked before Ray gets that far
        env = {**os.environ, "RAY_AUTH_MODE": "disabled"}
        args = ["run", "quick", "--executor", "ray", "--ray-address", address, "--out", str(out)]
        started = time.monotonic()
        done = subprocess.run(
            [sys.executable, "-m", "clipdecay.cli", *args], env=env, capture_output=True, text=True, timeout=120
        )
        took = time.monotonic() - started
    assert done.returncode == 2, done.stderr
    assert took < 30, f"the error took {took:.0f} s"
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("clipdecay: error: ray address"), done.stderr
    assert address in lines[0] and "refused" in lines[0]
    assert not out.exists() and not any(tmp_path.iterdir())
