"""Bad inputs to the CLI: each is exit 2, a message of at most 4 lines, and nothing in the output root.

Most run in this process (``clipdecay.cli.main``). A missing extra runs in a process of its own whose
import system refuses the extra's modules (a ``sys.meta_path`` finder that raises
``ModuleNotFoundError`` for them, as Python does for a package that is not installed) before it calls
``clipdecay.cli.main``; tests/test_wheel.py checks the same message in a real core-only install.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from clipdecay.cli import main

ROOT = Path(__file__).resolve().parents[1]
TRAIN = ["train", "--env", "CartPole-v1", "--schedule", "exponential", "--seed", "0"]
LINEAR = ["train", "--env", "CartPole-v1", "--schedule", "linear"]  # {type: linear, initial: 0.2}: no other field
JAX = [*TRAIN, "--engine", "jax"]
KL_BAND = [
    "--set",
    "clip_range.type=kl-adaptive",
    "--set",
    "clip_range.kl_low=0.05",
    "--set",
    "clip_range.kl_high=0.01",
]

# (case id, arguments without --out, a piece the message must hold)
IN_PROCESS = [
    ("unknown env", ["train", "--env", "NoSuchEnv-v9", "--schedule", "linear"], "unknown Gymnasium environment"),
    ("close env", ["train", "--env", "CartPole-v9", "--schedule", "linear"], "did you mean"),
    ("unknown schedule", ["train", "--env", "CartPole-v1", "--schedule", "sine"], "unknown schedule 'sine'"),
    ("unknown engine", [*TRAIN, "--engine", "torchrl"], "engine: expected one of"),
    ("unknown suite", [*TRAIN, "--suite", "nosuchsuite"], "unknown suite 'nosuchsuite'"),
    ("missing suite file", [*TRAIN, "--suite", "/nonexistent/suite.yaml"], "no such suite file"),
    ("unknown field", [*TRAIN, "--set", "no_such_field=1"], "no_such_field: unknown field"),
    ("unknown schedule field", [*TRAIN, "--set", "clip_range.beta=1"], "unknown field(s) ['beta']"),
    ("not key=value", [*TRAIN, "--set", "total_timesteps"], "expected key=value"),
    ("bad yaml", [*TRAIN, "--set", "n_steps=[1,"], "not valid YAML"),
    ("bad type: text", [*TRAIN, "--set", "n_steps=abc"], "n_steps"),
    ("bad type: list", [*TRAIN, "--set", "gamma=[1, 2]"], "gamma"),
    ("bad type: activation", [*TRAIN, "--set", "activation=sigmoid"], "activation"),
    ("negative budget", [*TRAIN, "--set", "total_timesteps=-5"], "total_timesteps"),
    ("zero budget", [*TRAIN, "--timesteps", "0"], "--timesteps: expected a positive number"),
    ("zero n_steps", [*TRAIN, "--set", "n_steps=0"], "n_steps"),
    ("alpha above 1", [*TRAIN, "--set", "clip_range.alpha=1.5"], "alpha: expected a number in (0, 1]"),
    ("negative clip", [*TRAIN, "--set", "clip_range.initial=-0.1"], "initial: expected a value > 0"),
    ("negative learning rate", [*TRAIN, "--set", "learning_rate=-0.001"], "learning_rate: expected a number > 0"),
    (
        "kl-adaptive learning rate",
        [*TRAIN, "--set", "learning_rate={type: kl-adaptive, initial: 0.1}"],
        "no learning-rate schedule",
    ),
    ("bad kl-adaptive band", [*LINEAR, *KL_BAND], "kl_high: expected a value >= 0.05"),
    ("batch above rollout", [*TRAIN, "--set", "batch_size=100000"], "batch_size (100000) is larger than a rollout"),
    ("batch not dividing on jax", [*JAX, "--set", "batch_size=100"], "batch_size: 100 does not divide"),
    ("gSDE on discrete", [*TRAIN, "--set", "use_sde=true"], "use_sde: gSDE needs a continuous (Box) action space"),
    (
        "CleanRL's value loss on sb3",
        [*TRAIN, "--set", "clip_range_vf=0.2", "--set", "value_clip_loss=max"],
        "value_clip_loss: SB3's PPO has only the clipped prediction's loss",
    ),
    ("value loss form without a value clip", [*JAX, "--set", "value_clip_loss=max"], "needs clip_range_vf"),
    (
        "return reset without reward scaling",
        [*TRAIN, "--set", "normalize_reward_reset=termination"],
        "needs normalize_reward",
    ),
    (
        "custom class on jax",
        [*LINEAR, "--engine", "jax", "--set", "clip_range.type=user_schedules:SquareRootClip"],
        "only the sb3 engine runs",
    ),
    ("class not found", [*TRAIN, "--set", "clip_range.type=user_schedules:NoSuchClip"], "has no class 'NoSuchClip'"),
    ("clip beyond float32 on jax", [*JAX, "--set", "clip_range.initial=1.0e+39"], "outside float32's range"),
    ("time feature on jax env", [*JAX, "--set", "time_feature=true"], "time_feature"),
    ("grid field in --set", [*TRAIN, "--set", "seed=3"], "a grid coordinate"),
    ("negative seed", [*TRAIN[:-1], "-1"], "seed"),
    ("zero workers", ["run", "quick", "--workers", "0"], "--workers: expected a positive number"),
    ("zero seeds", ["run", "quick", "--seeds", "0"], "--seeds: expected a positive number"),
    ("unknown env of a suite", ["run", "quick", "--envs", "NoSuchEnv-v9"], "unknown env(s) ['NoSuchEnv-v9']"),
    ("ray address without ray", ["run", "quick", "--ray-address", "127.0.0.1:1"], "--ray-address needs --executor ray"),
    ("unknown gym package", ["run", "quick", "--gym-packages", "no_such_module_xyz"], "--gym-packages"),
    ("report of a missing directory", ["report", "{out}/nothing"], "no such directory"),
    ("bad schedule label", ["report", "{empty}", "--schedule-label", "nolabel"], "expected FOLDER=SCHEDULE"),
    ("empty report directory", ["report", "{empty}"], "{empty}"),
]

# (case id, modules the process cannot import, arguments without --out, the message's line)
MISSING_EXTRA = [
    ("jax extra", "jax", JAX, "the jax engine needs the jax extra: pip install 'clipdecay[jax]'"),
    ("jax extra in a grid", "jax", ["run", "quick", "--engine", "jax"], "the jax engine needs the jax extra"),
    (
        "bullet extra",
        "pybullet,pybullet_envs_gymnasium",
        ["train", "--env", "HopperBulletEnv-v0", "--schedule", "exponential"],
        "the PyBullet task HopperBulletEnv-v0 needs the bullet extra: pip install 'clipdecay[bullet]'",
    ),
    (
        "mujoco extra",
        "mujoco",
        ["train", "--suite", "mujoco", "--env", "Hopper-v5", "--schedule", "exponential"],
        "the MuJoCo task Hopper-v5 needs the mujoco extra: pip install 'clipdecay[mujoco]'",
    ),
    ("ray extra", "ray", ["run", "quick", "--executor", "ray"], "--executor ray needs the ray extra"),
    (
        "tensorboard extra",
        "tensorboard",
        [*TRAIN, "--tensorboard", "{out}/tb"],
        "--tensorboard needs the tensorboard extra",
    ),
]

BLOCKER = textwrap.dedent(
    """
    import sys

    class NotInstalled:
        '''Import nothing of these top-level modules, as if their packages were not installed.'''

        def __init__(self, names):
            self.names = set(names)

        def find_spec(self, name, path=None, target=None):
            if name.partition(".")[0] in self.names:
                raise ModuleNotFoundError(f"No module named {name!r}", name=name)
            return None

    sys.meta_path.insert(0, NotInstalled(sys.argv[1].split(",")))
    from clipdecay.cli import main
    sys.exit(main(sys.argv[2:]))
    """
)


def expand(args: list[str], out: Path, empty: Path) -> list[str]:
    return [a.replace("{out}", str(out)).replace("{empty}", str(empty)) for a in args]


def assert_clean_failure(code: int, output: str, out: Path, needle: str) -> None:
    lines = output.strip().splitlines()
    assert code == 2, f"exit {code}, expected 2:\n{output}"
    assert 1 <= len(lines) <= 4, f"{len(lines)} lines, expected 1 to 4:\n{output}"
    assert needle in output, f"{needle!r} is not in:\n{output}"
    assert "Traceback" not in output
    left = sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) if out.exists() else []
    assert left == [], f"the output root holds {left}"


@pytest.mark.parametrize(("args", "needle"), [case[1:] for case in IN_PROCESS], ids=[case[0] for case in IN_PROCESS])
def test_a_bad_input_is_exit_2_in_a_few_lines_and_writes_nothing(args, needle, tmp_path, capfd) -> None:
    out, empty = tmp_path / "out", tmp_path / "empty-runs"
    empty.mkdir()
    args = expand(args, out, empty)
    code = main([*args, "--out", str(out)])  # report: where the report would go
    captured = capfd.readouterr()
    assert_clean_failure(code, captured.out + captured.err, out, needle.replace("{empty}", str(empty)))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("blocked", "args", "line"), [case[1:] for case in MISSING_EXTRA], ids=[case[0] for case in MISSING_EXTRA]
)
def test_a_missing_extra_is_one_line_naming_the_pip_command(blocked, args, line, tmp_path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    command = [sys.executable, "-c", BLOCKER, blocked, *expand(args, out, tmp_path), "--out", str(out)]
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=300)
    assert_clean_failure(done.returncode, done.stdout + done.stderr, out, line)
    assert done.stderr.strip().splitlines()[-1].startswith(f"clipdecay: error: {line}"), done.stderr


@pytest.mark.slow
def test_an_unreachable_ray_cluster_is_exit_2_and_fast(tmp_path) -> None:
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    command = [
        sys.executable,
        "-m",
        "clipdecay.cli",
        "run",
        "quick",
        "--executor",
        "ray",
        "--ray-address",
        "127.0.0.1:1",
    ]
    try:
        done = subprocess.run([*command, "--out", str(out)], env=env, capture_output=True, text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail("an unreachable --ray-address did not fail within 120 s")
    assert_clean_failure(done.returncode, done.stdout + done.stderr, out, "127.0.0.1:1")
