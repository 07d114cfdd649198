"""Env steps per second of the sb3 and jax engines on the same paper specs, and of a batched jax group.

For each task (``--envs``; the ``paper`` suite's spec, constant clip, seed 0, ``--timesteps`` steps,
evaluation off):

* sb3: one ``clipdecay.engines.sb3.train`` run (one torch thread, the spec's ``torch_threads``);
* jax: one ``clipdecay.engines.jax.train`` run;
* jax group (JAX environments only): one ``train_group`` of 3 schedules x ``--group-seeds`` seeds; its
  rate is the aggregate, members x steps / seconds. (A host-stepped task's group runs its members one
  after another, so its rate would be the single run's: not measured.)

Every row is also set against its ceiling (``benchmarks/roofline.py``, which owns that measurement:
``roofline.measure_ceiling`` runs here in its own fresh process, once for a single run and once for
the group's size): the jax engine's compiled update alone plus its rollout alone, on the task's real
shapes; "% of ceiling" = the row's steps/s / the ceiling steps/s of the same member count (sb3 and
single runs against the single run's ceiling, a group against the group's). A host-stepped task has
no compiled rollout to time: its rows say "-" and its parts are in the second table.

steps/s = total env steps / (wall seconds of the call - compile seconds in it), where compile is what
JAX reports of its tracing, lowering and XLA compilation (``jax.monitoring`` events
``/jax/core/compile/*``), reported beside it; every ratio is against the sb3 run of the same task. Each
measurement runs alone in a fresh process (``spawn``: no compile cache carries over; ``--cores`` pins it
to that many cores, default all: sb3 uses one torch thread, XLA as many threads as it is given).
Imports are outside every clock, as they are for the peers: before it, each process also builds one
throwaway torch optimizer, whose first construction imports ``torch._dynamo`` (``prepare_process``).

For a host-stepped task (HopperBulletEnv-v0) the parts of one rollout (n_envs x n_steps = 8192 steps)
are also measured alone: (a) the physics: the same vector env stack (``clipdecay.engines.vec_env.make_vec_env``)
stepped with random actions; (b) the update: the jax engine's jitted ``ppo.make_learn`` on one
rollout's worth of data; and the jitted policy step the host path calls once per vector step. The run's
seconds per rollout are set against their sum.

With ``--peers`` (CartPole-v1 and Acrobot-v1 only) the same run also measures sbx (one run) and
rejax 0.1.3 (one run and a vmapped group of as many seeds as the jax group has members) on the same
spec, each in its own venv made by ``benchmarks/peers.py`` (its docstring: the pins, how each spec
field maps onto each peer and what cannot be matched). A peer that cannot be installed or run gets a
row that says so and why. Making the venvs needs PyPI and minutes (``benchmarks/peers.py --setup``
makes them ahead).

    .venv/bin/python benchmarks/engine_speed.py                     # the defaults: about 15 minutes on 2 cores
    .venv/bin/python benchmarks/engine_speed.py --envs CartPole-v1 Acrobot-v1 --peers   # with sbx and rejax
    .venv/bin/python benchmarks/engine_speed.py --envs CartPole-v1 --timesteps CartPole-v1=200000
    .venv/bin/python benchmarks/engine_speed.py --timesteps CartPole-v1=2048 Acrobot-v1=4096 Pendulum-v0=2048 \\
        HopperBulletEnv-v0=2048 --group-seeds 2 --out /tmp/speed.md     # a smoke test
"""

from __future__ import annotations

import argparse
import concurrent.futures
import multiprocessing
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, NamedTuple

from clipdecay.spec import RunSpec, load_suite

sys.path.insert(0, str(Path(__file__).resolve().parent))
import peers  # noqa: E402  (benchmarks/peers.py: sbx and rejax in their own venvs)
import roofline  # noqa: E402  (benchmarks/roofline.py: the ceiling's one owner)

DEFAULT_ENVS = ("CartPole-v1", "Acrobot-v1", "Pendulum-v0", "HopperBulletEnv-v0")
# Budgets that keep the whole default benchmark near 15 minutes on 2 cores: CartPole's full 1e5 steps
# (391 updates), Acrobot 24 rollouts of 4096, Pendulum 2 rollouts of 16384, Hopper 2 rollouts of 8192.
DEFAULT_TIMESTEPS = {"CartPole-v1": 100_000, "Acrobot-v1": 98_304, "Pendulum-v0": 32_768, "HopperBulletEnv-v0": 16_384}
UPDATE_REPEATS = 3  # timed calls of the update after the compiling one (median)
POLICY_REPEATS = 100  # timed calls of the policy step after the compiling one (median)
# JAX's monitoring events of tracing, lowering to MLIR and XLA compilation (jax/_src/dispatch.py)
COMPILE_EVENTS = ("/jax/core/compile/",)


