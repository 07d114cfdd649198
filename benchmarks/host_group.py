"""Env steps per second of host-stepped runs on one core: an sb3 run, a jax run, and a jax group.

The spec is the ``mujoco`` suite's (CleanRL's recipe), ``--env`` (default Hopper-v5), constant clip,
``--timesteps`` steps per member, evaluation as the suite has it (5 episodes every 25,000 steps, so the
default 51,200 steps hold two evaluations). Rows, each a whole ``train`` / ``train_group`` call alone in
a fresh spawned process pinned to the first core, compiling included:

* sb3: ``clipdecay.engines.sb3.train``, seed 0, with SB3's value loss (``value_clip_loss: clipped``,
  the one SB3 has; the suite's is CleanRL's max of the clipped and unclipped losses);
* jax: ``clipdecay.engines.jax.train``, seed 0;
* jax group: ``clipdecay.engines.jax.train_group`` of ``--members`` seeds (0, 1, ...), as the runner
  groups a task's runs: one vmapped policy call per env step and one vmapped update for all members;
* cleanrl (with ``--cleanrl PYTHON SCRIPT``): CleanRL's ``ppo_continuous_action.py`` run by that
  interpreter, ``--total-timesteps`` the same, seed 1, ``--no-cuda``, in a temporary directory,
  pinned to the first core with one torch thread (``OMP_NUM_THREADS=1``, as the sb3 engine's
  ``torch_threads: 1``). CleanRL pins gymnasium 0.29.1, which has no v5 tasks: it runs the ``-v4`` of
  ``--env``. It has no periodic evaluation, and trains ``total // 2048`` rollouts.

steps/s = members x env steps / wall seconds. Our rows' clocks hold the engine's import (jax's, for
the jax rows; torch is imported before), the compiling and the whole training with its evaluations;
CleanRL's clock is its whole process, imports included. Every ratio is taken within a round (``--rounds``), and
the table gives the median over rounds with the range. "1M-step run" is 1,000,000 / (steps/s of one
member), in minutes: an extrapolation of the measured rate, whose wall includes compiling and set-up
(a 1M-step run pays them once, so the figure errs on the slow side).

    .venv/bin/python benchmarks/host_group.py --rounds 3 --out benchmarks/measured/host-group-epyc.md
"""

from __future__ import annotations

import argparse
import datetime
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import engine_speed  # noqa: E402  (measure: a fresh pinned process with the same clock rules; spread)
import roofline  # noqa: E402  (benchmarks/roofline.py: describe_machine)


def time_run(engine: str, env_id: str, timesteps: int, members: int) -> dict[str, float]:
    """Wall seconds of one ``train`` (members 1) or ``train_group`` call, and the env steps it made."""
    from clipdecay import rundir
    from clipdecay.engines import get_train, get_train_group
    from clipdecay.spec import load_suite

    suite = load_suite("mujoco")
    # SB3's PPO has one value loss, the clipped prediction's; the suite's (CleanRL's max) costs the same
    overrides = {"total_timesteps": timesteps, **({"value_clip_loss": "clipped"} if engine == "sb3" else {})}
    specs = [suite.spec(env_id, "constant", seed, overrides, engine=engine) for seed in range(members)]
    with tempfile.TemporaryDirectory() as out:
        dirs = [Path(out) / str(seed) for seed in range(members)]
        started = time.perf_counter()
        if members == 1:
            get_train(engine)(specs[0], dirs[0])
        else:
            get_train_group(engine)(specs, dirs)
        wall = time.perf_counter() - started
        steps = sum(rundir.read_result(d)["total_timesteps"] for d in dirs)
    return {"wall": wall, "steps": steps, "members": members}


def time_cleanrl(python: str, script: str, env_id: str, timesteps: int) -> dict[str, float]:
    """Wall seconds of CleanRL's script, whole process, on the first core."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    env.pop("PYTHONPATH", None)
    command = ["taskset", "-c", str(min(os.sched_getaffinity(0))), python, str(Path(script).resolve())]
    command += ["--env-id", env_id.rsplit("-", 1)[0] + "-v4", "--total-timesteps", str(timesteps)]
    command += ["--seed", "1", "--no-cuda"]
    with tempfile.TemporaryDirectory() as out:
        started = time.perf_counter()
        subprocess.run(command, cwd=out, env=env, check=True, capture_output=True)
        wall = time.perf_counter() - started
    return {"wall": wall, "steps": timesteps // 2048 * 2048, "members": 1}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Hopper-v5")
    parser.add_argument("--timesteps", type=int, default=51_200)
    parser.add_argument("--members", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--out", type=Path, help="also write the table to this Markdown file")
    parser.add_argument("--cleanrl", nargs=2, metavar=("PYTHON", "SCRIPT"), help="also time CleanRL's script")
    args = parser.parse_args()
    rows = {"sb3": ("sb3", 1), "jax": ("jax", 1), f"jax group of {args.members}": ("jax", args.members)}
    if args.cleanrl:
        rows["cleanrl"] = ("cleanrl", 1)
    results: dict[str, list[dict[str, float]]] = {name: [] for name in rows}
    for round_index in range(args.rounds):
        order = list(rows) if round_index % 2 == 0 else list(reversed(rows))
        for name in order:
            engine, members = rows[name]
            if engine == "cleanrl":
                results[name].append(time_cleanrl(*args.cleanrl, args.env, args.timesteps))
            else:
                results[name].append(engine_speed.measure(1, time_run, engine, args.env, args.timesteps, members))
            rate = results[name][-1]["steps"] / results[name][-1]["wall"]
            print(f"round {round_index + 1}: {name}: {rate:,.0f} steps/s", flush=True)

    def rates(name: str) -> list[float]:
        return [r["steps"] / r["wall"] for r in results[name]]

    lines = [
        f"# Host-stepped runs on one core: {args.env}, the mujoco suite's spec",
        "",
        f"Measured {datetime.date.today()}, commit "
        f"{subprocess.run(['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True).stdout.strip()}, "
        f"{roofline.describe_machine()}; pinned to one core.",
        "",
        "```sh",
        "python benchmarks/host_group.py " + " ".join(sys.argv[1:]),
        "```",
        "",
        f"{args.timesteps:,} env steps per member, evaluation on; {args.rounds} round(s), median (range).",
        "",
        "| row | members | wall s | env steps/s | x sb3 | x jax single | 1M-step run, min (one member's rate) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, (_, members) in rows.items():
        by_round = rates(name)
        versus_sb3 = [a / b for a, b in zip(by_round, rates("sb3"), strict=True)]
        versus_jax = [a / b for a, b in zip(by_round, rates("jax"), strict=True)]
        minutes = [1_000_000 / (rate / members) / 60 for rate in by_round]
        walls = [r["wall"] for r in results[name]]
        cells = [(walls, ".0f"), (by_round, ",.0f"), (versus_sb3, ".2f"), (versus_jax, ".2f"), (minutes, ".1f")]
        lines.append(
            "| "
            + " | ".join([name, str(members), *(engine_speed.spread(values, digits) for values, digits in cells)])
            + " |"
        )
    table = "\n".join(lines) + "\n"
    print(table)
    if args.out:
        args.out.write_text(table)


if __name__ == "__main__":
    main()
