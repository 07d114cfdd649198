"""Smoke tests of the benchmark scripts (benchmarks/): they run, at tiny sizes, and say something sane.

Only what must hold on any machine is asserted (shapes, finiteness, positive times). In particular
not that an engine stays below its ceiling: on a loaded machine two measurements made seconds apart
can differ by 2x either way.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


@pytest.mark.slow
def test_roofline_smoke(tmp_path: Path) -> None:
    """roofline.py on a tiny CartPole group of 2 (3 programs compiled: about 30 s of CPU)."""
    out = tmp_path / "roofline.json"
    n_steps, n_envs, members = 16, 4, 2
    command = [
        sys.executable,
        str(BENCHMARKS / "roofline.py"),
        "--envs",
        "CartPole-v1",
        "--members",
        str(members),
        "--repeats",
        "2",
        "--set",
        f"n_steps={n_steps}",
        f"n_envs={n_envs}",
        "batch_size=32",
        "n_epochs=2",
        "--json",
        str(out),
    ]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(BENCHMARKS.parent / "src"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(command, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-3000:]

    rows = [line for line in done.stdout.splitlines() if line.startswith("| CartPole-v1 ")]
    assert len(rows) == 1, done.stdout
    (result,) = json.loads(out.read_text())
    assert result["env_id"] == "CartPole-v1"
    assert result["members"] == members
    assert (result["n_steps"], result["n_envs"]) == (n_steps, n_envs)
    assert result["steps_per_call"] == members * n_steps * n_envs
    for key in ("update", "rollout", "call"):
        times = result[f"{key}_times"]
        assert len(times) == 2
        assert all(math.isfinite(t) and t > 0 for t in times), (key, times)
        assert math.isfinite(result[f"{key}_s"]) and result[f"{key}_s"] > 0
    assert math.isfinite(result["ceiling"]) and result["ceiling"] > 0
    assert result["ceiling"] == pytest.approx(result["steps_per_call"] / (result["update_s"] + result["rollout_s"]))
    assert math.isfinite(result["call_rate"]) and result["call_rate"] > 0
    assert set(result["compile_parts_s"]) == {"update", "rollout", "call"}
    assert result["compile_s"] > 0
    # the printed row carries the same ceiling
    assert f"{result['ceiling']:,.0f}" in rows[0]


def test_roofline_refuses_a_host_stepped_task() -> None:
    """A task without a compiled rollout is a usage error, not a silent row."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(BENCHMARKS.parent / "src"), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "roofline.py"), "--envs", "HopperBulletEnv-v0"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert done.returncode == 2
    assert "HopperBulletEnv-v0" in done.stderr
