"""JAX's persistent compilation cache: where it goes, how it is turned off, and that it changes no file.

Each run is a ``clipdecay train`` process of its own, since JAX fixes its cache at a process's first
compile; XDG_CACHE_HOME points into the test's directory, never at the user's ~/.cache.
"""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from clipdecay.engines.compile_cache import ENV_VAR, cache_directory, cpu_fingerprint
from run_files import differences

ROOT = Path(__file__).resolve().parents[1]
RUN = [
    *("train", "--env", "CartPole-v1", "--schedule", "exponential", "--seed", "0", "--engine", "jax", "--quiet"),
    *("--set", "total_timesteps=4096", "--set", "eval_freq=1024"),
]
RUN_DIR = Path("paper/jax/CartPole-v1/exponential/seed_0")


def test_the_default_directory_is_the_user_cache_and_the_variable_moves_or_stops_it(monkeypatch, tmp_path) -> None:
    cpu = cpu_fingerprint()
    assert cache_directory({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "clipdecay" / "jax" / cpu
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_directory({}) == tmp_path / "home" / ".cache" / "clipdecay" / "jax" / cpu
    default = tmp_path / "home" / ".cache" / "clipdecay" / "jax" / cpu
    assert cache_directory({"XDG_CACHE_HOME": "", ENV_VAR: ""}) == default
    assert cache_directory({ENV_VAR: "0", "XDG_CACHE_HOME": str(tmp_path)}) is None
    moved = {ENV_VAR: str(tmp_path / "mine"), "XDG_CACHE_HOME": str(tmp_path)}
    assert cache_directory(moved) == tmp_path / "mine" / cpu


def test_each_cpu_has_its_own_cache(tmp_path) -> None:
    """Programs compiled for one CPU's instruction sets are never found by another's processes."""

    def fingerprint(model: str, flags: str) -> str:
        path = tmp_path / f"{model}-{flags}.txt".replace(" ", "_")
        path.write_text(f"processor\t: 0\nmodel name\t: {model}\nflags\t\t: {flags}\n\nprocessor\t: 1\nflags : x\n")
        return cpu_fingerprint(path)

    assert fingerprint("AMD EPYC", "sse2 avx2 avx512f") == fingerprint("AMD EPYC", "avx512f sse2 avx2")
    assert fingerprint("AMD EPYC", "sse2 avx2 avx512f") != fingerprint("AMD EPYC", "sse2 avx2")
    assert fingerprint("AMD EPYC", "sse2 avx2") != fingerprint("Intel Xeon", "sse2 avx2")
    assert len(cpu_fingerprint(tmp_path / "no-such-file")) == 12  # the machine type alone


def train(out: Path, xdg_cache_home: Path) -> Path:
    """One CLI run in a process of its own with ``XDG_CACHE_HOME`` set; its run directory."""
    # as a user's shell: no cache setting, and no XLA log level (``import jax`` in this test process sets
    # TF_CPP_MIN_LOG_LEVEL=1 in os.environ, which a child would inherit)
    env = {k: v for k, v in os.environ.items() if k not in (ENV_VAR, "TF_CPP_MIN_LOG_LEVEL")}
    env.update(
        XDG_CACHE_HOME=str(xdg_cache_home), PYTHONPATH=os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    )
    command = [sys.executable, "-m", "clipdecay.cli", *RUN, "--out", str(out)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, f"clipdecay train failed (exit {done.returncode}):\n{done.stderr[-3000:]}"
    assert "cpu_aot_loader" not in done.stderr, f"XLA's loader logged its false alarm:\n{done.stderr[:3000]}"
    return out / RUN_DIR


@pytest.mark.slow
@pytest.mark.xdist_group("many-processes")
def test_the_cache_is_private_filled_and_changes_no_file(tmp_path) -> None:
    home = tmp_path / "xdg"
    cache = home / "clipdecay" / "jax" / cpu_fingerprint()
    cold = train(tmp_path / "cold", home)
    assert cache.is_dir(), f"no cache directory at {cache}"
    for directory in (cache, cache.parent, cache.parent.parent):
        mode = stat.S_IMODE(directory.stat().st_mode)
        assert mode == 0o700, f"{directory} has mode {oct(mode)}, expected 0o700"
    entries = sorted(p.name for p in cache.iterdir())
    assert entries, f"the cache {cache} is empty after a run"

    warm = train(tmp_path / "warm", home)  # compiled programs come from the cache now
    assert sorted(p.name for p in cache.iterdir()) == entries, "a second run of the same programs added entries"
    assert differences(cold, warm) == []


@pytest.mark.parametrize(
    "command",
    [["train", "--env", "NoSuchTask-v0", "--schedule", "constant"], ["run", "quick", "--envs", "NoSuchTask-v0"]],
)
def test_the_flag_sets_the_variable_to_0_over_one_that_names_a_directory(command, monkeypatch, tmp_path) -> None:
    """``--no-compile-cache`` sets ``CLIPDECAY_JAX_CACHE=0`` for the process (and so for the processes it
    starts) before anything else, here before an unknown task stops the command; what 0 does in a
    process of its own is the next test's."""
    from clipdecay.cli import main

    monkeypatch.setenv(ENV_VAR, str(tmp_path / "elsewhere"))
    assert main([*command, "--no-compile-cache", "--out", str(tmp_path / "out")]) == 2
    assert os.environ[ENV_VAR] == "0"
    assert not any(tmp_path.iterdir())


def test_the_variable_0_turns_the_cache_off_in_a_process_of_its_own(tmp_path) -> None:
    """``CLIPDECAY_JAX_CACHE=0`` in a fresh process's environment: JAX's cache is off and no directory
    is made (other libraries may keep caches of their own in XDG_CACHE_HOME: matplotlib its font list)."""
    code = (
        "import jax; from clipdecay.engines.compile_cache import configure; "
        "print(configure(), jax.config.jax_enable_compilation_cache)"
    )
    env = {**os.environ, ENV_VAR: "0", "XDG_CACHE_HOME": str(tmp_path / "xdg")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert done.stdout.split() == ["None", "False"], done.stdout
    assert not (tmp_path / "xdg" / "clipdecay").exists(), f"{ENV_VAR}=0 still made a cache directory"
