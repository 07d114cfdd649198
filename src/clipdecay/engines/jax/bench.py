"""Speed of the jax engine on the paper's specs: ``python -m clipdecay.engines.jax.bench [ENV ...]``.

For each env it trains the paper spec (evaluation off) for a few updates through the engine itself
(files written, as in a real run) and prints env steps per second after compilation (the fps of the
last updates.csv row) and the compile time. ``--group S``: S schedules x 10 seeds as one train_group.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from clipdecay import rundir
from clipdecay.engines.jax import train, train_group
from clipdecay.spec import load_suite

UPDATES = {"CartPole-v1": 100, "Pendulum-v0": 6, "Acrobot-v1": 30, "HopperBulletEnv-v0": 3}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("envs", nargs="*", default=["CartPole-v1", "Pendulum-v0", "Acrobot-v1"])
    parser.add_argument("--updates", type=int, help="updates per measurement (default: per env)")
    parser.add_argument("--seeds", type=int, default=0, help="also train 3 schedules x SEEDS as one group")
    args = parser.parse_args()
    suite = load_suite("paper")
    for env_id in args.envs:
        base = suite.spec(env_id, "linear", 0, engine="jax")
        steps = (args.updates or UPDATES.get(env_id, 5)) * base.n_steps * base.n_envs
        specs = [suite.spec(env_id, "linear", 0, {"total_timesteps": steps, "eval_freq": 0}, engine="jax")]
        if args.seeds:
            specs = [
                suite.spec(env_id, schedule, seed, {"total_timesteps": steps, "eval_freq": 0}, engine="jax")
                for schedule in suite.schedules
                for seed in range(args.seeds)
            ]
        with tempfile.TemporaryDirectory() as tmp:
            dirs = [Path(tmp) / f"{s.schedule}_{s.seed}" for s in specs]
            started = time.time()
            if len(specs) == 1:
                train(specs[0], dirs[0])
            else:
                train_group(specs, dirs)
            wall = time.time() - started
            fps = int(rundir.read_updates(dirs[0])["fps"].iloc[-1])
            train_seconds = steps / fps
        print(
            f"{env_id:20s} members {len(specs):3d}  env steps/s per member {fps:8d}  aggregate {fps * len(specs):9d}  "
            f"steps {steps}  wall {wall:6.1f}s  (compile and set-up ~{wall - train_seconds:.1f}s)",
            flush=True,
        )


if __name__ == "__main__":
    main()
