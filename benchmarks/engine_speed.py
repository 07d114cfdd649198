"""Env steps per second of the sb3 and jax engines on the same paper specs, and of a batched jax group.

For each task (``--envs``; the ``paper`` suite's spec, constant clip, seed 0, ``--timesteps`` steps,
evaluation off):

* sb3: one ``clipdecay.engines.sb3.train`` run (one torch thread, the spec's ``torch_threads``);
* jax: one ``clipdecay.engines.jax.train`` run;
* jax group (JAX environments only): one ``train_group`` of 3 schedules x ``--group-seeds`` seeds; its
  rate is the aggregate, members x steps / seconds. (A host-stepped task's group is measured by
  ``benchmarks/host_group.py``.)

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

``--rounds N`` measures all of it N times, task after task within each round, with each task's
ceilings after its rows in odd rounds and before them in even ones. Every ratio (x sb3, x rejax, % of
ceiling) is taken within a round, between measurements made minutes apart, and the table gives the
median over rounds with the range; each jax row's ratios to its ceiling and to rejax are also listed
round by round (``round_lines``). A machine's speed can move by tens of percent within minutes, so
one round says little: docs/performance.md reads the rounds.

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
    .venv/bin/python benchmarks/engine_speed.py --envs CartPole-v1 Acrobot-v1 Pendulum-v0 --cores 1 \
        --timesteps Pendulum-v0=163840 --peers --rounds 5      # one core, 5 rounds: about 100 minutes
    .venv/bin/python benchmarks/engine_speed.py --envs Acrobot-v1 --cores 1 --timesteps Acrobot-v1=1000000 \
        --peers --group-seeds 0 --skip sb3 sbx --rounds 5      # single runs at the paper's budget, with rejax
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


class TaskRound(NamedTuple):
    """One round of one task: every row's timing, and the ceilings measured beside them."""

    timings: dict[str, Timing]  # row name -> its run
    kinds: dict[str, str]  # row name -> "sb3", "jax", "sbx" or "rejax"
    sizes: dict[str, int]  # row name -> its member count, whose ceiling it is set against
    ceilings: dict[int, dict[str, Any]]  # member count -> roofline.measure_ceiling's result
    host_parts: dict[str, float] | None  # a host-stepped task's parts of one rollout (time_host_parts)
    unavailable: dict[str, str]  # peer row name -> why it was not measured
    peer_versions: dict[str, dict[str, str]]


def measure(cores: int | None, function: Any, *args: Any) -> dict[str, Any]:
    """``function(*args)`` alone in a fresh spawned process pinned to ``cores`` cores."""
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(
        1, mp_context=context, initializer=prepare_process, initargs=(cores,)
    ) as pool:
        return pool.submit(function, *args).result()


def spread(values: list[float], digits: str, unit: str = "") -> str:
    """The median of ``values``, with their range over rounds when there is more than one.
    ``spread([0.9, 0.8, 1.0], ".2f") == "0.90 (0.80-1.00)"``, ``spread([88.0], ".0f", "%") == "88%"``."""
    median = format(statistics.median(values), digits) + unit
    return median if len(values) == 1 else f"{median} ({min(values):{digits}}-{max(values):{digits}}{unit})"


def measure_task(env_id: str, suite: Any, steps: int, args: argparse.Namespace, ceilings_first: bool) -> TaskRound:
    """One round of ``env_id``: sb3, jax, the jax group and the peers, each in its own process, and the
    ceilings of their member counts, measured before the rows when ``ceilings_first``, else after."""
    from clipdecay.engines.jax.envs import is_jax_env

    overrides = {"total_timesteps": steps, "eval_freq": 0}
    spec = suite.spec(env_id, "constant", 0, overrides)
    jax_spec = suite.spec(env_id, "constant", 0, overrides, engine="jax")
    # a host-stepped task's group: benchmarks/host_group.py
    with_group = is_jax_env(env_id) and args.group_seeds > 0
    group = roofline.group_specs(env_id, len(suite.schedules) * args.group_seeds, overrides) if with_group else []
    members = {"jax": [jax_spec], **({f"jax group of {len(group)}": group} if group else {})}
    task = TaskRound({}, {}, {}, {}, None, {}, {})

    def measure_ceilings() -> None:
        for specs in members.values() if is_jax_env(env_id) else ():
            ceiling = measure(args.cores, roofline.measure_ceiling, specs, args.ceiling_repeats)
            task.ceilings[len(specs)] = ceiling
            print(f"{env_id} ceiling x{len(specs)}: {ceiling['ceiling']:,.0f} steps/s", flush=True)

    if ceilings_first:
        measure_ceilings()
    if "sb3" not in args.skip:
        result = measure(args.cores, time_sb3, spec)
        task.timings["sb3"] = Timing(result["steps"], result["wall"], 0.0)
        task.kinds["sb3"], task.sizes["sb3"] = "sb3", 1
    for name, specs in members.items():
        result = measure(args.cores, time_jax, specs)
        task.timings[name], task.kinds[name], task.sizes[name] = (
            Timing(result["steps"], result["wall"], result["compile"]), "jax", len(specs))
    if args.peers and env_id in peers.PEER_ENVS:
        for result in peers.rows_for(env_id, spec, len(group), args.cores, skip=args.skip):
            name = peers.row_name(result)
            task.kinds[name], task.sizes[name] = result["peer"], result["members"]
            if "error" in result:
                task.unavailable[name] = result["error"]
                continue
            # rejax compiles ahead of time (seconds exclude it), sbx inside learn (JAX's events)
            wall = result["seconds"] + (result["compile"] if result["peer"] == "rejax" else 0.0)
            task.timings[name] = Timing(result["steps"], wall, result["compile"])
            task.peer_versions[name] = result.get("versions", {})
    if not ceilings_first:
        measure_ceilings()
    if not is_jax_env(env_id):
        task = task._replace(host_parts=measure(args.cores, time_host_parts, jax_spec))
    for name, timing in task.timings.items():
        print(f"{env_id} {name}: {timing}", flush=True)
    return task