def prepare_process(cores: int | None) -> None:
    """Runs first in every measurement process, before its clock: keep it on the first ``cores`` cores
    (None: all), and pay the process's one-time torch import that a run would otherwise pay inside it.

    The first ``torch.optim`` optimizer of a process imports ``torch._dynamo`` (about 1 s here, 1.7 s
    under cProfile). Both engines build one: sb3 to train, jax to save ``model.zip`` as an SB3 model
    (``save_compiled_policy``). Like the imports of sbx and rejax, which their timings leave out, it is
    a cost of the process, not of the run: a grid's worker pays it once for all its runs.
    """
    roofline.pin_cores(cores)
    import torch

    torch.optim.Adam([torch.zeros(1, requires_grad=True)])


def time_sb3(spec: RunSpec) -> dict[str, float]:
    """One sb3 run: wall seconds and env steps."""
    from clipdecay import rundir
    from clipdecay.engines.sb3 import train

    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        train(spec, Path(out) / "run")
        wall = time.perf_counter() - started
        return {"wall": wall, "steps": rundir.read_result(Path(out) / "run")["total_timesteps"]}


def time_jax(specs: list[RunSpec]) -> dict[str, float]:
    """The jax engine on ``specs`` (one spec: ``train``; several: ``train_group``): wall seconds, the
    seconds JAX spent tracing, lowering and compiling in them (its ``/jax/core/compile/*`` monitoring
    events), and the env steps of all members."""
    import jax

    from clipdecay import rundir
    from clipdecay.engines.jax import train, train_group

    compile_seconds = [0.0]

    def on_duration(event: str, duration: float, **_: Any) -> None:
        if event.startswith(COMPILE_EVENTS):
            compile_seconds[0] += duration

    jax.monitoring.register_event_duration_secs_listener(on_duration)
    with tempfile.TemporaryDirectory() as out:
        run_dirs = [Path(out) / f"run_{index}" for index in range(len(specs))]
        started = time.perf_counter()
        if len(specs) == 1:
            train(specs[0], run_dirs[0])
        else:
            train_group(specs, run_dirs)
        wall = time.perf_counter() - started
        steps = sum(rundir.read_result(run_dir)["total_timesteps"] for run_dir in run_dirs)
    return {"wall": wall, "compile": compile_seconds[0], "steps": steps}


def time_host_parts(spec: RunSpec) -> dict[str, float]:
    """Seconds of one rollout's physics, one update and one policy step of a host-stepped spec."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from clipdecay.engines.jax import ppo
    from clipdecay.engines.jax.adapters import config_from_spec, member_of
    from clipdecay.engines.vec_env import make_vec_env

    # (a) the physics: the training vec env stack, random actions, one rollout
    env = make_vec_env(spec)
    low, high = env.action_space.low, env.action_space.high
    rng = np.random.default_rng(0)
    env.seed(spec.seed)
    obs = env.reset()
    started = time.perf_counter()
    for _ in range(spec.n_steps):
        obs, _, _, _ = env.step(rng.uniform(low, high, size=(spec.n_envs, *low.shape)).astype(np.float32))
    physics = time.perf_counter() - started
    env.close()

    # (b) the update: PPO.train's work on one filled buffer (the data's values do not change its cost)
    config = config_from_spec(spec, obs.shape[1], False, low.shape[0], low, high)
    member = member_of(spec)
    key = jax.random.PRNGKey(spec.seed)
    learner = ppo.init_learner(config, key, member.clip_range)
    shape = (spec.n_steps, spec.n_envs)
    rollout = ppo.Rollout(
        obs=jnp.asarray(rng.standard_normal((*shape, obs.shape[1])), jnp.float32),
        actions=jnp.asarray(rng.uniform(low, high, size=(*shape, low.shape[0])), jnp.float32),
        rewards=jnp.asarray(rng.standard_normal(shape), jnp.float32),
        episode_starts=jnp.zeros(shape, jnp.float32),
        values=jnp.asarray(rng.standard_normal(shape), jnp.float32),
        log_probs=jnp.asarray(rng.standard_normal(shape), jnp.float32),
        last_values=jnp.zeros(spec.n_envs, jnp.float32),
        last_dones=jnp.zeros(spec.n_envs, jnp.float32),
    )
    learn = jax.jit(ppo.make_learn(config))
    update_times = []
    for _ in range(1 + UPDATE_REPEATS):
        started = time.perf_counter()
        jax.block_until_ready(learn(learner, rollout, jnp.int32(config.rollout_size), member, key))
        update_times.append(time.perf_counter() - started)

    # the policy step the host path calls once per vector step (with its device-to-host copy)
    act = jax.jit(ppo.make_act(config))
    log_std = learner.params["params"].get("log_std")
    noise = ppo.exploration_matrices(key, log_std, spec.n_envs) if config.use_sde else None
    policy_times = []
    for step in range(1 + POLICY_REPEATS):
        started = time.perf_counter()
        jax.device_get(act(learner.params, obs, noise, jax.random.fold_in(key, step)))
        policy_times.append(time.perf_counter() - started)
    return {
        "physics": physics,
        "update": statistics.median(update_times[1:]),
        "policy_step": statistics.median(policy_times[1:]),
    }


class Timing(NamedTuple):
    """One engine's run: env steps, wall seconds of the call, and the compile seconds in it."""

    steps: int
    first: float
    compile: float

    @property
    def rate(self) -> float:
        """Env steps per second without the compile."""
        return self.steps / (self.first - self.compile)


