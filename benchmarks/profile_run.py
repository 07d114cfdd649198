"""Where a jax run's wall goes beyond its compile: cProfile of ``train()`` (or, with a member count,
``train_group()`` of the runner's group: schedules x seeds, schedule-major) on the paper suite's spec,
evaluation off, sorted by cumulative time (the README's "The jax engine: speed"). Like
``engine_speed.py``, the process's first torch optimizer is made before the clock.

    .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 > benchmarks/measured/profile-cartpole.txt
    taskset -c 0 .venv/bin/python benchmarks/profile_run.py CartPole-v1 100000 30   # a group of 30, one core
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
specs = roofline.group_specs(env_id, members, {"total_timesteps": steps})
torch.optim.Adam([torch.zeros(1, requires_grad=True)])
with tempfile.TemporaryDirectory() as out:
    run_dirs = [Path(out) / f"run_{index}" for index in range(members)]
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    train(specs[0], run_dirs[0]) if members == 1 else train_group(specs, run_dirs)
    profile.disable()
    wall = time.perf_counter() - started
net = wall - compile_seconds[0]
print(f"{members} member(s) x {steps} steps: wall {wall:.2f} compile {compile_seconds[0]:.2f} net {net:.2f}")
pstats.Stats(profile).sort_stats("cumulative").print_stats(45)
