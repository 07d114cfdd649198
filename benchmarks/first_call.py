"""Seconds of each call of the engine's compiled program in a fresh process: is the first call dearer?

``benchmarks/roofline.py`` times a program after one untimed call ("the first call allocates"), and a
single engine run pays its first call in full. On a short run (Acrobot-v1 at 98,304 steps is 24
updates, one or two calls) the difference is a share of the run. This builds the engine's call as
``roofline.measure_ceiling`` does (``jit(vmap(Program.chunk))`` of K updates, ``jax.device_get`` of its
outputs), compiled ahead of time, and times its first ``--calls`` calls one by one, each from the same
starting state, so every call does the same work.

    .venv/bin/python benchmarks/first_call.py --env Acrobot-v1 --timesteps 98304 --cores 1
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import roofline  # noqa: E402  (benchmarks/roofline.py: pin_cores, group_specs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Acrobot-v1", help="a JAX task of the paper suite")
    parser.add_argument("--timesteps", type=int, default=98_304, help="the run's budget (sets K)")
    parser.add_argument("--members", type=int, default=1, help="group size (roofline.group_specs)")
    parser.add_argument("--calls", type=int, default=5, help="calls to time, the first included")
    parser.add_argument("--cores", type=int, default=None, help="pin to this many cores (default: all)")
    args = parser.parse_args()
    roofline.pin_cores(args.cores)  # before the imports below start JAX's backend
    import jax
    import jax.numpy as jnp

    from clipdecay.engines.jax import ppo
    from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
    from clipdecay.engines.jax.driver import default_updates_per_call, update_plans
    from clipdecay.engines.jax.envs import make_jax_env

    specs = roofline.group_specs(args.env, args.members, {"total_timesteps": args.timesteps, "eval_freq": 0})
    spec = specs[0]
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    stack = lambda items: jax.tree.map(lambda *xs: jnp.stack(xs), *items)  # noqa: E731
    members = stack([member_of(s) for s in specs])
    n_updates = config.n_updates(spec.total_timesteps)
    k = default_updates_per_call(config, len(specs), n_updates)
    program = ppo.make_train(config, env, spec.eval_episodes)
    init = jax.jit(program.init)
    runners = stack([init(member_of(s)) for s in specs])
    eval_keys = jnp.stack([eval_key(s) for s in specs])
    plans = update_plans(0, k, k, config.n_steps, 0, 0)
    started = time.perf_counter()
    chunk = jax.jit(jax.vmap(program.chunk, in_axes=(0, 0, 0, None)))
    chunk = chunk.lower(runners, members, eval_keys, plans).compile()
    compile_s = time.perf_counter() - started
    jax.block_until_ready(runners)
    print(f"{args.env} x{len(specs)}: {n_updates} updates in the run, K = {k} per call, compile {compile_s:.1f} s")
    for call in range(1, args.calls + 1):
        started = time.perf_counter()
        jax.device_get(chunk(runners, members, eval_keys, plans))
        seconds = time.perf_counter() - started
        print(f"call {call}: {seconds:.3f} s, {1e3 * seconds / k:.1f} ms per update")


if __name__ == "__main__":
    main()
