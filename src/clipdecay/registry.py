"""The Gymnasium ids clipdecay runs, and their checks: gymnasium only (no SB3, no engine).

``spec.py`` checks every ``env_id`` here when a spec is built; the engines' ``check_spec`` check the
spaces here. ``Pendulum-v0`` is registered when this module is imported: gym < 0.21's pendulum,
which integrates the angle with the new angular velocity *before* clipping it to ``max_speed``
(Pendulum-v1 clips first). Users import ``clipdecay.envs`` for it, the Gymnasium convention for a
package of environments (``gymnasium.make("Pendulum-v0")``, rl-zoo3's ``--gym-packages
clipdecay.envs``). The PyBullet ids come from ``pybullet_envs_gymnasium``, imported on first use.
"""

from __future__ import annotations

import difflib
import functools
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize

from clipdecay import bullet
from clipdecay.extras import MissingExtra, is_missing

PENDULUM_V0 = "Pendulum-v0"


class PendulumV0Env(PendulumEnv):
    """Pendulum as gym < 0.21 had it (``Pendulum-v0``): the paper's task.

    The one difference from Pendulum-v1 is the order in the integration step: v0 moves the angle
    with the *unclipped* new angular velocity and clips the velocity afterwards
    (gym 0.17 ``pendulum.py``: ``newth = th + newthdot * dt; newthdot = np.clip(newthdot, ...)``).
    Reward, g = 10, torque and speed limits and the 200-step limit are those of v1.
    """

    def step(self, u: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        th, thdot = self.state
        g, m, length, dt = self.g, self.m, self.l, self.dt
        u = np.clip(u, -self.max_torque, self.max_torque)[0]
        self.last_u = u
        costs = angle_normalize(th) ** 2 + 0.1 * thdot**2 + 0.001 * (u**2)
        newthdot = thdot + (3 * g / (2 * length) * np.sin(th) + 3.0 / (m * length**2) * u) * dt
        newth = th + newthdot * dt  # v0: the angle moves with the velocity before it is clipped
        newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
        self.state = np.array([newth, newthdot])
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), -costs, False, False, {}


if PENDULUM_V0 not in gym.registry:
    gym.register(id=PENDULUM_V0, entry_point="clipdecay.registry:PendulumV0Env", max_episode_steps=200)


@functools.cache
def _register_pybullet() -> bool:
    """Register the PyBullet ids (``HopperBulletEnv-v0`` and the others); False without the bullet extra."""
    try:
        import pybullet_envs_gymnasium  # noqa: F401
    except ModuleNotFoundError as err:
        if is_missing(err, "bullet"):
            return False
        raise
    return True


def _is_pybullet_id(env_id: str) -> bool:
    return "Bullet" in env_id


def check_env_id(env_id: str) -> None:
    """Raise ``ValueError`` naming close matches when ``env_id`` is no registered Gymnasium id.

    Without the bullet extra a PyBullet id (one with ``Bullet`` in it) cannot be looked up, and passes
    here, so that a suite of PyBullet and other tasks still loads for its other tasks; making its env
    (``make_env``, which every engine's ``check_spec`` does first) raises ``MissingExtra``.
    """
    if env_id in gym.registry:
        return
    if _register_pybullet():
        if env_id in gym.registry:
            return
    elif _is_pybullet_id(env_id):
        return
    close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ValueError(f"unknown Gymnasium environment {env_id!r}{hint}")


def make_env(env_id: str) -> gym.Env:
    """``gymnasium.make(env_id)`` of a checked id (``check_env_id``), its TimeLimit included. A
    PyBullet walker (Hopper, Walker2D, HalfCheetah, Ant) gets ``clipdecay.bullet``'s batched robot
    methods: the same observations and rewards, bit for bit, in less time (docs/performance.md,
    "PyBullet: the env step").

    :raises MissingExtra: for a PyBullet id without the bullet extra, a MuJoCo one without the mujoco extra.
    """
    check_env_id(env_id)
    if _is_pybullet_id(env_id) and not _register_pybullet():
        raise MissingExtra(f"the PyBullet task {env_id}", "bullet")
    with warnings.catch_warnings():
        # gymnasium calls Pendulum-v0 "out of date" because v1 exists; here v0 is the point
        warnings.filterwarnings("ignore", message=".*Pendulum-v0 is out of date", category=DeprecationWarning)
        try:
            env = gym.make(env_id)
        except gym.error.DependencyNotInstalled:
            if str(gym.spec(env_id).entry_point).startswith("gymnasium.envs.mujoco"):
                raise MissingExtra(f"the MuJoCo task {env_id}", "mujoco") from None
            raise
    if _is_pybullet_id(env_id):
        bullet.speed_up(env)
    return env


@functools.cache
def env_spaces(env_id: str) -> tuple[gym.Space, gym.Space]:
    """The observation and action spaces of ``env_id`` (one env made and closed, once per process)."""
    env = make_env(env_id)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def check_spaces(env_id: str, use_sde: bool) -> None:
    """Raise ``ValueError`` naming the field when a spec asks for what its env's spaces rule out, for
    every engine: gSDE (``use_sde``) needs a Box action space (SB3's PPO refuses it otherwise, once it
    is built; the jax engine's gSDE is SB3's)."""
    action_space = env_spaces(env_id)[1]
    if use_sde and not isinstance(action_space, gym.spaces.Box):
        raise ValueError(
            f"use_sde: gSDE needs a continuous (Box) action space; {env_id} has {action_space}; set use_sde=false"
        )
