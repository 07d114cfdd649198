"""The runner tests' tiny grids and helpers: specs, run files, a grid started as a command."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pandas as pd

from clipdecay import rundir
from clipdecay.spec import load_suite

TINY = {"total_timesteps": 2048, "eval_freq": 1024, "eval_episodes": 2}  # 8 updates of CartPole's 8 x 32


def tiny_grid(**overrides):
    """quick suite (the paper's CartPole): 2 schedules x 2 seeds, 2,048 env steps each."""
    return load_suite("quick").expand(schedules=["constant", "linear"], seeds=[0, 1], overrides={**TINY, **overrides})


def jax_grid():
    """One task of the quick suite on the jax engine: 3 schedules x 2 seeds, one group of 6."""
    return load_suite("quick").expand(seeds=[0, 1], overrides=TINY, engine="jax")


def tiny_args() -> list[str]:
    """``--set`` arguments of ``TINY`` for the command line."""
    return [arg for key, value in TINY.items() for arg in ("--set", f"{key}={value}")]


def file_bytes(run_dir: Path) -> dict[str, bytes]:
    return {path.name: path.read_bytes() for path in sorted(run_dir.iterdir())}


def returns(run_dir: Path) -> list[float]:
    return rundir.read_monitor(run_dir)["r"].tolist()


def same_run(a: Path, b: Path) -> None:
    """Two run directories of the same spec hold the same run: every number but times and speeds."""
    for read, timed in ((rundir.read_monitor, "t"), (rundir.read_updates, "fps")):
        pd.testing.assert_frame_equal(read(a).drop(columns=timed), read(b).drop(columns=timed))
    pd.testing.assert_frame_equal(rundir.read_evaluations(a), rundir.read_evaluations(b))
    untimed = [{k: v for k, v in rundir.read_result(d).items() if k != "wall_seconds"} for d in (a, b)]
    assert untimed[0] == untimed[1] and rundir.read_spec(a) == rundir.read_spec(b)


def wait_for(condition, timeout: float = 120.0, what: str = "condition") -> None:
    deadline = time.time() + timeout
    while not condition():
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def done_dirs(out: Path) -> list[Path]:
    return [path.parent for path in out.rglob(rundir.RESULT_FILE) if rundir.is_done(path.parent)]


def cli_run(out: Path, *extra: str, **popen) -> subprocess.Popen:
    """``clipdecay run`` of the tiny grid into ``out`` as a child process (stdout as text, a pipe).

    SIGINT is set back to Python's handler, as in a terminal's foreground job: a command that a
    non-interactive shell starts in the background (``make test &``, ``nohup ... &``, some CI
    runners) inherits SIGINT ignored, and Python keeps an ignored SIGINT ignored, so the grid would
    not see a test's Ctrl-C at all.

    :param popen: more arguments of ``subprocess.Popen`` (``stderr``, ``start_new_session``).
    """
    args = ["run", "quick", "--schedules", "constant", "linear", "--seed-list", "0", "1", "--out", str(out), "--quiet"]
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        "from clipdecay.cli import main; sys.exit(main(sys.argv[1:]))"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code, *args, *tiny_args(), *extra], stdout=subprocess.PIPE, text=True, **popen
    )
