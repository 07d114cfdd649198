"""Ctrl-C and SIGTERM: a grid stops, leaves its interrupted runs incomplete, and a rerun finishes them."""

import os
import re
import signal
import subprocess
import sys
import time

import pytest
from runner_grids import cli_run, tiny_grid, wait_for

from clipdecay import rundir
from clipdecay.runner import interrupt

STEPS = 8192


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
@pytest.mark.parametrize("to", ["process group", "driver"])
def test_ctrl_c_stops_the_grid_with_one_line_per_interrupted_run_and_a_rerun_finishes_it(tmp_path, to) -> None:
    # 8,192 steps a run (seconds of training): far more than can be trained between the signal and
    # the driver's exit, so every run that was training is interrupted, and a rerun is short
    budget = ("--workers", "2", "--set", f"total_timesteps={STEPS}")
    run_dirs = [spec.run_dir(tmp_path) for spec in tiny_grid(total_timesteps=STEPS)]
    runs = len(run_dirs)
    # a session of its own, as a terminal's foreground job is a process group of its own
    grid = cli_run(tmp_path, *budget, stderr=subprocess.PIPE, start_new_session=True)
    wait_for(lambda: any(tmp_path.rglob(rundir.UPDATES_FILE)), what="training to start")
    sent = time.monotonic()
    if to == "process group":
        os.killpg(grid.pid, signal.SIGINT)  # Ctrl-C in a terminal: driver and workers at once
    else:
        grid.send_signal(signal.SIGINT)  # `kill -INT` of the driver alone: it stops its workers
    output, errors = grid.communicate(timeout=120)
    took = time.monotonic() - sent
    assert grid.returncode == 130, output + errors
    assert took < 30, f"the grid took {took:.0f} s to stop"
    assert "Traceback" not in output + errors and "KeyboardInterrupt" not in output + errors, errors

    started = [run_dir for run_dir in run_dirs if run_dir.exists()]  # a job's directories are made as it starts
    assert started and all(rundir.read_result(run_dir) is None for run_dir in started)  # none done or failed
    assert f"0 done, 0 failed, 0 skipped (already done), {runs} interrupted (rerun to finish them)" in output
    lines = [line for line in output.splitlines() if line.startswith("interrupted ")]
    assert len(lines) == runs  # one line per interrupted run
    assert sum(line.endswith(": stopped while training") for line in lines) == len(started)
    assert sum(line.endswith(": not started") for line in lines) == runs - len(started)
    assert len({re.sub(r":.*", "", line) for line in lines}) == runs  # each run named once

    if to == "driver":
        return  # the runs are left as the process group's Ctrl-C leaves them (asserted above); one rerun
    rerun = cli_run(tmp_path, *budget)
    output, _ = rerun.communicate(timeout=900)
    assert rerun.returncode == 0, output
    assert f"grid: {runs} runs: {runs} done, 0 failed, 0 skipped" in output
    assert all(rundir.is_done(run_dir) for run_dir in run_dirs)


@pytest.fixture
def ctrl_c_handled():
    """SIGINT handled as in a terminal's foreground job, also where the tests inherit it ignored."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_during_a_jobs_start_is_held_until_the_job_is_recorded(signum, ctrl_c_handled) -> None:
    steps: list[str] = []
    with pytest.raises(KeyboardInterrupt), interrupt.sigterm_as_interrupt():
        with interrupt.interrupts_deferred():
            os.kill(os.getpid(), signum)
            time.sleep(0.1)  # the signal has arrived: Python runs handlers between bytecodes
            steps.append("recorded")
        steps.append("after the block")
    assert steps == ["recorded"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the handlers are back


# A worker whose interrupt lands in a finalizer: Python prints "Exception ignored in" and drops the
# KeyboardInterrupt there, so the worker must be interrupted again once the finalizer has returned.
FINALIZER_WORKER = """
import os, signal, sys, time
from clipdecay.runner import interrupt

class SignalledWhileFinalized:
    def __del__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.2)  # the handler runs here, inside the finalizer

interrupt.interrupt_once()
try:
    SignalledWhileFinalized()
    time.sleep(20)
    print("trained on")
except KeyboardInterrupt:
    sys.exit(interrupt.EXIT_INTERRUPTED)
"""


def test_an_interrupt_that_lands_in_a_finalizer_is_raised_again_after_it() -> None:
    worker = subprocess.run([sys.executable, "-c", FINALIZER_WORKER], capture_output=True, text=True, timeout=60)
    assert (worker.returncode, worker.stdout) == (interrupt.EXIT_INTERRUPTED, ""), worker.stdout + worker.stderr
    assert "Exception ignored" not in worker.stderr and "Traceback" not in worker.stderr, worker.stderr
