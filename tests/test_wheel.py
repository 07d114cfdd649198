"""The core install: the wheel, installed without extras into a fresh venv, trains with SB3 and names
the extras it lacks.

This builds the wheel (``python -m build``), makes a venv with ``python3.11 -m venv``, installs
torch 2.13.0 first (the CPU build, as the Makefile does) and then the wheel, whose core dependencies
come from the package index. About a minute, most of it pip's.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

# the module's tests share one xdist worker, so that its venv fixture (one per worker) is built once
pytestmark = pytest.mark.xdist_group("wheel")

ROOT = Path(__file__).resolve().parents[1]
TORCH = "torch==2.13.0"  # the Makefile's pin: the CPU build, never the CUDA one
EXTRA_MODULES = ("jax", "jaxlib", "gymnax", "flax", "optax", "pybullet", "pybullet_envs_gymnasium", "ray", "mujoco")

SB3_ROUND_TRIP = textwrap.dedent(
    """
    import sys
    from stable_baselines3 import PPO
    from clipdecay.schedules import ExponentialClip

    schedule = ExponentialClip(0.2, alpha=0.99)
    model = PPO("MlpPolicy", "CartPole-v1", n_steps=64, batch_size=32, n_epochs=1, clip_range=schedule, seed=0)
    model.learn(total_timesteps=128)
    model.save(sys.argv[1])
    loaded = PPO.load(sys.argv[1])
    inner = getattr(loaded.clip_range, "value_schedule", loaded.clip_range)  # SB3 wraps it in FloatSchedule
    assert inner == schedule, inner
    assert [loaded.clip_range(p) for p in (1.0, 0.5, 0.0)] == [schedule(p) for p in (1.0, 0.5, 0.0)]
    print("round trip ok")
    """
)


def run(command: list[str], what: str, timeout: float, expect_success: bool = True) -> subprocess.CompletedProcess:
    """Run ``command`` without this process's PYTHONPATH (the venv must use its own install); fail with
    ``what`` and the output's tail when it runs out of time or, with ``expect_success``, exits non-zero."""
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}
    try:
        done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what}: no answer within {timeout:.0f} s: {' '.join(command)}")
    if expect_success and done.returncode != 0:
        pytest.fail(f"{what} failed (exit {done.returncode}):\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done


@pytest.fixture(scope="module")
def core_venv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with torch and the clipdecay wheel, without extras; its bin directory."""
    try:
        import build  # noqa: F401
    except ImportError:
        pytest.fail(f"the build package is missing from {sys.executable}: pip install -e '.[test]'")
    python311 = shutil.which("python3.11")
    assert python311 is not None, "python3.11 is not on PATH: the venv is made with it"
    base = tmp_path_factory.mktemp("wheel")
    source = base / "source"  # a copy, so that building writes no build/ or egg-info into the work tree
    source.mkdir()
    shutil.copy(ROOT / "pyproject.toml", source)
    shutil.copy(ROOT / "README.md", source)
    shutil.copytree(ROOT / "src", source / "src", ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    dist = base / "dist"
    run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(source)], "building the wheel", 600)
    wheels = list(dist.glob("clipdecay-*.whl"))
    assert len(wheels) == 1, f"expected one wheel in {dist}, found {[w.name for w in wheels]}"
    venv = base / "venv"
    run([python311, "-m", "venv", str(venv)], "making the venv", 120)
    # --no-compile: pip's bytecode compilation of torch's files was most of this fixture's minutes;
    # Python compiles what the tests import on first use instead
    pip = [str(venv / "bin" / "python"), "-m", "pip", "install", "--quiet", "--no-compile"]
    run([*pip, TORCH], f"pip install {TORCH}", 1200)
    run([*pip, str(wheels[0])], "pip install of the wheel", 1200)
    return venv / "bin"


@pytest.mark.slow
def test_the_core_install_has_no_extra(core_venv: Path) -> None:
    probe = "import importlib.util, sys; print(' '.join(m for m in sys.argv[1:] if importlib.util.find_spec(m)))"
    done = run([str(core_venv / "python"), "-c", probe, *EXTRA_MODULES], "looking for the extras' modules", 60)
    assert done.stdout.split() == [], f"the core install brought modules of extras: {done.stdout.split()}"


@pytest.mark.slow
def test_sb3_trains_with_a_clipdecay_schedule_and_survives_save_and_load(core_venv: Path, tmp_path: Path) -> None:
    command = [str(core_venv / "python"), "-c", SB3_ROUND_TRIP, str(tmp_path / "model.zip")]
    done = run(command, "SB3's PPO with ExponentialClip, model.save and PPO.load", 300)
    assert "round trip ok" in done.stdout


@pytest.mark.slow
def test_the_core_cli_trains_on_sb3(core_venv: Path, tmp_path: Path) -> None:
    args = ["train", "--env", "CartPole-v1", "--schedule", "exponential", "--timesteps", "512", "--quiet"]
    run([str(core_venv / "clipdecay"), *args, "--out", str(tmp_path)], "clipdecay train (sb3) in the core install", 300)
    result = tmp_path / "paper" / "sb3" / "CartPole-v1" / "exponential" / "seed_0" / "result.json"
    assert '"status": "done"' in result.read_text()


@pytest.mark.slow
def test_the_core_cli_lists_every_suite_without_the_extras(core_venv: Path) -> None:
    done = run([str(core_venv / "clipdecay"), "list"], "clipdecay list in the core install", 300)
    for suite in ("paper:", "mujoco:", "quick:"):  # the PyBullet and MuJoCo suites load without their extras
        assert suite in done.stdout, f"{suite} missing from clipdecay list:\n{done.stdout[-2000:]}"


@pytest.mark.slow
def test_the_jax_engine_without_its_extra_is_a_one_line_error(core_venv: Path, tmp_path: Path) -> None:
    out = tmp_path / "runs"
    args = ["train", "--env", "CartPole-v1", "--schedule", "exponential", "--engine", "jax", "--out", str(out)]
    done = run([str(core_venv / "clipdecay"), *args], "clipdecay train --engine jax", 120, expect_success=False)
    assert done.returncode == 2, f"expected exit 2, got {done.returncode}:\n{done.stdout}\n{done.stderr}"
    assert done.stderr.splitlines() == [
        "clipdecay: error: the jax engine needs the jax extra: pip install 'clipdecay[jax]'"
    ], done.stderr
    assert not out.exists() or not any(out.iterdir()), f"{out} is not empty"
