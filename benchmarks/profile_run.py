"""Where a jax run's wall goes beyond its compile: cProfile of ``train()`` (or, with a member count,
``train_group()`` of the runner's group: schedules x seeds, schedule-major) on the paper suite's spec,
evaluation off, sorted by cumulative time (the README's "The jax engine: speed"). Like
``engine_speed.py``, the process's first torch optimizer is made before the clock.

    .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 > benchmarks/measured/profile-cartpole.txt
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 30   # a group of 30, one core
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py Acrobot-v1 98304 1 warm  # after one unprofiled run

``warm`` profiles a second run in the same process, after a first that is not profiled: the second
finds its programs in JAX's in-memory cache, so its wall is what a run costs beyond compiling and the
one-time work of a process's first run.
"""

import cProfile
import pstats
import sys
import tempfile
import time
from pathlib import Path

import jax
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import roofline  # noqa: E402  (group_specs: the runner's group, as the ceiling measures it)
from clipdecay.engines.jax import train, train_group  # noqa: E402

compile_seconds = [0.0]


def on_duration(event: str, duration: float, **_: object) -> None:
    if event.startswith("/jax/core/compile/"):
        compile_seconds[0] += duration


jax.monitoring.register_event_duration_secs_listener(on_duration)
env_id = sys.argv[1] if len(sys.argv) > 1 else "CartPole-v1"
steps = int(sys.argv[2]) if len(sys.argv) > 2 else 100000
members = int(sys.argv[3]) if len(sys.argv) > 3 else 1
warm = len(sys.argv) > 4 and sys.argv[4] == "warm"
specs = roofline.group_specs(env_id, members, {"total_timesteps": steps})
torch.optim.Adam([torch.zeros(1, requires_grad=True)])
with tempfile.TemporaryDirectory() as out:
    def run(name: str) -> None:
        run_dirs = [Path(out) / name / f"run_{index}" for index in range(members)]
        train(specs[0], run_dirs[0]) if members == 1 else train_group(specs, run_dirs)

    if warm:
        run("first")
        compile_seconds[0] = 0.0
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    run("profiled")
    profile.disable()
    wall = time.perf_counter() - started
net = wall - compile_seconds[0]
label = f"{members} member(s) x {steps} steps" + (" (warm)" if warm else "")
print(f"{label}: wall {wall:.2f} compile {compile_seconds[0]:.2f} net {net:.2f}")
pstats.Stats(profile).sort_stats("cumulative").print_stats(45)
