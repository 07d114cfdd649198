"""Environments: Pendulum-v0's integration order, the wrapper stack, raw episode returns."""

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from clipdecay.engines.vec_env import EpisodeStamp, make_vec_env
from clipdecay.registry import PENDULUM_V0, check_env_id
from clipdecay.spec import load_suite


def pendulum_pair(theta: float, theta_dot: float):
    check_env_id(PENDULUM_V0)
    envs = [gym.make(PENDULUM_V0).unwrapped, gym.make("Pendulum-v1").unwrapped]
    for env in envs:
        env.reset(seed=0)
        env.state = np.array([theta, theta_dot])
    return envs


def test_pendulum_v0_equals_v1_when_the_speed_is_not_clipped() -> None:
    v0, v1 = pendulum_pair(0.5, 1.0)
    for _ in range(5):
        obs0, r0, *_ = v0.step(np.array([0.7]))
        obs1, r1, *_ = v1.step(np.array([0.7]))
        np.testing.assert_array_equal(obs0, obs1)
        assert r0 == r1


def test_pendulum_v0_moves_the_angle_with_the_unclipped_speed() -> None:
    theta, theta_dot, torque = 0.5, 7.9, 2.0
    v0, v1 = pendulum_pair(theta, theta_dot)
    _, r0, *_ = v0.step(np.array([torque]))
    _, r1, *_ = v1.step(np.array([torque]))
    assert r0 == r1  # same reward: it is computed from the state before the step
    unclipped = theta_dot + (3 * 10.0 / 2 * np.sin(theta) + 3.0 * torque) * 0.05
    assert unclipped > 8.0  # the speed limit binds in this step
    assert v0.state[0] == pytest.approx(theta + unclipped * 0.05)  # v0: integrate, then clip
    assert v1.state[0] == pytest.approx(theta + 8.0 * 0.05)  # v1: clip, then integrate
    assert v0.state[1] == v1.state[1] == 8.0


def test_pendulum_v0_has_the_200_step_limit() -> None:
    check_env_id(PENDULUM_V0)
    assert gym.spec(PENDULUM_V0).max_episode_steps == 200


def fresh_python(code: str) -> str:
    """The stdout of ``code`` run in a new interpreter (nothing imported or registered before)."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return done.stdout.strip()


def test_importing_clipdecay_envs_registers_pendulum_v0() -> None:
    made = fresh_python(
        "import gymnasium as gym, clipdecay.envs\n"
        "env = gym.make('Pendulum-v0')\n"
        "print(type(env.unwrapped).__name__, env.spec.max_episode_steps, env.spec.entry_point)"
    )
    assert made == "PendulumV0Env 200 clipdecay.registry:PendulumV0Env"


def test_building_a_spec_imports_no_sb3() -> None:
    """The spec checks env ids through the gymnasium-only registry: no SB3, no torch, no engine."""
    loaded = fresh_python(
        "import sys\n"
        "from clipdecay import load_suite\n"
        "load_suite('paper').spec('Pendulum-v0', 'linear', 0)\n"
        "print([m for m in ('stable_baselines3', 'torch', 'clipdecay.engines') if m in sys.modules])"
    )
    assert loaded == "[]"


def test_importing_clipdecay_stays_light() -> None:
    heavy = ("torch", "stable_baselines3", "gymnasium", "numpy", "pandas", "matplotlib")
    loaded = fresh_python(f"import sys, clipdecay; print([m for m in {heavy!r} if m in sys.modules])")
    assert loaded == "[]"


def test_unknown_env_id_suggests() -> None:
    with pytest.raises(ValueError, match="did you mean Acrobot-v1"):
        check_env_id("Acrobot-v2")


def run_steps(venv, n: int):
    venv.reset()
    actions = np.array([venv.action_space.sample() for _ in range(venv.num_envs)])
    infos_seen = []
    for _ in range(n):
        _, rewards, dones, infos = venv.step(actions)
        infos_seen.extend(info for info, done in zip(infos, dones, strict=True) if done)
    return infos_seen


@pytest.mark.parametrize("bootstrap", [True, False])
def test_time_limit_flag_follows_bootstrap_timeouts(bootstrap: bool) -> None:
    spec = load_suite("paper").spec(
        "Pendulum-v0", "constant", 0, {"n_envs": 2, "n_steps": 32, "bootstrap_timeouts": bootstrap}
    )
    venv = make_vec_env(spec)
    venv.seed(0)
    done_infos = run_steps(venv, 200)
    assert len(done_infos) == 2  # both envs cut by the 200-step limit
    assert all(info.get("TimeLimit.truncated", False) is bootstrap for info in done_infos)


def test_monitor_records_raw_returns_under_reward_normalization(tmp_path) -> None:
    # Acrobot: reward -1 per step, 0 on the terminal step; VecNormalize scales what the agent sees.
    spec = load_suite("paper").spec("Acrobot-v1", "constant", 0, {"n_envs": 2, "n_steps": 32})
    venv = make_vec_env(spec, monitor_path=tmp_path / "monitor.csv")
    venv.seed(0)
    venv.reset()
    scaled = []
    for _ in range(600):
        _, rewards, _, _ = venv.step(np.array([venv.action_space.sample() for _ in range(2)]))
        scaled.extend(rewards)
    venv.close()
    assert not np.allclose(np.abs(scaled), 1.0) and not np.allclose(scaled, 0.0)  # the agent saw scaled rewards
    lines = (tmp_path / "monitor.csv").read_text().splitlines()
    assert lines[0].startswith('#{"t_start"') and '"env_id": "Acrobot-v1"' in lines[0]
    assert lines[1] == "r,l,t,timestep,env"
    rows = [line.split(",") for line in lines[2:]]
    assert len(rows) >= 2
    for r, length, _, timestep, env in rows:
        assert float(r) == -int(length) or float(r) == -(int(length) - 1)  # raw: one -1 per non-terminal step
        assert int(timestep) % 2 == 0 and 0 < int(timestep) <= 1200 and env in ("0", "1")


def test_episode_stamp_counts_global_steps() -> None:
    from stable_baselines3.common.vec_env import DummyVecEnv

    venv = EpisodeStamp(DummyVecEnv([lambda: gym.make("CartPole-v1")] * 3))
    venv.seed(0)
    venv.reset()
    for step in range(1, 60):
        _, _, dones, infos = venv.step(np.ones(3, dtype=int))  # always push right: episodes end fast
        for index in np.flatnonzero(dones):
            assert infos[index]["timestep"] == 3 * step and infos[index]["env"] == index


@pytest.mark.parametrize("env_id", ["HopperBulletEnv-v0", "Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0"])
def test_pybullet_env_has_the_time_feature(env_id: str) -> None:
    spec = load_suite("paper").spec(env_id, "constant", 0, {"n_envs": 1, "n_steps": 128})
    venv = make_vec_env(spec, for_evaluation=True)
    obs = venv.reset()
    raw_dim = gym.make(env_id).observation_space.shape[0]
    assert obs.shape == (1, raw_dim + 1)  # TimeFeatureWrapper appends the remaining-time feature
    venv.close()
