"""How a grid scales with workers, and what the Ray executor costs against the local one.

The same grid (by default the quick suite's CartPole, the paper's settings, 2 schedules x ``--seeds``
seeds, sb3 engine) is run into fresh directories once per ``--configs`` entry: local executor with 1
worker kept on one core (``local-1-core``), local with 1 worker and every core, local with 2, Ray (a
local instance started by the runner) with 2 CPUs. ``local-2`` is the runner's default, which keeps each
worker on its own core when the jobs are single runs (``runner.pins_workers``: a Hopper grid, not a
jax group); ``local-2-shared`` lets both use every core (``pin_workers=False``).
Printed: wall seconds, aggregate env steps/s, the speed-up of 2 workers over 1 worker on one core
and Ray's wall time over local's at the same parallelism, with and without
Ray's start-up.

One worker is not one core: XLA's CPU thread pool is as large as the cores the process may use, so a
jax worker alone computes on both cores of this machine. ``local-1-core`` runs its grid in a fresh
process pinned to the first core (``os.sched_setaffinity``; the runner's workers inherit the mask),
which is the one-core baseline of the speed-up. Every run of the
grids must give the same returns (same specs, same seeds), which is checked, so the timings are of
the same work. Wall time includes each worker's start-up and, on the jax engine, its compile.

Where a grid's wall time goes, from its run directories: ``run s`` is the slowest run's
``wall_seconds`` (``result.json``: from its ``spec.json`` to its ``result.json``, so with the jax
engine's compile, but without the worker's start-up), and ``training s`` the slowest run's training
time, its last ``updates.csv`` row's env steps over its fps (the clock SB3's fps counts: after the
compile, before ``model.zip``). The speed-up is printed for both the wall and the training time.

With ``--engine jax`` a JAX task's grid is one group, which the runner cuts into one part per worker
(docs/usage.md, "Running a grid"); a host-stepped task (``--suite paper --env HopperBulletEnv-v0``) runs one
job per spec on either engine, so ``--engine sb3`` and ``--engine jax`` on it compare the engines on
the same grid.

    .venv/bin/python benchmarks/grid_scaling.py               # 8 runs of 50k steps, ~3 min
    .venv/bin/python benchmarks/grid_scaling.py --seeds 2 --timesteps 8192   # a quick look
    .venv/bin/python benchmarks/grid_scaling.py --engine jax --schedules constant linear exponential \
        --seeds 10 --timesteps 100000 --configs local-1-core local-1 local-2  # a one-task group of 30 split on 2 cores
    .venv/bin/python benchmarks/grid_scaling.py --suite paper --env HopperBulletEnv-v0 --seeds 3 \
        --timesteps 16384 --engine jax --configs local-2               # 6 Hopper runs on 2 cores
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from clipdecay import rundir, runner
from clipdecay.spec import load_suite

sys.path.insert(0, str(Path(__file__).resolve().parent))
import roofline  # noqa: E402  (benchmarks/roofline.py: pin_cores, describe_machine)


CONFIGS = {
    "local-1-core": {"workers": 1, "cores": 1},
    "local-1": {"workers": 1},
    "local-2": {"workers": 2},  # the runner's default: single runs each on its own core, groups on every core
    "local-2-shared": {"workers": 2, "pin_workers": False},  # both workers on every core
    "ray-2": {"executor": "ray", "workers": 2},
}


def timed_grid(specs, out: Path, cores: int | None = None, **options) -> float:
    if cores is not None:  # a fresh process on the first ``cores`` cores, whose workers inherit the mask
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(1, mp_context=context, initializer=roofline.pin_cores, initargs=(cores,)) as pool:
            return pool.submit(timed_grid, specs, out, **options).result()
    started = time.perf_counter()
    summary = runner.run_grid(specs, out, quiet=True, **options)
    wall = time.perf_counter() - started
    assert summary.exit_code == 0 and len(summary.done) == len(specs), summary.describe()
    return wall


def time_split(specs, out: Path) -> tuple[float, float]:
    """The slowest run's ``wall_seconds`` and the slowest run's training seconds in grid ``out``."""
    run_seconds, training_seconds = [], []
    for spec in specs:
        run_dir = spec.run_dir(out)
        run_seconds.append(rundir.read_result(run_dir)["wall_seconds"])
        last = rundir.read_updates(run_dir).iloc[-1]
        training_seconds.append(last["timestep"] / last["fps"])
    return max(run_seconds), max(training_seconds)


def ray_start_seconds(cpus: int) -> float:
    """Seconds to start and stop an empty local Ray instance (the executor's fixed cost)."""
    import ray

    started = time.perf_counter()
    ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
    ray.shutdown()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="quick", help="the suite of the grid's specs")
    parser.add_argument("--env", default="CartPole-v1", help="the task of the grid")
    parser.add_argument("--schedules", nargs="+", default=["constant", "linear"], help="schedules of the suite")
    parser.add_argument("--seeds", type=int, default=4, help="seeds per schedule")
    parser.add_argument("--timesteps", type=int, default=50_000, help="env steps per run")
    parser.add_argument("--engine", default=None, help="training engine (default: the suite's)")
    parser.add_argument("--configs", nargs="+", choices=list(CONFIGS), default=list(CONFIGS),
                        help="executor-workers combinations to time")  # fmt: skip
    args = parser.parse_args()

    specs = load_suite(args.suite).expand(
        envs=[args.env],
        schedules=args.schedules,
        seeds=range(args.seeds),
        overrides={"total_timesteps": args.timesteps, "eval_freq": 0},
        engine=args.engine,
    )
    steps = sum(spec.total_timesteps for spec in specs)
    with tempfile.TemporaryDirectory(prefix="grid-scaling-") as scratch:
        outs = {name: Path(scratch) / name for name in args.configs}
        walls = {name: timed_grid(specs, outs[name], **CONFIGS[name]) for name in args.configs}
        splits = {name: time_split(specs, outs[name]) for name in args.configs}
        first = args.configs[0]
        for spec in specs:  # the same work in every config: identical returns, run by run
            reference = rundir.read_monitor(spec.run_dir(outs[first]))["r"].tolist()
            for name in args.configs[1:]:
                assert rundir.read_monitor(spec.run_dir(outs[name]))["r"].tolist() == reference, (name, spec)

    print(f"grid: {len(specs)} runs of {args.env} ({specs[0].engine} engine) x {args.timesteps} env steps ({steps} in all)")
    print(f"machine: {roofline.describe_machine()}\n")
    print("| executor | workers | cores | wall s | env steps/s | run s (slowest) | training s (slowest) |")
    print("|---|---|---|---|---|---|---|")
    for name, wall in walls.items():
        config = CONFIGS[name]
        cores = config.get("cores", len(os.sched_getaffinity(0)))
        executor = config.get("executor", "local") + (" (shared cores)" if config.get("pin_workers") is False else "")
        run_s, training_s = splits[name]
        print(f"| {executor} | {config['workers']} | {cores} | {wall:.1f} | {steps / wall:,.0f} "
              f"| {run_s:.1f} | {training_s:.1f} |")
    print()
    if "local-1-core" in walls and "local-2" in walls:
        speed_up = walls["local-1-core"] / walls["local-2"]
        training_up = splits["local-1-core"][1] / splits["local-2"][1]
        print(f"speed-up, 2 workers over 1 worker on one core (local): {speed_up:.2f}x; "
              f"of the training time alone: {training_up:.2f}x")
    if "local-2-shared" in walls and "local-2" in walls:
        pinned_gain = walls["local-2-shared"] / walls["local-2"]
        print(f"the runner's default (single runs pinned), over both workers on every core: {pinned_gain:.2f}x")
    if "local-1" in walls and "local-2" in walls:
        print(f"speed-up, 2 workers over 1 worker on every core (local): {walls['local-1'] / walls['local-2']:.2f}x")
    if "ray-2" in walls and "local-2" in walls:
        ray_start = ray_start_seconds(2)
        print(f"Ray over local at 2 workers, wall time: {walls['ray-2'] / walls['local-2']:.3f}x")
        print(
            f"Ray over local without Ray's start/stop ({ray_start:.1f} s): "
            f"{(walls['ray-2'] - ray_start) / walls['local-2']:.3f}x"
        )


if __name__ == "__main__":
    main()
