"""Smoke tests of the benchmark scripts (benchmarks/): they run, at tiny sizes, and say something sane.

Only what must hold on any machine is asserted (shapes, finiteness, positive times). In particular
not that an engine stays below its ceiling: on a loaded machine two measurements made seconds apart
can differ by 2x either way.
"""

from __future__ import annotations

import importlib
import io
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _env() -> dict[str, str]:
    """The environment of a benchmark subprocess: this checkout's src first on the path."""
    path = [str(BENCHMARKS.parent / "src"), *filter(None, [os.environ.get("PYTHONPATH")])]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(path)}


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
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
    env = _env()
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


def _run_program(program: str) -> subprocess.CompletedProcess[str]:
    """``program`` in a fresh interpreter, with benchmarks/ importable as its first argument."""
    return subprocess.run(
        [sys.executable, "-c", program, str(BENCHMARKS)], capture_output=True, text=True, timeout=180, env=_env()
    )


def test_pin_cores_keeps_threads_made_before_it_on_the_cores() -> None:
    """``roofline.pin_cores`` pins every thread of the process, not only the calling one (which
    ``sched_setaffinity(0)`` alone would pin, leaving a thread made earlier on every core)."""
    if len(os.sched_getaffinity(0)) < 2:
        pytest.skip("needs 2 usable cores to tell one core from all")
    done = _run_program(
        "import os, sys, threading; sys.path.insert(0, sys.argv[1]);"
        "stop = threading.Event(); thread = threading.Thread(target=stop.wait); thread.start();"
        "import roofline; roofline.pin_cores(1);"
        "print(len(os.sched_getaffinity(thread.native_id)), len(os.listdir('/proc/self/task'))); stop.set()"
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["1", "2"], done.stdout


@pytest.mark.slow
def test_pin_cores_refuses_once_the_jax_backend_has_started() -> None:
    """Pinned after the backend starts, XLA's thread pools stay sized for every core and time-share the
    one left: a measurement that is not what it says, so it is an error that says to pin first."""
    done = _run_program(
        "import os, sys; sys.path.insert(0, sys.argv[1]);"
        "import jax; jax.devices(); before = os.sched_getaffinity(0);"
        "import roofline\n"
        "try:\n    roofline.pin_cores(1)\n"
        "except RuntimeError as error:\n    print(error); assert os.sched_getaffinity(0) == before"
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Pin first" in done.stdout, done.stdout


@pytest.mark.slow
def test_a_measurement_process_is_pinned_before_it_starts_jax() -> None:
    """``engine_speed.measure(cores=1, ...)`` runs in a spawned process that imports engine_speed; if that
    import started JAX's backend, the pin in its initializer would be refused (the test above)."""
    done = _run_program(
        "import sys; sys.path.insert(0, sys.argv[1]); import engine_speed, roofline;"
        "print(engine_speed.measure(1, roofline.describe_machine))"
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "1 cores usable" in done.stdout, done.stdout


@pytest.mark.slow
def test_roofline_refuses_a_host_stepped_task() -> None:
    """A task without a compiled rollout is a usage error, not a silent row."""
    env = _env()
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "roofline.py"), "--envs", "HopperBulletEnv-v0"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert done.returncode == 2
    assert "HopperBulletEnv-v0" in done.stderr


@pytest.mark.slow
def test_bullet_speed_smoke() -> None:
    """bullet_speed.py on a few hundred Hopper steps: one row, with positive times and a ratio."""
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "bullet_speed.py"), "--envs", "HopperBulletEnv-v0", "--steps", "300"],
        capture_output=True,
        text=True,
        timeout=300,
        env=_env(),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    (row,) = [line for line in done.stdout.splitlines() if line.startswith("| HopperBulletEnv-v0 ")]
    library, ours, ratio, physics, share = (cell.strip() for cell in row.strip("|").split("|")[1:])
    assert float(library) > 0 and float(ours) > 0 and float(physics) > 0
    assert float(ratio) == pytest.approx(float(library) / float(ours), abs=0.02)
    assert float(share.rstrip("%")) == pytest.approx(100 * float(physics) / float(ours), abs=1)


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
def test_host_group_smoke(tmp_path: Path) -> None:
    """host_group.py on 2 updates of 256 Hopper-v5 steps: three rows whose ratios are their rates'."""
    out = tmp_path / "table.md"
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "host_group.py"), "--timesteps", "256", "--members", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        env=_env(),
    )
    assert done.returncode == 0, done.stderr[-3000:]
    rows = {}
    for line in out.read_text().splitlines():
        if line.startswith(("| sb3 ", "| jax ")):
            cells = [cell.strip() for cell in line.strip("|").split("|")]
            rows[cells[0]] = [float(cell.replace(",", "")) for cell in cells[1:]]
    assert set(rows) == {"sb3", "jax", "jax group of 2"}
    for name, (members, wall, rate, versus_sb3, versus_jax, minutes) in rows.items():
        assert members == (2 if "group" in name else 1) and wall > 0 and rate > 0
        assert versus_sb3 == pytest.approx(rate / rows["sb3"][2], rel=0.02, abs=0.01)
        assert versus_jax == pytest.approx(rate / rows["jax"][2], rel=0.02, abs=0.01)
        assert minutes == pytest.approx(1e6 / (rate / members) / 60, rel=0.02)


