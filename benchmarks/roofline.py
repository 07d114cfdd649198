"""The jax engine's ceiling per spec: its compiled update alone and its rollout alone, on real shapes.

For each task (``--envs``; the ``paper`` suite's spec, or ``--suite``) and each group size
(``--members``; 1 is a single run, 30 is the runner's group of 3 schedules x 10 seeds), three
programs are built from the engine's own functions and timed apart, each compiled ahead of time and
then called ``--repeats`` times (the median is reported):

* **update**: ``jit(vmap(ppo.make_learn(config)))``, PPO.train on one filled buffer per member (GAE,
  ``n_epochs`` x ``n_minibatches`` Adam steps of both MLPs), on a rollout of random data of the real
  shapes and dtypes (the cost of these fixed-shape matmuls does not depend on the values);
* **rollout**: the env step with acting, ``n_steps`` x ``n_envs`` per member: ``ppo.make_train``'s own
  ``Program.update`` with its learn swapped for a stub that only sums every array of the rollout (so
  XLA can drop none of it), i.e. the engine's ``lax.scan`` of ``act`` + ``vmap(env.step)`` + Monitor +
  VecNormalize + time-limit bootstrap, then ``V(last obs)``;
* **engine call**: ``jit(vmap(Program.update))`` unchanged, the one compiled call the engine's driver
  makes per update, with the device-to-host copy of its outputs that the driver makes
  (``jax.device_get``), but no files and no Python loop.

    ceiling steps/s = members x n_steps x n_envs / (update seconds + rollout seconds)

"call % of ceiling" is the engine call's rate against it: what fusing rollout and update into one
program costs or saves. ``benchmarks/engine_speed.py`` sets whole engine runs against the same
ceiling (``measure_ceiling`` here is the one place it is measured).

Why the rollout needs the stub: in ``ppo.py`` the rollout is a closure inside ``make_train``'s
``update`` (section 9), not a function of its own, so the only way to time it with the engine's code
is to build ``make_train`` with ``ppo.make_learn`` replaced for the duration of that call
(``unittest.mock.patch.object``). A ``ppo.make_rollout(config, env)`` that ``update`` calls would
make this a plain import.

Members are the seeds and schedules of the runner's group (``group_specs``): a group of ``n`` takes
``ceil(n / 3)`` seeds of each of the suite's 3 schedules, schedule-major, the first ``n`` of them.
Each member's initial state is made by ``jit(Program.init)`` of that member alone, as the engine
does (a vmapped init can deadlock jaxlib 0.10's batched QR: docs/jax_engine.md, "The hang").

    .venv/bin/python benchmarks/roofline.py                        # 3 tasks x {1, 30} members
    .venv/bin/python benchmarks/roofline.py --envs CartPole-v1 --members 1 --repeats 3
    .venv/bin/python benchmarks/roofline.py --envs CartPole-v1 --members 1 2 --repeats 2 \\
        --set n_steps=16 n_envs=4 batch_size=32 n_epochs=2 --json /tmp/roofline.json   # a smoke test

``--cores N`` pins the process to its first N cores (default: all; XLA's CPU client sizes its
thread pool from what it can run on). Timings are only as good as the machine is idle: on a loaded
machine every figure here is low and noisy.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import unittest.mock
from pathlib import Path
from typing import Any

DEFAULT_ENVS = ("CartPole-v1", "Acrobot-v1", "Pendulum-v0")
DEFAULT_MEMBERS = (1, 30)
DEFAULT_REPEATS = 5


def pin_cores(cores: int | None) -> None:
    """Keep this process on its first ``cores`` cores (None: leave it as it is)."""
    if cores is not None:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:cores]))


def group_specs(
    env_id: str, n_members: int, overrides: dict[str, Any] | None = None, suite_name: str = "paper"
) -> list[Any]:
    """The jax specs of a group of ``n_members`` on ``env_id``: 1 is constant clip, seed 0; more are
    the suite's schedules x seeds 0, 1, ... (schedule-major), as ``clipdecay run`` groups a task."""
    from clipdecay.spec import load_suite

    suite = load_suite(suite_name)
    overrides = {"eval_freq": 0, **(overrides or {})}
    if n_members == 1:
        return [suite.spec(env_id, "constant", 0, overrides, engine="jax")]
    seeds = math.ceil(n_members / len(suite.schedules))
    specs = [
        suite.spec(env_id, schedule, seed, overrides, engine="jax")
        for schedule in suite.schedules
        for seed in range(seeds)
    ]
    return specs[:n_members]


