"""clipdecay.bullet: the batched walker methods give pybullet_envs_gymnasium's numbers, bit for bit."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from clipdecay import bullet
from clipdecay.registry import check_env_id, make_env

WALKERS = ["HopperBulletEnv-v0", "Walker2DBulletEnv-v0", "HalfCheetahBulletEnv-v0", "AntBulletEnv-v0"]


def _library_env(env_id: str) -> gym.Env:
    check_env_id(env_id)  # registers the PyBullet ids
    return gym.make(env_id)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", WALKERS)
def test_walker_steps_exactly_as_the_library_through_resets(env_id: str) -> None:
    library, ours = _library_env(env_id), make_env(env_id)
    assert "calc_state" in vars(ours.unwrapped.robot), "make_env should have sped this walker up"
    assert "calc_state" not in vars(library.unwrapped.robot)
    rng = np.random.default_rng(0)
    obs_library, obs_ours = library.reset(seed=7)[0], ours.reset(seed=7)[0]
    np.testing.assert_array_equal(obs_ours, obs_library)
    episodes = 0
    for step in range(2100):  # HalfCheetah ends mostly at its 1000-step limit
        # beyond [-1, 1] too, so that the clipping of the action is compared as well
        action = rng.uniform(-1.5, 1.5, library.action_space.shape).astype(np.float32)
        obs_library, reward_library, terminated, truncated, _ = library.step(action)
        obs_ours, reward_ours, terminated_ours, truncated_ours, _ = ours.step(action)
        np.testing.assert_array_equal(obs_ours, obs_library, err_msg=f"observation differs at step {step}")
        assert (reward_ours, terminated_ours, truncated_ours) == (reward_library, terminated, truncated), step
        robot_library, robot_ours = library.unwrapped.robot, ours.unwrapped.robot
        assert robot_ours.body_xyz == robot_library.body_xyz and robot_ours.body_rpy == robot_library.body_rpy
        if terminated or truncated:
            episodes += 1
            np.testing.assert_array_equal(ours.reset()[0], library.reset()[0])
    assert obs_library.dtype == obs_ours.dtype
    assert episodes >= 2, "episodes should end within the steps, so that resets are compared too"
    library.close()
    ours.close()


def test_robots_that_override_the_methods_keep_their_own() -> None:
    env = _library_env("HumanoidBulletEnv-v0")  # Humanoid has its own apply_action
    assert not bullet.speed_up(env)
    assert "apply_action" not in vars(env.unwrapped.robot)
    env.close()


def test_another_library_version_keeps_the_library_methods(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(bullet, "CHECKED_VERSION", "0.0.0")
    env = make_env("HopperBulletEnv-v0")
    assert "calc_state" not in vars(env.unwrapped.robot)
    env.close()
