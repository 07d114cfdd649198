"""The reference grids the runner tests compare against, each trained once per test session."""

import pytest
from runner_grids import jax_grid, tiny_grid

from clipdecay import runner

SESSION_GRIDS = {"local_grid", "jax_one_worker"}


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tests that use a session grid run on one worker, the many-processes group's (where most of
    them are already): under pytest-xdist every worker builds a session fixture of its own, so the
    grid is trained once, not once per worker."""
    for item in items:
        uses_a_grid = SESSION_GRIDS & set(getattr(item, "fixturenames", ()))
        if uses_a_grid and not any(item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group("many-processes"))


@pytest.fixture(scope="session")
def local_grid(tmp_path_factory):
    """The tiny grid, once, on the local executor: the reference the other executors must match."""
    out = tmp_path_factory.mktemp("local")
    specs = tiny_grid()
    summary = runner.run_grid(specs, out, workers=2, quiet=True)
    return specs, out, summary


@pytest.fixture(scope="session")
def jax_one_worker(tmp_path_factory):
    """The jax grid on one worker: one job, one program of its 6 members (the reference)."""
    out, specs, jobs = tmp_path_factory.mktemp("jax1"), jax_grid(), []
    summary = runner.run_grid(specs, out, workers=1, quiet=True, on_start=jobs.extend)
    assert summary.exit_code == 0 and sorted(summary.done) == sorted(spec.run_dir(out) for spec in specs)
    assert [job.specs for job in jobs] == [tuple(specs)]
    return out
