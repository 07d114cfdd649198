"""The jax engine's ceiling per spec: its compiled update alone and its rollout alone, on real shapes.

For each task (``--envs``; the ``paper`` suite's spec, or ``--suite``) and each group size
(``--members``; 1 is a single run, 30 is the runner's group of 3 schedules x 10 seeds), three
programs are built from the engine's own functions and timed apart, each compiled ahead of time and
then called ``--repeats`` times (the median is reported). Each runs K updates' worth of its part in
one call, as the engine does (K from ``driver.default_updates_per_call`` for the spec's budget), so
that none of the three pays a call's dispatch per update; every time is reported per update (call
seconds / K):

* **update**: ``jit(vmap(scan K x ppo.make_learn(config)))``, PPO.train on one filled buffer per
  member (GAE, ``n_epochs`` x ``n_minibatches`` Adam steps of both MLPs), K times in a ``lax.scan``
  that carries the learner, on a rollout of random data of the real shapes and dtypes (the cost of
  these fixed-shape matmuls does not depend on the values);
* **rollout**: the env step with acting, ``n_steps`` x ``n_envs`` per member, K times:
  ``jit(vmap(scan K x ppo.make_rollout(config, env)))``, the engine's own rollout function (the one
  its update calls), i.e. its ``lax.scan`` of ``act`` + ``vmap(env.step)`` + Monitor + VecNormalize +
  time-limit bootstrap, then ``V(last obs)``; every output is stacked and waited for, so XLA can drop
  none of it;
* **engine call**: ``jit(vmap(Program.chunk))`` as the engine's driver compiles it, K updates per call
  (evaluation off), with the device-to-host copy of its outputs that the driver makes
  (``jax.device_get``), but no files and no Python loop.

    ceiling steps/s = members x n_steps x n_envs / (update seconds + rollout seconds), per update

Rollout and update run one after the other on one thread, so the engine call can reach the ceiling
only by doing nothing else; above 100% is timing noise.

"call % of ceiling" is the engine call's rate against it: what fusing rollout and update into one
program, K at a time, costs or saves. ``benchmarks/engine_speed.py`` sets whole engine runs against
the same ceiling (``measure_ceiling`` here is the one place it is measured).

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
from pathlib import Path
from typing import Any, NamedTuple

DEFAULT_ENVS = ("CartPole-v1", "Acrobot-v1", "Pendulum-v0")
DEFAULT_MEMBERS = (1, 30)
DEFAULT_REPEATS = 5


def describe_machine() -> str:
    """The CPU the figures were measured on: its model, the cores this process may use, and its widest
    vector instructions: figures from different machines are not comparable (docs/performance.md has
    the same benchmark on two of them)."""
    cpuinfo = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    fields = {key.strip(): value.strip() for key, _, value in (line.partition(":") for line in cpuinfo.splitlines())}
    model = fields.get("model name", "unknown CPU")
    flags = fields.get("flags", "").split()
    vector = next((name for name in ("avx512f", "avx2", "avx") if name in flags), "no AVX")
    return f"{model}, {len(os.sched_getaffinity(0))} cores usable, {vector.upper()}"


def pin_cores(cores: int | None) -> None:
    """Keep this process, every thread of it, on its first ``cores`` cores (None: leave it as it is).

    Call it before the JAX backend starts (importing ``clipdecay.engines.jax.envs`` starts it): XLA's
    CPU client sizes its thread pools from the cores the process may run on when it is made, so a
    process pinned later keeps a pool sized for every core, time-sharing the one it is left (two
    ``tf_XLAEigen`` and two ``llvm-worker`` threads on one core, against one each when pinned first;
    benchmarks/measured/engine-speed-one-core-epyc.md). A late call is refused rather than measured.

    Every thread, because ``os.sched_setaffinity(0, ...)`` sets the calling thread's mask only: threads
    that exist already (torch's, say) keep theirs, and only threads made later inherit it.
    """
    if cores is None:
        return
    if "jax" in sys.modules:
        from jax._src import xla_bridge  # no public API says whether the backends exist yet

        if xla_bridge.backends_are_initialized():
            raise RuntimeError(
                f"pin_cores({cores}) after the JAX backend started: XLA's thread pools are already sized for"
                f" {len(os.sched_getaffinity(0))} cores. Pin first, then import clipdecay.engines.jax."
            )
    keep = set(sorted(os.sched_getaffinity(0))[:cores])
    for thread in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(thread), keep)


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


class EngineInputs(NamedTuple):
    """What the engine's compiled call of a group is built from (``engine_inputs``)."""

    env: Any  # the task's JAX environment
    config: Any  # ppo.Config of the group's spec
    members: Any  # the members' schedules and budgets, stacked
    k: int  # updates per compiled call (driver.default_updates_per_call)
    program: Any  # ppo.make_train's Program
    runners: Any  # each member's initial state, stacked
    eval_keys: Any
    plans: Any  # update_plans of one call of K updates, evaluation off


def engine_inputs(specs: list[Any]) -> EngineInputs:
    """The engine's inputs for the group ``specs``, as its driver makes them: each member's initial
    state from ``jit(Program.init)`` of that member alone (a vmapped init can deadlock jaxlib 0.10's
    batched QR: docs/jax_engine.md, "The hang")."""
    import jax
    import jax.numpy as jnp

    from clipdecay.engines.jax import ppo
    from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
    from clipdecay.engines.jax.driver import default_updates_per_call, update_plans
    from clipdecay.engines.jax.envs import make_jax_env

    spec = specs[0]
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    k = default_updates_per_call(config, len(specs), config.n_updates(spec.total_timesteps))
    program = ppo.make_train(config, env, spec.eval_episodes)
    init = jax.jit(program.init)
    return EngineInputs(
        env=env,
        config=config,
        members=stack([member_of(s) for s in specs]),
        k=k,
        program=program,
        runners=stack([init(member_of(s)) for s in specs]),
        eval_keys=jnp.stack([eval_key(s) for s in specs]),
        plans=update_plans(0, k, k, config.n_steps, 0, 0),
    )


def stack(items: list[Any]) -> Any:
    """Pytrees stacked leaf by leaf along a new leading (member) axis."""
    import jax
    import jax.numpy as jnp

    return jax.tree.map(lambda *xs: jnp.stack(xs), *items)


def measure_ceiling(specs: list[Any], repeats: int = DEFAULT_REPEATS) -> dict[str, Any]:
    """Update alone, rollout alone and the engine's whole compiled call for the group ``specs``
    (members of one task that differ in seed and schedule only); seconds are medians per call.

    Returns a JSON-able dict: ``env_id``, ``members``, ``steps_per_call`` (env steps of all members in
    one rollout), ``update_s``, ``rollout_s`` (per update), ``ceiling`` (steps/s), ``call_s`` (per
    update), ``call_rate``, ``updates_per_call`` (K, of all three programs),
    ``compile_s`` (the three programs' ahead-of-time lowering and compilation; ``compile_parts_s``
    each) and the raw ``*_times``.
    """
    import jax
    import jax.numpy as jnp
    import numpy as np

    from clipdecay.engines.jax import ppo
    from clipdecay.engines.jax.adapters import member_of

    spec = specs[0]
    n = len(specs)
    inputs = engine_inputs(specs)
    env, config, members, k, runners = inputs.env, inputs.config, inputs.members, inputs.k, inputs.runners
    compile_s: dict[str, float] = {}

    def compiled(name: str, function: Any, *args: Any, in_axes: Any = 0) -> Any:
        started = time.perf_counter()
        executable = jax.jit(jax.vmap(function, in_axes=in_axes)).lower(*args).compile()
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
    learn = ppo.make_learn(config)

    def learn_k(learner: Any, buffer: Any, timesteps: Any, member: Any, key: Any) -> Any:
        def one_update(learner: Any, index: Any) -> Any:
            return learn(learner, buffer, timesteps, member, jax.random.fold_in(key, index))

        return jax.lax.scan(one_update, learner, jnp.arange(k))

    learn_many = compiled("update", learn_k, learners, rollout, num_timesteps, members, keys)
    state = {"learner": learners}

    def call_learn() -> None:
        state["learner"], info = learn_many(state["learner"], rollout, num_timesteps, members, keys)
        jax.block_until_ready((state["learner"], info))

    call_learn()  # the first call allocates; not timed
    update_times = [seconds / k for seconds in _timed(call_learn, repeats)]

    # --- the rollout alone: the engine's own rollout function -----------------------------------
    noise_keys, rollout_keys = (jax.random.split(jax.random.PRNGKey(seed), n) for seed in (2, 3))
    collect = ppo.make_rollout(config, env)

    def rollout_k(runner: Any, noise_key: Any, rollout_key: Any) -> Any:
        def one_rollout(runner: Any, index: Any) -> Any:
            runner, *out = collect(runner, jax.random.fold_in(noise_key, index), jax.random.fold_in(rollout_key, index))
            return runner, out

        return jax.lax.scan(one_rollout, runner, jnp.arange(k))

    rollout_many = compiled("rollout", rollout_k, runners, noise_keys, rollout_keys)
    state["runner"] = runners

    def call_rollout() -> None:
        state["runner"], out = rollout_many(state["runner"], noise_keys, rollout_keys)
        jax.block_until_ready((state["runner"], out))

    call_rollout()
    rollout_times = [seconds / k for seconds in _timed(call_rollout, repeats)]

    # --- the engine's compiled call as its driver makes it (with the copy of its outputs) ----------
    eval_keys, plans = inputs.eval_keys, inputs.plans
    engine_chunk = compiled("call", inputs.program.chunk, runners, members, eval_keys, plans, in_axes=(0, 0, 0, None))
    state["runner"] = runners

    def call_engine() -> None:
        state["runner"], out = engine_chunk(state["runner"], members, eval_keys, plans)
        jax.device_get(out)

    call_engine()
    call_times = [seconds / k for seconds in _timed(call_engine, repeats)]  # per update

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
        "updates_per_call": k,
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
    pin_cores(args.cores)  # before the import below starts JAX's backend
    from clipdecay.engines.jax.envs import is_jax_env
    from clipdecay.spec import parse_overrides

    not_jax = [env_id for env_id in args.envs if not is_jax_env(env_id)]
    if not_jax:
        parser.error(f"not JAX environments (no compiled rollout to time): {', '.join(not_jax)}")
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
        f" program of K updates' worth (a lax.scan), per update, on {cores} core(s); the engine call is"
        " jit(vmap(Program.chunk)) of K updates with its device_get, per update."
    )
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
