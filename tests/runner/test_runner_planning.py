"""The plan: pending runs, the checks before any work, jobs, groups cut over the workers, start order."""

import pytest
from runner_grids import TINY, tiny_args

from clipdecay import runner
from clipdecay.cli import main
from clipdecay.spec import load_suite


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


@pytest.mark.slow
def test_a_different_spec_in_the_way_is_an_error_naming_the_field(local_grid, capsys) -> None:
    _, out, _ = local_grid
    args = ["run", "quick", "--schedules", "constant", "--seed-list", "0", "--out", str(out), "--set", "n_epochs=3"]
    assert main([*args, *tiny_args()]) == 2
    assert "n_epochs: 20 -> 3" in capsys.readouterr().err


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


def test_jobs_start_with_the_most_env_steps_ties_in_the_grid_order(tmp_path) -> None:
    suite = load_suite("quick")
    short, long, short_too = (suite.spec("CartPole-v1", "constant", seed, {**TINY, "total_timesteps": steps})
                              for seed, steps in ((0, 2048), (1, 4096), (2, 2048)))
    group = (suite.spec("CartPole-v1", "linear", 0, TINY), suite.spec("CartPole-v1", "linear", 1, TINY))
    jobs = [runner.Job((spec,), (spec.run_dir(tmp_path),)) for spec in (short, long, short_too)]
    jobs.append(runner.Job(group, tuple(spec.run_dir(tmp_path) for spec in group)))  # 2 x 2048 steps
    assert [job.timesteps for job in runner.start_order(jobs)] == [4096, 4096, 2048, 2048]
    assert runner.start_order(jobs) == [jobs[1], jobs[3], jobs[0], jobs[2]]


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
def test_host_stepped_jax_specs_are_grouped_as_compiled_ones(tmp_path) -> None:
    """A host-stepped task's seeds and schedules are one group (one process, vmapped policy steps and
    updates), cut over the workers as a compiled task's are."""
    suite = load_suite("quick")
    schedules = ["constant", "linear"]
    host = [suite.spec("CartPole-v0", schedule, seed, TINY, engine="jax") for schedule in schedules for seed in (0, 1)]
    compiled = suite.expand(schedules=schedules, seeds=[0, 1], overrides=TINY, engine="jax")
    jobs, _ = runner.plan([*compiled, *host], tmp_path, workers=2)
    assert [job.specs for job in jobs] == [tuple(compiled), tuple(host)]
    line = runner.describe_plan(jobs, 2)
    assert line == "plan: 8 runs to train as 2 jobs, 2 at a time; groups: CartPole-v1 (jax) 4, CartPole-v0 (jax) 4"
    pinned = runner.describe_plan(jobs, 2, [{0, 1}, {3, 2}])
    assert pinned == line + "; workers pinned to cores 0,1 | 2,3"
