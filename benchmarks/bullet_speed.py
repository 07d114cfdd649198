"""The PyBullet walkers' env step: pybullet_envs_gymnasium's against clipdecay's (``clipdecay.bullet``).

For each task, two envs of it are made in this process, the library's (``gymnasium.make``) and
clipdecay's (``clipdecay.registry.make_env``, with the batched robot methods), reset with the same
seed and stepped with the same random actions, alternating in blocks of ``--block`` steps so that
both see the same machine load. Every observation, reward and termination is compared: the timing
is of the same work, and the script stops if any differs. The ceiling is the physics alone: the
``stepSimulation`` call of each step (``scene.global_step``), timed inside the library env's steps.

    .venv/bin/python benchmarks/bullet_speed.py                     # 3 tasks x 20,000 steps, about 2 min
    .venv/bin/python benchmarks/bullet_speed.py --envs HopperBulletEnv-v0 --steps 2000
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

from clipdecay.registry import check_env_id, make_env

sys.path.insert(0, str(Path(__file__).resolve().parent))
import roofline  # noqa: E402  (benchmarks/roofline.py: describe_machine)

WALKERS = ("HopperBulletEnv-v0", "Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0")


def measure(env_id: str, steps: int, block: int, seed: int = 0) -> dict[str, float]:
    """Seconds per step of the library's env, of clipdecay's, and of the library env's physics."""
    check_env_id(env_id)
    envs = {"library": gym.make(env_id), "clipdecay": make_env(env_id)}
    assert "calc_state" in vars(envs["clipdecay"].unwrapped.robot), f"{env_id}: clipdecay.bullet left it as it is"
    for env in envs.values():
        env.reset(seed=seed)
    scene = envs["library"].unwrapped.scene  # made by the first reset
    physics = {"seconds": 0.0}
    global_step = scene.global_step

    def timed_global_step() -> None:
        started = time.perf_counter()
        global_step()
        physics["seconds"] += time.perf_counter() - started

    scene.global_step = timed_global_step
    actions = np.random.default_rng(seed).uniform(-1, 1, (steps, *envs["library"].action_space.shape))
    actions = actions.astype(np.float32)
    seconds = {name: 0.0 for name in envs}
    for start in range(0, steps, block):
        outputs = {}
        for name, env in envs.items():
            results = []
            started = time.perf_counter()
            for action in actions[start : start + block]:
                obs, reward, terminated, truncated, _ = env.step(action)
                if terminated or truncated:
                    obs = env.reset()[0]
                results.append((obs, reward, terminated, truncated))
            seconds[name] += time.perf_counter() - started
            outputs[name] = results
        for (obs, *rest), (obs_ours, *rest_ours) in zip(outputs["library"], outputs["clipdecay"]):
            assert np.array_equal(obs, obs_ours) and rest == rest_ours, f"{env_id}: the two envs differ"
    for env in envs.values():
        env.close()
    return {
        "library_s": seconds["library"] / steps,
        "clipdecay_s": seconds["clipdecay"] / steps,
        "physics_s": physics["seconds"] / steps,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(WALKERS), help="PyBullet walker ids")
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per env and task")
    parser.add_argument("--block", type=int, default=500, help="steps of one env before switching to the other")
    args = parser.parse_args()
    if args.steps < 1 or args.block < 1:
        parser.error("--steps and --block must be at least 1")

    print(f"machine: {roofline.describe_machine()}; {args.steps:,} steps per env, identical outputs checked\n")
    print("| task | library us/step | clipdecay us/step | x library | physics alone us/step | clipdecay % of physics-only rate |")
    print("|---|---|---|---|---|---|")
    for env_id in args.envs:
        r = measure(env_id, args.steps, args.block)
        print(
            f"| {env_id} | {1e6 * r['library_s']:.0f} | {1e6 * r['clipdecay_s']:.0f} |"
            f" {r['library_s'] / r['clipdecay_s']:.2f} | {1e6 * r['physics_s']:.0f} |"
            f" {100 * r['physics_s'] / r['clipdecay_s']:.0f}% |",
            flush=True,
        )


if __name__ == "__main__":
    main()
