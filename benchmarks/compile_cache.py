"""Whole processes with and without JAX's persistent compilation cache, beside rejax's whole process.

A user's ``clipdecay train --engine jax`` on CartPole-v1 (the paper suite, 100k steps) is timed from
the shell's point of view: interpreter start, imports, compile, training, evaluation and the run's
files, ``model.zip`` included. Each round uses a fresh cache directory and runs, in this order:

* ``first``: the cache is empty (every program is compiled and stored);
* ``second``: another seed, the same programs, now loaded from the cache;
* ``second, no cache``: that seed again with ``CLIPDECAY_JAX_CACHE=0`` (what a second run cost before);
* ``first, eval off`` and ``second, eval off``: both seeds again with evaluation off (``eval_freq=0``,
  rejax's spec), whose programs are other programs: the first of the two fills the cache with them;
* ``rejax``: rejax 0.1.3's whole process on the same spec in its own venv (``benchmarks/peers.py``;
  evaluation off, its own gradient step: the differences are in that file's docstring);
* ``import``: ``python -c "import clipdecay.engines.jax"``, the engine's imports alone.

The table gives each row's median over the rounds and its range, and the ratios taken within each
round: second / first, and our eval-off second run / rejax (below 1: ours is faster). It also checks
that the second run's ``result.json`` is the same with and without the cache but for ``wall_seconds``.

    .venv/bin/python benchmarks/peers.py --setup        # once: the rejax venv
    .venv/bin/python benchmarks/compile_cache.py --rounds 3 --out benchmarks/measured/compile-cache-epyc.md

Run it on an idle machine: every row is a wall-clock time.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import date
from pathlib import Path

import peers  # benchmarks/peers.py
import roofline  # benchmarks/roofline.py: describe_machine
from clipdecay.spec import load_suite

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "clipdecay.cli"]
TRAIN = ["train", "--env", "CartPole-v1", "--schedule", "constant", "--engine", "jax", "--quiet"]
ROWS = ("first", "second", "second, no cache", "first, eval off", "second, eval off", "rejax", "import")


def timed(command: list[str], env: dict[str, str], stdin: str | None = None) -> float:
    """Wall seconds of ``command`` as a process of its own; its failure is an error with its output."""
    started = time.perf_counter()
    done = subprocess.run(command, env=env, input=stdin, capture_output=True, text=True, timeout=900)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed (exit {done.returncode}):\n{done.stderr[-3000:]}")
    return seconds


def result_without_wall(run_dir: Path) -> dict:
    result = json.loads((run_dir / "result.json").read_text())
    result.pop("wall_seconds")
    return result


def one_round(index: int, scratch: Path) -> dict[str, float]:
    """Every row once, in the module docstring's order, with a fresh cache directory."""
    env = {k: v for k, v in os.environ.items() if k not in ("CLIPDECAY_JAX_CACHE", "PYTHONPATH")}
    env.update(XDG_CACHE_HOME=str(scratch / f"cache-{index}"), PYTHONPATH=str(ROOT / "src"))
    off = {**env, "CLIPDECAY_JAX_CACHE": "0"}
    first_seed, second_seed = 2 * index, 2 * index + 1
    out = scratch / f"runs-{index}"
    times = {
        "first": timed([*CLI, *TRAIN, "--seed", str(first_seed), "--out", str(out / "first")], env),
        "second": timed([*CLI, *TRAIN, "--seed", str(second_seed), "--out", str(out / "second")], env),
        "second, no cache": timed([*CLI, *TRAIN, "--seed", str(second_seed), "--out", str(out / "off")], off),
    }
    for row, seed in (("first, eval off", first_seed), ("second, eval off", second_seed)):
        command = [*CLI, *TRAIN, "--seed", str(seed), "--set", "eval_freq=0", "--out", str(out / "noeval")]
        times[row] = timed(command, env)
    run = Path("paper/jax/CartPole-v1/constant") / f"seed_{second_seed}"
    if result_without_wall(out / "second" / run) != result_without_wall(out / "off" / run):
        raise SystemExit(f"round {index}: the second run's result.json differs with and without the cache")
    spec = load_suite("paper").spec("CartPole-v1", "constant", seed=second_seed, engine="jax")
    python = peers.ensure_venv("rejax")
    child = [str(python), str(Path(peers.__file__).resolve()), "--child", "rejax", "--members", "1"]
    rejax_env = {k: v for k, v in env.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    times["rejax"] = timed(child, rejax_env, stdin=json.dumps(peers.peer_spec(spec)))
    times["import"] = timed([sys.executable, "-c", "import clipdecay.engines.jax"], env)
    return times


def spread(values: list[float], digits: int = 1) -> str:
    return f"{statistics.median(values):.{digits}f} ({min(values):.{digits}f}-{max(values):.{digits}f})"


def table(rounds: list[dict[str, float]]) -> str:
    lines = ["| row | wall s, median (range) |", "|---|---|"]
    lines += [f"| {row} | {spread([r[row] for r in rounds])} |" for row in ROWS]
    second_over_first = [r["second"] / r["first"] for r in rounds]
    ours_over_rejax = [r["second, eval off"] / r["rejax"] for r in rounds]
    lines += [
        "",
        "| ratio, within each round | median (range) |",
        "|---|---|",
        f"| second / first | {spread(second_over_first, 2)} |",
        f"| second, no cache / first | {spread([r['second, no cache'] / r['first'] for r in rounds], 2)} |",
        f"| second, eval off / rejax | {spread(ours_over_rejax, 2)} |",
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="also write the table here (Markdown)")
    args = parser.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    header = (
        f"{date.today().isoformat()}, commit {commit.stdout.strip()}, {roofline.describe_machine()}; "
        f"`benchmarks/compile_cache.py --rounds {args.rounds}`; {args.rounds} rounds, each with a fresh cache."
    )
    rounds = []
    with tempfile.TemporaryDirectory() as scratch:
        for index in range(args.rounds):
            rounds.append(one_round(index, Path(scratch)))
            text = f"{header}\n\n{table(rounds)}\n"
            print(text, flush=True)
            if args.out is not None:
                args.out.write_text(f"# Whole processes and JAX's persistent compilation cache\n\n{text}")


if __name__ == "__main__":
    main()