def _timed(call: Any, repeats: int) -> list[float]:
    """Seconds of each of ``repeats`` calls of ``call()`` (which blocks until its result is ready)."""
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        call()
        times.append(time.perf_counter() - started)
    return times


def measure_ceiling(specs: list[Any], repeats: int = DEFAULT_REPEATS) -> dict[str, Any]:
    """Update alone, rollout alone and the engine's whole compiled call for the group ``specs``
    (members of one task that differ in seed and schedule only); seconds are medians per call.

    Returns a JSON-able dict: ``env_id``, ``members``, ``steps_per_call`` (env steps of all members in
    one rollout), ``update_s``, ``rollout_s``, ``ceiling`` (steps/s), ``call_s``, ``call_rate``,
    ``compile_s`` (the three programs' ahead-of-time lowering and compilation; ``compile_parts_s``
    each) and the raw ``*_times``.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    from clipdecay.engines.jax import ppo
    from clipdecay.engines.jax.adapters import config_from_spec, member_of
    from clipdecay.engines.jax.envs import make_jax_env

    spec = specs[0]
    n = len(specs)
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    stack = lambda items: jax.tree.map(lambda *xs: jnp.stack(xs), *items)  # noqa: E731
    members = stack([member_of(s) for s in specs])
    compile_s: dict[str, float] = {}

    def compiled(name: str, function: Any, *args: Any) -> Any:
        started = time.perf_counter()
        executable = jax.jit(jax.vmap(function)).lower(*args).compile()
        compile_s[name] = time.perf_counter() - started
        return executable

    # --- the update alone: PPO.train on one buffer of random data of the rollout's real shapes -----
    rng = np.random.default_rng(0)
    shape = (n, config.n_steps, config.n_envs)
    if config.discrete:
        actions = rng.integers(0, config.action_dim, size=shape).astype(np.int32)
    else:
        actions = rng.uniform(config.action_low, config.action_high, size=(*shape, config.action_dim))
    rollout = ppo.Rollout(
        obs=jnp.asarray(rng.standard_normal((*shape, config.observation_size)), jnp.float32),
        actions=jnp.asarray(actions, jnp.int32 if config.discrete else jnp.float32),
        rewards=jnp.asarray(rng.standard_normal(shape), jnp.float32),
        episode_starts=jnp.asarray(rng.random(shape) < 0.01, jnp.float32),
        values=jnp.asarray(rng.standard_normal(shape), jnp.float32),
        log_probs=jnp.asarray(-rng.random(shape), jnp.float32),
        last_values=jnp.zeros((n, config.n_envs), jnp.float32),
        last_dones=jnp.zeros((n, config.n_envs), jnp.float32),
    )
    learners = stack([ppo.init_learner(config, jax.random.PRNGKey(s.seed), member_of(s).clip_range) for s in specs])
    num_timesteps = jnp.full(n, config.rollout_size, jnp.int32)
    keys = jax.random.split(jax.random.PRNGKey(1), n)
    learn = compiled("update", ppo.make_learn(config), learners, rollout, num_timesteps, members, keys)
    state = {"learner": learners}

    def call_learn() -> None:
        state["learner"], info = learn(state["learner"], rollout, num_timesteps, members, keys)
        jax.block_until_ready((state["learner"], info))

    call_learn()  # the first call allocates; not timed
    update_times = _timed(call_learn, repeats)

    # --- the rollout alone: the engine's Program.update with a learn that only consumes the buffer --
    stubbed = []

    def make_learn_stub(config: ppo.Config) -> Any:
        stubbed.append(config)

        def learn(learner: Any, rollout: Any, num_timesteps: Any, member: Any, key: Any) -> Any:
            sink = sum(jnp.sum(x.astype(jnp.float32)) for x in jax.tree.leaves(rollout))
            zero = jnp.float32(0)
            info = ppo.UpdateInfo(*([zero] * 9), loss=sink, std=None if config.discrete else zero)
            return learner, info

        return learn

    with unittest.mock.patch.object(ppo, "make_learn", make_learn_stub):
        rollout_program = ppo.make_train(config, env)
    if not stubbed:  # else the "rollout" would silently include the update
        raise RuntimeError(
            "ppo.make_train no longer looks up ppo.make_learn, so the rollout cannot be timed apart; "
            "time it through a rollout function of the engine's own instead"
        )
    program = ppo.make_train(config, env)
    init = jax.jit(program.init)
    runners = stack([init(member_of(s)) for s in specs])  # one member at a time, as the engine does
    rollout_only = compiled("rollout", rollout_program.update, runners, members)
    engine_update = compiled("call", program.update, runners, members)
    state["runner"] = runners

    def call_rollout() -> None:
        state["runner"], out = rollout_only(state["runner"], members)
        jax.block_until_ready((state["runner"], out))

    call_rollout()
    rollout_times = _timed(call_rollout, repeats)

    # --- the engine's compiled call as its driver makes it (with the copy of its outputs) ----------
    state["runner"] = runners

    def call_engine() -> None:
        state["runner"], out = engine_update(state["runner"], members)
        jax.device_get(out)

    call_engine()
    call_times = _timed(call_engine, repeats)

    steps = n * config.rollout_size
    update_s, rollout_s, call_s = (statistics.median(t) for t in (update_times, rollout_times, call_times))
    return {
        "env_id": spec.env_id,
        "members": n,
        "n_envs": config.n_envs,
        "n_steps": config.n_steps,
        "batch_size": config.batch_size,
        "n_epochs": config.n_epochs,
        "steps_per_call": steps,
        "update_s": update_s,
        "rollout_s": rollout_s,
        "ceiling": steps / (update_s + rollout_s),
        "call_s": call_s,
        "call_rate": steps / call_s,
        "compile_s": sum(compile_s.values()),
        "compile_parts_s": compile_s,
        "update_times": update_times,
        "rollout_times": rollout_times,
        "call_times": call_times,
        "cores": len(os.sched_getaffinity(0)),
    }


def markdown_table(header: tuple[str, ...], rows: list[tuple[str, ...]]) -> str:
    lines = [header, ("---",) * len(header), *rows]
    return "\n".join("| " + " | ".join(line) + " |" for line in lines)


def table(results: list[dict[str, Any]]) -> str:
    """The Markdown table of ``measure_ceiling`` results."""
    header = (
        "task",
        "members",
        "env steps / call",
        "update ms",
        "rollout ms",
        "ceiling steps/s",
        "engine call ms",
        "engine call steps/s",
        "call % of ceiling",
        "compile s",
    )
    rows = [
        (
            r["env_id"],
            str(r["members"]),
            f"{r['steps_per_call']:,}",
            f"{1e3 * r['update_s']:.1f}",
            f"{1e3 * r['rollout_s']:.1f}",
            f"{r['ceiling']:,.0f}",
            f"{1e3 * r['call_s']:.1f}",
            f"{r['call_rate']:,.0f}",
            f"{100 * r['call_rate'] / r['ceiling']:.0f}%",
            f"{r['compile_s']:.1f}",
        )
        for r in results
    ]
    return markdown_table(header, rows)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS), help="JAX tasks of the suite")
    parser.add_argument("--members", nargs="+", type=int, default=list(DEFAULT_MEMBERS), help="group sizes")
    parser.add_argument("--repeats", type=int, default=DEFAULT_REPEATS, help="timed calls of each program")
    parser.add_argument("--suite", default="paper", help="the suite whose specs are measured")
    parser.add_argument("--set", nargs="+", default=[], metavar="KEY=VALUE", help="override spec fields")
    parser.add_argument("--cores", type=int, default=None, help="pin to this many cores (default: all)")
    parser.add_argument("--json", type=Path, default=None, help="also write the results as JSON here")
    args = parser.parse_args(argv)
    if args.repeats < 1 or min(args.members) < 1:
        parser.error("--repeats and --members must be at least 1")
    from clipdecay.engines.jax.envs import is_jax_env
    from clipdecay.spec import parse_overrides

    not_jax = [env_id for env_id in args.envs if not is_jax_env(env_id)]
    if not_jax:
        parser.error(f"not JAX environments (no compiled rollout to time): {', '.join(not_jax)}")
    pin_cores(args.cores)
    overrides = parse_overrides(args.set)

    results = []
    for env_id in args.envs:
        for n in args.members:
            result = measure_ceiling(group_specs(env_id, n, overrides, args.suite), args.repeats)
            print(
                f"{env_id} x{n}: update {1e3 * result['update_s']:.1f} ms, rollout {1e3 * result['rollout_s']:.1f} ms,"
                f" ceiling {result['ceiling']:,.0f} steps/s",
                file=sys.stderr,
                flush=True,
            )
            results.append(result)
    cores = results[0]["cores"]
    print(table(results))
    print(
        f"\nceiling = env steps / (update + rollout), each the median of {args.repeats} calls of its own compiled"
        f" program on {cores} core(s); the engine call is jit(vmap(Program.update)) with its device_get."
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
