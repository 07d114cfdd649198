"""How a grid scales with workers, and what the Ray executor costs against the local one.

The same grid (the quick suite's CartPole, the paper's settings, 2 schedules x ``--seeds`` seeds) is
run three times into fresh directories: local executor with 1 worker, local with 2, Ray (a local
instance started by the runner) with 2 CPUs. Printed: wall seconds, aggregate env steps/s, the
speed-up of 2 workers over 1 (goal on 2 cores: >= 1.8x) and Ray's wall time over local's at the same
parallelism, with and without Ray's start-up. Every run of the three grids must give the same
returns (same specs, same seeds), which is checked, so the three timings are of the same work.

    .venv/bin/python benchmarks/grid_scaling.py               # 8 runs of 50k steps, ~3 min
    .venv/bin/python benchmarks/grid_scaling.py --seeds 2 --timesteps 8192   # a quick look
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from clipdecay import rundir, runner
from clipdecay.spec import load_suite


def timed_grid(specs, out: Path, **options) -> float:
    started = time.perf_counter()
    summary = runner.run_grid(specs, out, quiet=True, **options)
    wall = time.perf_counter() - started
    assert summary.exit_code == 0 and len(summary.done) == len(specs), summary.describe()
    return wall


def ray_start_seconds(cpus: int) -> float:
    """Seconds to start and stop an empty local Ray instance (the executor's fixed cost)."""
    import ray

    started = time.perf_counter()
    ray.init(address="local", num_cpus=cpus, include_dashboard=False, log_to_driver=False, configure_logging=False)
    ray.shutdown()
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4, help="seeds per schedule (2 schedules)")
    parser.add_argument("--timesteps", type=int, default=50_000, help="env steps per run")
    args = parser.parse_args()

    specs = load_suite("quick").expand(
        schedules=["constant", "linear"],
        seeds=range(args.seeds),
        overrides={"total_timesteps": args.timesteps, "eval_freq": 0},
    )
    steps = sum(spec.total_timesteps for spec in specs)
    with tempfile.TemporaryDirectory(prefix="grid-scaling-") as scratch:
        outs = {name: Path(scratch) / name for name in ("local-1", "local-2", "ray-2")}
        walls = {
            "local-1": timed_grid(specs, outs["local-1"], workers=1),
            "local-2": timed_grid(specs, outs["local-2"], workers=2),
            "ray-2": timed_grid(specs, outs["ray-2"], executor="ray", workers=2),
        }
        for spec in specs:  # the same work in all three: identical returns, run by run
            reference = rundir.read_monitor(spec.run_dir(outs["local-1"]))["r"].tolist()
            for name in ("local-2", "ray-2"):
                assert rundir.read_monitor(spec.run_dir(outs[name]))["r"].tolist() == reference, (name, spec)
    ray_start = ray_start_seconds(2)

    print(f"grid: {len(specs)} runs of CartPole-v1 x {args.timesteps} env steps ({steps} in all)\n")
    print("| executor | workers | wall s | env steps/s |")
    print("|---|---|---|---|")
    for name, wall in walls.items():
        executor, workers = name.split("-")
        print(f"| {executor} | {workers} | {wall:.1f} | {steps / wall:,.0f} |")
    print()
    print(f"speed-up, 2 workers over 1 (local): {walls['local-1'] / walls['local-2']:.2f}x (goal >= 1.8x)")
    print(f"Ray over local at 2 workers, wall time: {walls['ray-2'] / walls['local-2']:.3f}x")
    print(
        f"Ray over local without Ray's start/stop ({ray_start:.1f} s): "
        f"{(walls['ray-2'] - ray_start) / walls['local-2']:.3f}x"
    )


if __name__ == "__main__":
    main()
