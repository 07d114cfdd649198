"""Where a jax run's wall goes beyond its compile: cProfile of ``train()`` (or, with a member count,
``train_group()`` of the runner's group: schedules x seeds, schedule-major) on a suite's spec (``--suite``),
evaluation off, sorted by cumulative time (docs/performance.md, "The jax engine's speed"). Like
``engine_speed.py``, the process's first torch optimizer is made before the clock.

    .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 > benchmarks/measured/profile-cartpole.txt
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 30   # a group of 30, one core
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py Acrobot-v1 98304 1 warm  # after one unprofiled run
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py Hopper-v5 10240 10 warm --suite mujoco  # a host group

``warm`` profiles a second run in the same process, after a first that is not profiled: the second
finds its programs in JAX's in-memory cache, so its wall is what a run costs beyond compiling and the
one-time work of a process's first run.
"""

import argparse
import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parent))
import engine_speed  # noqa: E402  (COMPILE_EVENTS, prepare_process: the same clock rules)
import roofline  # noqa: E402  (group_specs: the runner's group, as the ceiling measures it)
from clipdecay.engines.jax import train, train_group  # noqa: E402

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("env_id", nargs="?", default="CartPole-v1", help="a task of the suite")
parser.add_argument("steps", nargs="?", type=int, default=100000, help="env steps per member")
parser.add_argument("members", nargs="?", type=int, default=1, help="1: train(); more: train_group()")
parser.add_argument("warm", nargs="?", choices=["warm"], help="profile the process's second run")
parser.add_argument("--suite", default="paper", help="the suite whose spec is profiled (default: paper)")
args = parser.parse_args()
if args.steps < 1 or args.members < 1:
    parser.error("steps and members must be at least 1")
compile_seconds = [0.0]


def on_duration(event: str, duration: float, **_: object) -> None:
    if event.startswith(engine_speed.COMPILE_EVENTS):
        compile_seconds[0] += duration


jax.monitoring.register_event_duration_secs_listener(on_duration)
specs = roofline.group_specs(args.env_id, args.members, {"total_timesteps": args.steps}, args.suite)
engine_speed.prepare_process(None)  # the process's first torch optimizer, before the clock
with tempfile.TemporaryDirectory() as out:

    def run(name: str) -> None:
        run_dirs = [Path(out) / name / f"run_{index}" for index in range(args.members)]
        if args.members == 1:
            train(specs[0], run_dirs[0])
        else:
            train_group(specs, run_dirs)

    if args.warm:
        run("first")
        compile_seconds[0] = 0.0
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    run("profiled")
    profile.disable()
    wall = time.perf_counter() - started
net = wall - compile_seconds[0]
label = f"{args.members} member(s) x {args.steps} steps" + (" (warm)" if args.warm else "")
print(f"{label}: wall {wall:.2f} compile {compile_seconds[0]:.2f} net {net:.2f}")
pstats.Stats(profile).sort_stats("cumulative").print_stats(45)