def _benchmark_module(name: str):
    """``benchmarks/<name>.py`` imported (the benchmarks import each other by their file names)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCHMARKS))


def _peers_module():
    return _benchmark_module("peers")


def test_peer_spec_is_the_paper_spec() -> None:
    """What the peers get is the paper suite's CartPole-v1 spec, field by field (no venv, no network)."""
    from clipdecay.spec import load_suite

    peers = _peers_module()
    spec = load_suite("paper").spec("CartPole-v1", "constant", 0, {"total_timesteps": 4096, "eval_freq": 0})
    fields = peers.peer_spec(spec)
    assert json.loads(json.dumps(fields)) == fields  # it crosses a process boundary as JSON
    assert {k: fields[k] for k in ("n_envs", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda")} == {
        "n_envs": 8,
        "n_steps": 32,
        "batch_size": 256,
        "n_epochs": 20,
        "gamma": 0.98,
        "gae_lambda": 0.8,
    }
    assert (fields["learning_rate"], fields["learning_rate_schedule"]) == (1e-3, "linear")
    assert (fields["clip_range"], fields["clip_schedule"]) == (0.2, "constant")
    assert (fields["net_arch_pi"], fields["net_arch_vf"], fields["activation"]) == ([64, 64], [64, 64], "tanh")
    assert fields["total_timesteps"] == 4096


def test_a_peer_that_cannot_be_installed_is_a_row_that_says_why(monkeypatch: pytest.MonkeyPatch) -> None:
    """No silent skip: an install failure becomes a row with the reason."""
    from clipdecay.spec import load_suite

    peers = _peers_module()

    def no_venv(peer: str, log: object = None) -> Path:
        raise peers.PeerUnavailable(f"{peer}: `pip install ...` failed: no network")

    monkeypatch.setattr(peers, "ensure_venv", no_venv)
    spec = load_suite("paper").spec("CartPole-v1", "constant", 0, {"eval_freq": 0})
    rows = peers.rows_for("CartPole-v1", spec, 30, None, log=io.StringIO())
    assert [(r["peer"], r["members"]) for r in rows] == [("sbx", 1), ("rejax", 1), ("rejax", 30)]
    assert all("no network" in r["error"] for r in rows)
    assert peers.row_name(rows[2]) == "rejax, vmapped group of 30 seeds"


def _engine_speed_module():
    return _benchmark_module("engine_speed")


def test_row_ratios_are_taken_within_each_round() -> None:
    """Two rounds in which the machine runs at full speed and then half speed: every ratio is the same in
    both, and a peer missing from a round leaves that round out of the ratios against it."""
    es = _engine_speed_module()
    rounds = []
    for speed, with_rejax in ((1.0, True), (0.5, False)):
        # walls set from the wanted rates, rate = steps / (wall - compile)
        timings = {
            "sb3": es.Timing(1000, 1000 / (50 * speed), 0.0),  # 50 steps/s at full speed
            "jax": es.Timing(1000, 3.0 + 1000 / (100 * speed), 3.0),  # 100 steps/s, 3 s of compile
        }
        kinds = {"sb3": "sb3", "jax": "jax", "rejax 0.1.3": "rejax"}
        if with_rejax:
            timings["rejax 0.1.3"] = es.Timing(1000, 1000 / (80 * speed), 0.0)
        task = es.TaskRound(
            timings, kinds, {"sb3": 1, "jax": 1, "rejax 0.1.3": 1}, {1: {"ceiling": 125 * speed}}, None, {}, {}
        )
        rounds.append(task)
    ratios = es.row_ratios(rounds, "jax")
    assert ratios["sb3"] == pytest.approx([2.0, 2.0])
    assert ratios["ceiling"] == pytest.approx([0.8, 0.8])
    assert ratios["rejax"] == pytest.approx([1.25])
    lines = es.round_lines("CartPole-v1", rounds)
    assert lines == [
        "- CartPole-v1, jax, of its ceiling: 80%, 80%",
        "- CartPole-v1, jax, x rejax (same members): 1.25x",
    ]
