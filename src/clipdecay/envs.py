"""The vector environment of a RunSpec, wrapped as the paper's rl-baselines3-zoo runs wrapped it.

Wrapper stack, inside out (the order matters):

1. ``gymnasium.make(env_id)`` (its TimeLimit included), then sb3-contrib's ``TimeFeatureWrapper``
   when the spec asks (the paper's PyBullet settings);
2. ``DummyVecEnv`` (rl-zoo3's default vector env);
3. ``EpisodeStamp`` + ``VecMonitor``: ``monitor.csv`` gets one row per finished episode with its raw
   return (before any normalization), the global env step at which it ended and its vector index;
4. ``VecNormalize`` (observations and/or rewards) when the spec asks;
5. ``TimeoutsAsTerminal`` when ``bootstrap_timeouts`` is false: SB3 >= 1.4 bootstraps the value
   where ``info["TimeLimit.truncated"]`` is set; removing the flag makes a time-limit cut a terminal
   state, which is what SB3 0.10/0.11 (the paper's) did.

``Pendulum-v0`` is registered when this module is imported (the Gymnasium convention for a package
of environments: ``import clipdecay.envs`` then ``gymnasium.make("Pendulum-v0")``, or rl-zoo3's
``--gym-packages clipdecay.envs``): gym < 0.21's pendulum, which integrates the angle with the new
angular velocity *before* clipping it to ``max_speed`` (Pendulum-v1 clips first). The PyBullet ids
come from ``pybullet_envs_gymnasium``, imported on first use.
"""

from __future__ import annotations

import difflib
import functools
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.pendulum import PendulumEnv, angle_normalize
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor, VecNormalize

if TYPE_CHECKING:
    from clipdecay.spec import RunSpec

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
    gym.register(id=PENDULUM_V0, entry_point="clipdecay.envs:PendulumV0Env", max_episode_steps=200)


@functools.cache
def _register_pybullet() -> None:
    import pybullet_envs_gymnasium  # noqa: F401  (registers HopperBulletEnv-v0 and the others)


def check_env_id(env_id: str) -> None:
    """Raise ``ValueError`` naming close matches when ``env_id`` is no registered Gymnasium id."""
    if env_id not in gym.registry and "Bullet" in env_id:
        _register_pybullet()
    if env_id in gym.registry:
        return
    _register_pybullet()
    if env_id in gym.registry:
        return
    close = difflib.get_close_matches(env_id, list(gym.registry), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise ValueError(f"unknown Gymnasium environment {env_id!r}{hint}")


def _make(env_id: str) -> gym.Env:
    check_env_id(env_id)
    with warnings.catch_warnings():
        # gymnasium calls Pendulum-v0 "out of date" because v1 exists; here v0 is the point
        warnings.filterwarnings("ignore", message=".*Pendulum-v0 is out of date", category=DeprecationWarning)
        return gym.make(env_id)


@functools.cache
def env_spaces(env_id: str) -> tuple[gym.Space, gym.Space]:
    """The observation and action spaces of ``env_id`` (one env made and closed, once per process)."""
    env = _make(env_id)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def check_spaces(spec: RunSpec) -> None:
    """Raise ``ValueError`` naming the field when ``spec`` asks for what its env's spaces rule out:
    gSDE (``use_sde``) needs a Box action space (SB3's PPO refuses it otherwise, once it is built)."""
    action_space = env_spaces(spec.env_id)[1]
    if spec.use_sde and not isinstance(action_space, gym.spaces.Box):
        raise ValueError(f"use_sde: gSDE needs a continuous (Box) action space; {spec.env_id} has {action_space}")


def make_single_env(spec: RunSpec) -> gym.Env:
    """One environment with the spec's per-env wrappers (TimeFeatureWrapper)."""
    env = _make(spec.env_id)
    if spec.time_feature:
        from sb3_contrib.common.wrappers import TimeFeatureWrapper

        env = TimeFeatureWrapper(env, max_steps=env.spec.max_episode_steps or 1000)
    return env


class EpisodeStamp(VecEnvWrapper):
    """Adds ``timestep`` (global env steps so far, as SB3's ``num_timesteps`` counts them) and ``env``
    (vector index) to the info of every finished episode, for ``VecMonitor`` to write."""

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self.timestep = 0

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        self.timestep += self.num_envs
        for index in np.flatnonzero(dones):
            infos[index]["timestep"] = self.timestep
            infos[index]["env"] = int(index)
        return obs, rewards, dones, infos


class TimeoutsAsTerminal(VecEnvWrapper):
    """Makes a time-limit cut terminal for SB3, as SB3 0.10/0.11 treated it (no value bootstrap)."""

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        for index in np.flatnonzero(dones):
            infos[index].pop("TimeLimit.truncated", None)
        return obs, rewards, dones, infos


def make_vec_env(spec: RunSpec, monitor_path: Path | None = None, for_evaluation: bool = False) -> VecEnv:
    """The vector env of ``spec``, with the wrapper stack above.

    Training (default): ``spec.n_envs`` copies, episodes written to ``monitor_path``. Seeding is left
    to the algorithm (SB3's ``PPO(seed=...)`` seeds env ``i`` with ``seed + i``).

    ``for_evaluation``: one copy, as rl-zoo3 makes its evaluation env: the same wrappers (SB3's
    ``sync_envs_normalization`` walks both stacks in step), with a ``VecNormalize`` that neither
    updates its statistics (they are copied from the training env before each evaluation) nor
    scales rewards, seeded with the run's seed.
    """
    n_envs = 1 if for_evaluation else spec.n_envs
    venv: VecEnv = DummyVecEnv([functools.partial(make_single_env, spec) for _ in range(n_envs)])
    stamped = EpisodeStamp(venv)
    stamped.spec = gym.spec(spec.env_id)  # VecMonitor writes its id into monitor.csv's first line
    venv = VecMonitor(
        stamped,
        filename=str(monitor_path) if monitor_path is not None else None,
        info_keywords=("timestep", "env"),
    )
    if spec.normalize_obs or spec.normalize_reward:
        venv = VecNormalize(
            venv,
            training=not for_evaluation,
            norm_obs=spec.normalize_obs,
            norm_reward=spec.normalize_reward and not for_evaluation,
            gamma=spec.gamma,
        )
    if not spec.bootstrap_timeouts:
        venv = TimeoutsAsTerminal(venv)
    if for_evaluation:
        venv.seed(spec.seed)
    return venv