def measure(cores: int | None, function: Any, *args: Any) -> dict[str, Any]:
    """``function(*args)`` alone in a fresh spawned process pinned to ``cores`` cores."""
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
        1, mp_context=context, initializer=prepare_process, initargs=(cores,)
    ) as pool:
        return pool.submit(function, *args).result()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS), help="tasks of the paper suite")
    parser.add_argument("--timesteps", nargs="+", default=[], metavar="ENV=STEPS",
                        help=f"budget per run, per task (defaults: {DEFAULT_TIMESTEPS})")  # fmt: skip
    parser.add_argument("--group-seeds", type=int, default=10, help="seeds per schedule in the jax group")
    parser.add_argument("--cores", type=int, default=None, help="pin each measurement to this many cores")
    parser.add_argument("--ceiling-repeats", type=int, default=roofline.DEFAULT_REPEATS,
                        help="timed calls of each program of the ceiling (benchmarks/roofline.py)")  # fmt: skip
    parser.add_argument("--peers", action="store_true",
                        help=f"also sbx and rejax on {', '.join(peers.PEER_ENVS)} (own venvs; network)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/engine-speed.md"), help="the Markdown table")
    args = parser.parse_args()
    # imported here, not at the top: each measurement's spawned process imports this module, and must
    # pin its cores (prepare_process) before anything starts JAX's backend (roofline.pin_cores)
    from clipdecay.engines.jax.envs import is_jax_env

    budgets = dict(DEFAULT_TIMESTEPS)
    for pair in args.timesteps:
        env_id, _, steps = pair.partition("=")
        budgets[env_id] = int(steps)

    suite = load_suite("paper")
    rows: list[tuple[str, ...]] = []
    host_rows: list[tuple[str, ...]] = []
    ceiling_rows: list[dict[str, Any]] = []
    unavailable: list[tuple[str, str, str]] = []  # (task, peer, why)
    peer_versions: dict[str, dict[str, str]] = {}
    for env_id in args.envs:
        overrides = {"total_timesteps": budgets[env_id], "eval_freq": 0}
        spec = suite.spec(env_id, "constant", 0, overrides)
        jax_spec = suite.spec(env_id, "constant", 0, overrides, engine="jax")
        rollouts = -(-spec.total_timesteps // (spec.n_steps * spec.n_envs))

        result = measure(args.cores, time_sb3, spec)
        timings = {"sb3": Timing(result["steps"], result["wall"], 0.0)}
        members = {"jax": [jax_spec]}
        sizes = {"sb3": 1, "jax": 1}  # the member count of each row, whose ceiling it is set against
        if is_jax_env(env_id):  # a host-stepped task's group would run its members one after another
            group = roofline.group_specs(env_id, len(suite.schedules) * args.group_seeds, overrides)
            members[f"jax group of {len(group)}"] = group
            sizes[f"jax group of {len(group)}"] = len(group)
        for name, specs in members.items():
            result = measure(args.cores, time_jax, specs)
            timings[name] = Timing(result["steps"], result["wall"], result["compile"])
        if args.peers and env_id in peers.PEER_ENVS:
            group_size = len(members[f"jax group of {len(group)}"]) if is_jax_env(env_id) else 0
            for result in peers.rows_for(env_id, spec, group_size, args.cores):
                name = peers.row_name(result)
                sizes[name] = result["members"]
                if "error" in result:
                    unavailable.append((env_id, name, result["error"]))
                    continue
                # rejax compiles ahead of time (seconds exclude it), sbx inside learn (JAX's events)
                wall = result["seconds"] + (result["compile"] if result["peer"] == "rejax" else 0.0)
                timings[name] = Timing(result["steps"], wall, result["compile"])
                peer_versions[name] = result.get("versions", {})
        ceilings: dict[int, float] = {}
        if is_jax_env(env_id):
            for size in sorted(set(sizes.values())):
                specs = members["jax"] if size == 1 else members[f"jax group of {size}"]
                ceiling = measure(args.cores, roofline.measure_ceiling, specs, args.ceiling_repeats)
                ceilings[size] = ceiling["ceiling"]
                ceiling_rows.append(ceiling)
                print(f"{env_id} ceiling x{size}: {ceiling['ceiling']:,.0f} steps/s", flush=True)
        if not is_jax_env(env_id):
            parts = measure(args.cores, time_host_parts, jax_spec)
            per_rollout = (timings["jax"].first - timings["jax"].compile) / rollouts
            policy = parts["policy_step"] * spec.n_steps
            host_rows.append(
                (
                    env_id,
                    f"{parts['physics']:.2f}",
                    f"{parts['update']:.2f}",
                    f"{policy:.2f}",
                    f"{parts['physics'] + parts['update']:.2f}",
                    f"{per_rollout:.2f}",
                    f"{(parts['physics'] + parts['update']) / per_rollout:.2f}",
                    f"{(parts['physics'] + parts['update'] + policy) / per_rollout:.2f}",
                    f"{timings['sb3'].first / rollouts:.2f}",
                )
            )
        for name, timing in timings.items():
            print(f"{env_id} {name}: {timing}", flush=True)
            ceiling = ceilings.get(sizes[name])
            rows.append(
                (
                    env_id,
                    name,
                    f"{timing.steps:,}",
                    f"{timing.first:.1f}",
                    f"{timing.compile:.1f}" if name != "sb3" else "-",
                    f"{timing.rate:,.0f}",
                    f"{timing.rate / timings['sb3'].rate:.2f}",
                    "-" if ceiling is None else f"{ceiling:,.0f}",
                    "-" if ceiling is None else f"{100 * timing.rate / ceiling:.0f}%",
                )
            )

        for task, name, why in unavailable:
            if task == env_id:
                rows.append((env_id, name, "-", "-", "-", "unavailable", "-", "-", "-"))

    header = (
        "task",
        "engine",
        "env steps",
        "wall s",
        "compile s",
        "steps/s",
        "x sb3",
        "ceiling steps/s",
        "% of ceiling",
    )
    markdown = "# Engine speed: env steps per second\n\n" + markdown_table(header, rows)
    if ceiling_rows:
        markdown += "\n\nThe ceilings (benchmarks/roofline.py, each alone in a fresh process):\n\n" + roofline.table(
            ceiling_rows
        )
    if host_rows:
        host_header = (
            "task",
            "physics s",
            "update s",
            "policy steps s",
            "physics + update s",
            "jax run s/rollout",
            "(physics + update) / run",
            "(all three) / run",
            "sb3 run s/rollout",
        )
        markdown += "\n\nOne rollout of a host-stepped task, its parts alone (seconds):\n\n" + markdown_table(
            host_header, host_rows
        )
    if peer_versions:
        markdown += "\n\nPeers' versions (each in its own venv, benchmarks/peers.py):\n\n" + "\n".join(
            f"- {name}: " + ", ".join(f"{k} {v}" for k, v in versions.items())
            for name, versions in peer_versions.items()
        )
    if unavailable:
        markdown += "\n\nPeers not measured, and why:\n\n" + "\n".join(
            f"- {task}, {name}: {why}" for task, name, why in unavailable
        )
    cores = "all cores" if args.cores is None else f"{args.cores} core(s)"
    markdown += (
        f"\n\nsteps/s = env steps / (wall - compile); compile = JAX's tracing, lowering and XLA compilation "
        f"seconds in the call; each measurement alone in a fresh process on {cores}, its imports "
        f"(torch's first optimizer included) before its clock. Machine: {roofline.describe_machine()}.\n"
    )
    print("\n" + markdown)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(markdown)
    print(f"written: {args.out}")


markdown_table = roofline.markdown_table


if __name__ == "__main__":
    main()
