"""Seconds of each call of the engine's compiled program in a fresh process: is the first call dearer?

``benchmarks/roofline.py`` times a program after one untimed call ("the first call allocates"), and a
single engine run pays its first call in full. On a short run (Acrobot-v1 at 98,304 steps is 24
updates, one or two calls) the difference is a share of the run. This builds the engine's call from
the inputs ``roofline.measure_ceiling`` uses (``roofline.engine_inputs``): ``jit(vmap(Program.chunk))``
of K updates, compiled ahead of time, with ``jax.device_get`` of its outputs; and times its first
``--calls`` calls one by one, each from the same starting state, so every call does the same work.

    .venv/bin/python benchmarks/first_call.py --env Acrobot-v1 --timesteps 98304 --cores 1
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import roofline  # noqa: E402  (benchmarks/roofline.py: pin_cores, group_specs, engine_inputs)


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

    specs = roofline.group_specs(args.env, args.members, {"total_timesteps": args.timesteps, "eval_freq": 0})
    inputs = roofline.engine_inputs(specs)
    runners, members, eval_keys, plans, k = inputs.runners, inputs.members, inputs.eval_keys, inputs.plans, inputs.k
    n_updates = inputs.config.n_updates(specs[0].total_timesteps)
    started = time.perf_counter()
    chunk = jax.jit(jax.vmap(inputs.program.chunk, in_axes=(0, 0, 0, None)))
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
