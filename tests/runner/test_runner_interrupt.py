"""Ctrl-C and SIGTERM: a grid stops, leaves its interrupted runs incomplete, and a rerun finishes them."""

import signal

import pytest
from runner_grids import cli_run, wait_for

from clipdecay import rundir


@pytest.mark.slow
def test_ctrl_c_leaves_interrupted_runs_incomplete(tmp_path) -> None:
    # 200,000 steps a run (minutes): no run can finish between the signal and the driver's exit, so
    # an exit within the timeout is the interrupt's doing (the driver gives its workers 10 s)
    grid = cli_run(tmp_path, "--workers", "2", "--set", "total_timesteps=200000")
    wait_for(lambda: any(tmp_path.rglob(rundir.UPDATES_FILE)), what="training to start")
    grid.send_signal(signal.SIGINT)  # the driver stops its workers, as Ctrl-C in a terminal does
    output, _ = grid.communicate(timeout=120)
    assert grid.returncode == 130, output
    assert "interrupted (rerun to finish them)" in output
    results = [rundir.read_result(path.parent) for path in tmp_path.rglob(rundir.SPEC_FILE)]
    assert all(result is None or result["status"] == "done" for result in results)  # nothing marked failed
