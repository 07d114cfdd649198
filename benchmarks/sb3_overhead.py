"""What clipdecay's SB3 engine costs over plain Stable-Baselines3 PPO on the same spec.

Both sides train the same RunSpec with the same PPO hyperparameters on one torch thread:

* plain: ``PPO(...)`` on SB3's own ``make_vec_env`` (Monitor in memory), ``learn(T)``, nothing else;
* engine: ``clipdecay.engines.sb3.train(spec, run_dir)``: monitor.csv, updates.csv, spec.json,
  result.json and model.zip written, the wrapper stack of clipdecay.engines.vec_env.

Evaluation is off on both sides (it is work the user asks for, not overhead). The two alternate
(plain, engine, plain, engine, ...) so that drift of the machine hits both; the medians are compared.

    .venv/bin/python benchmarks/sb3_overhead.py              # CartPole-v1, 100k steps, 5 pairs (about 5 minutes)
    .venv/bin/python benchmarks/sb3_overhead.py --env Acrobot-v1 --timesteps 100000
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from clipdecay.engines.sb3 import build_model, train
from clipdecay.registry import check_env_id
from clipdecay.spec import RunSpec, load_suite


def plain_sb3_seconds(spec: RunSpec) -> float:
    started = time.perf_counter()
    env = sb3_make_vec_env(spec.env_id, n_envs=spec.n_envs, seed=spec.seed)
    if spec.normalize_obs or spec.normalize_reward:
        env = VecNormalize(env, norm_obs=spec.normalize_obs, norm_reward=spec.normalize_reward, gamma=spec.gamma)
    build_model(spec, env).learn(total_timesteps=spec.total_timesteps)
    return time.perf_counter() - started


def engine_seconds(spec: RunSpec) -> float:
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        train(spec, Path(out) / "run")
        return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="CartPole-v1", help="a task of the paper suite")
    parser.add_argument("--timesteps", type=int, default=100_000)
    parser.add_argument("--repeats", type=int, default=5, help="pairs of runs (plain, engine)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    check_env_id(args.env)
    spec = load_suite("paper").spec(args.env, "exponential", 0, {"total_timesteps": args.timesteps, "eval_freq": 0})

    plain, engine = [], []
    for repeat in range(args.repeats):
        plain.append(plain_sb3_seconds(spec))
        engine.append(engine_seconds(spec))
        print(
            f"pair {repeat + 1}/{args.repeats}: plain SB3 {spec.total_timesteps / plain[-1]:,.0f} steps/s, "
            f"clipdecay sb3 engine {spec.total_timesteps / engine[-1]:,.0f} steps/s",
            flush=True,
        )
    plain_rate = spec.total_timesteps / statistics.median(plain)
    engine_rate = spec.total_timesteps / statistics.median(engine)
    ratio = engine_rate / plain_rate
    print(f"\n{spec.env_id}, {spec.total_timesteps:,} steps, {spec.n_envs} envs, median of {args.repeats}:")
    print(f"  plain SB3 PPO          {plain_rate:10,.0f} env steps/s")
    print(f"  clipdecay sb3 engine   {engine_rate:10,.0f} env steps/s")
    print(f"  ratio engine/plain     {ratio:10.3f}   (logging overhead {100 * (1 - ratio):+.1f}%)")


if __name__ == "__main__":
    main()