def row_ratios(rounds: list[TaskRound], name: str) -> dict[str, list[float]]:
    """Row ``name``'s ratios, one per round in which it and its reference were measured: "sb3" (x the
    sb3 run), "ceiling" (of the ceiling of its member count), "rejax" (x rejax at its member count;
    jax rows only)."""
    ratios: dict[str, list[float]] = {"sb3": [], "ceiling": [], "rejax": []}
    for task in rounds:
        if name not in task.timings:
            continue
        rate, size = task.timings[name].rate, task.sizes[name]
        if "sb3" in task.timings:
            ratios["sb3"].append(rate / task.timings["sb3"].rate)
        if size in task.ceilings:
            ratios["ceiling"].append(rate / task.ceilings[size]["ceiling"])
        rejax = [other for other, kind in task.kinds.items() if kind == "rejax" and task.sizes[other] == size]
        if task.kinds[name] == "jax" and rejax and rejax[0] in task.timings:
            ratios["rejax"].append(rate / task.timings[rejax[0]].rate)
    return ratios


def round_lines(env_id: str, rounds: list[TaskRound]) -> list[str]:
    """The jax rows of ``env_id``: each one's share of its ceiling and its ratio to rejax, round by round."""
    lines = []
    for name, kind in rounds[0].kinds.items():
        if kind != "jax":
            continue
        ratios = row_ratios(rounds, name)
        if ratios["ceiling"]:
            shown = ", ".join(f"{100 * value:.0f}%" for value in ratios["ceiling"])
            lines.append(f"- {env_id}, {name}, of its ceiling: {shown}")
        if ratios["rejax"]:
            shown = ", ".join(f"{value:.2f}x" for value in ratios["rejax"])
            lines.append(f"- {env_id}, {name}, x rejax (same members): {shown}")
    return lines


def report(by_task: dict[str, list[TaskRound]], suite: Any, budgets: dict[str, int], args: argparse.Namespace) -> str:
    """The Markdown of the rounds measured so far (every task has as many)."""
    done = len(next(iter(by_task.values())))
    rounds_of = "" if done == args.rounds else f" ({done} of {args.rounds} rounds so far)"
    rows: list[tuple[str, ...]] = []
    host_rows: list[tuple[str, ...]] = []
    by_round: list[str] = []
    for env_id, rounds in by_task.items():
        spec = suite.spec(env_id, "constant", 0, {"total_timesteps": budgets[env_id]})
        n_rollouts = -(-spec.total_timesteps // (spec.n_steps * spec.n_envs))
        for name in rounds[0].kinds:
            timings = [task.timings[name] for task in rounds if name in task.timings]
            if not timings:
                rows.append((env_id, name, "-", "-", "-", "unavailable", "-", "-", "-", "-"))
                continue
            ratios = row_ratios(rounds, name)
            ceilings = [
                task.ceilings[task.sizes[name]]["ceiling"] for task in rounds if task.sizes[name] in task.ceilings
            ]
            rows.append(
                (
                    env_id,
                    name,
                    f"{timings[0].steps:,}",
                    spread([t.first for t in timings], ".1f"),
                    spread([t.compile for t in timings], ".1f") if name != "sb3" else "-",
                    spread([t.rate for t in timings], ",.0f"),
                    spread(ratios["sb3"], ".2f") if ratios["sb3"] else "-",
                    spread(ratios["rejax"], ".2f") if ratios["rejax"] else "-",
                    spread(ceilings, ",.0f") if ceilings else "-",
                    spread([100 * r for r in ratios["ceiling"]], ".0f", "%") if ratios["ceiling"] else "-",
                )
            )
        if rounds[0].host_parts is not None:
            per_rollout = [(task.timings["jax"].first - task.timings["jax"].compile) / n_rollouts for task in rounds]
            physics = [task.host_parts["physics"] for task in rounds]
            update = [task.host_parts["update"] for task in rounds]
            policy = [task.host_parts["policy_step"] * spec.n_steps for task in rounds]
            both = [p + u for p, u in zip(physics, update)]
            host_rows.append(
                (
                    env_id,
                    spread(physics, ".2f"),
                    spread(update, ".2f"),
                    spread(policy, ".2f"),
                    spread(both, ".2f"),
                    spread(per_rollout, ".2f"),
                    spread([b / r for b, r in zip(both, per_rollout)], ".2f"),
                    spread([(b + p) / r for b, p, r in zip(both, policy, per_rollout)], ".2f"),
                    spread([task.timings["sb3"].first / n_rollouts for task in rounds], ".2f")
                    if "sb3" in rounds[0].timings
                    else "-",
                )
            )
        by_round += round_lines(env_id, rounds)

    header = (
        "task",
        "engine",
        "env steps",
        "wall s",
        "compile s",
        "steps/s",
        "x sb3",
        "x rejax (same members)",
        "ceiling steps/s",
        "% of ceiling",
    )
    rounds_note = "" if done == 1 else (
        f"Each cell is the median of {done} rounds, with their range in brackets; a ratio is taken within "
        "each round, then its median over rounds.\n\n"
    )
    markdown = f"# Engine speed: env steps per second{rounds_of}\n\n" + rounds_note + markdown_table(header, rows)
    if by_round and done > 1:
        markdown += "\n\nThe jax rows' ratios, round by round:\n\n" + "\n".join(by_round)
    for index in range(done):
        ceiling_rows = [c for rounds in by_task.values() for c in rounds[index].ceilings.values()]
        if ceiling_rows:
            order = "before" if index % 2 == 1 else "after"
            markdown += (
                f"\n\nThe ceilings of round {index + 1}, measured {order} its rows (benchmarks/roofline.py, each "
                "alone in a fresh process):\n\n" + roofline.table(ceiling_rows)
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
    peer_versions = {
        name: versions
        for rounds in by_task.values()
        for task in rounds
        for name, versions in task.peer_versions.items()
    }
    if peer_versions:
        markdown += "\n\nPeers' versions (each in its own venv, benchmarks/peers.py):\n\n" + "\n".join(
            f"- {name}: " + ", ".join(f"{k} {v}" for k, v in versions.items())
            for name, versions in peer_versions.items()
        )
    unavailable = {(env_id, name): why for env_id, rounds in by_task.items() for task in rounds
                   for name, why in task.unavailable.items()}  # fmt: skip
    if unavailable:
        markdown += "\n\nPeers not measured (in some round or all), and why:\n\n" + "\n".join(
            f"- {task}, {name}: {why}" for (task, name), why in unavailable.items()
        )
    cores = "all cores" if args.cores is None else f"{args.cores} core(s)"
    markdown += (
        f"\n\nsteps/s = env steps / (wall - compile); compile = JAX's tracing, lowering and XLA compilation "
        f"seconds in the call; each measurement alone in a fresh process on {cores}, its imports "
        f"(torch's first optimizer included) before its clock. Machine: {roofline.describe_machine()}.\n"
    )
    return markdown


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS), help="tasks of the paper suite")
    parser.add_argument("--timesteps", nargs="+", default=[], metavar="ENV=STEPS",
                        help=f"budget per run, per task (defaults: {DEFAULT_TIMESTEPS})")  # fmt: skip
    parser.add_argument("--group-seeds", type=int, default=10,
                        help="seeds per schedule in the jax group and rejax's (0: no groups)")  # fmt: skip
    parser.add_argument("--skip", nargs="+", default=[], choices=("sb3", "sbx", "rejax"),
                        help="rows not to measure (a long budget's single runs without the slow engines)")  # fmt: skip
    parser.add_argument("--cores", type=int, default=None, help="pin each measurement to this many cores")
    parser.add_argument("--ceiling-repeats", type=int, default=roofline.DEFAULT_REPEATS,
                        help="timed calls of each program of the ceiling (benchmarks/roofline.py)")  # fmt: skip
    parser.add_argument("--rounds", type=int, default=1,
                        help="measure every task's rows and ceilings this many times, rows first then ceilings "
                             "first by turns; ratios are taken within a round")  # fmt: skip
    parser.add_argument("--peers", action="store_true",
                        help=f"also sbx and rejax on {', '.join(peers.PEER_ENVS)} (own venvs; network)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/engine-speed.md"), help="the Markdown table")
    args = parser.parse_args()
    if args.rounds < 1 or args.group_seeds < 0:
        parser.error(f"--rounds must be at least 1 and --group-seeds at least 0, got {args.rounds}, {args.group_seeds}")
    budgets = dict(DEFAULT_TIMESTEPS)
    for pair in args.timesteps:
        env_id, _, steps = pair.partition("=")
        budgets[env_id] = int(steps)

    suite = load_suite("paper")
    by_task: dict[str, list[TaskRound]] = {env_id: [] for env_id in args.envs}
    for index in range(args.rounds):
        for env_id in args.envs:
            print(f"round {index + 1} of {args.rounds}: {env_id}", flush=True)
            by_task[env_id].append(measure_task(env_id, suite, budgets[env_id], args, ceilings_first=index % 2 == 1))
        markdown = report(by_task, suite, budgets, args)  # written after every round: a stopped run keeps them
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(markdown)
    print("\n" + markdown)
    print(f"written: {args.out}")


markdown_table = roofline.markdown_table


if __name__ == "__main__":
    main()
