"""The SB3 vector environment of a RunSpec, wrapped as the paper's rl-baselines3-zoo runs wrapped it.

Wrapper stack, inside out (the order matters):

1. ``gymnasium.make(env_id)`` (its TimeLimit included), then sb3-contrib's ``TimeFeatureWrapper``
   when the spec asks (the paper's PyBullet settings);
2. ``DummyVecEnv`` (rl-zoo3's default vector env);
3. ``EpisodeStamp`` + ``VecMonitor``: ``monitor.csv`` gets one row per finished episode with its raw
   return (before any normalization), the global env step at which it ended and its vector index;
4. ``VecNormalize`` (observations and/or rewards) when the spec asks;
5. ``ReturnsGoOnAtCuts`` when ``normalize_reward_reset`` is ``termination``: VecNormalize's running
   discounted return goes on through a time-limit cut, as Gymnasium's ``NormalizeReward`` (CleanRL's)
   keeps it;
6. ``TimeoutsAsTerminal`` when ``bootstrap_timeouts`` is false: SB3 >= 1.4 bootstraps the value
   where ``info["TimeLimit.truncated"]`` is set; removing the flag makes a time-limit cut a terminal
   state, which is what SB3 0.10/0.11 (the paper's) did.

Used by the sb3 engine and by the jax engine's host-stepped path. The Gymnasium ids themselves
(``Pendulum-v0``, the PyBullet ids) and the checks of an id and its spaces are in ``clipdecay.registry``,
which needs no SB3.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor, VecNormalize

from clipdecay.registry import make_env

if TYPE_CHECKING:
    from clipdecay.spec import RunSpec


def make_single_env(spec: RunSpec) -> gym.Env:
    """One environment with the spec's per-env wrappers (TimeFeatureWrapper)."""
    env = make_env(spec.env_id)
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


class ReturnsGoOnAtCuts(VecEnvWrapper):
    """Around a ``VecNormalize``: where a time limit cut the episode, its running discounted return is
    put back to what it was before ``VecNormalize`` set it to 0, so that it restarts at terminations only.

    Gymnasium's ``NormalizeReward``, which CleanRL uses, computes ``returns = returns * gamma * (1 -
    terminated) + reward``: a cut does not restart it. (At a termination Gymnasium restarts the return
    before adding that step's reward, VecNormalize after; that difference stays.) The statistics, and
    so ``vecnormalize.pkl``, remain VecNormalize's own: this wrapper only writes ``returns``.
    """

    def __init__(self, venv: VecNormalize):
        super().__init__(venv)
        self.vec_normalize = venv

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        returns = self.vec_normalize.returns.copy()
        obs, rewards, dones, infos = self.venv.step_wait()
        for index in np.flatnonzero(dones):
            if infos[index].get("TimeLimit.truncated", False):
                # VecNormalize._update_reward: returns * gamma + reward, before it set the done env's to 0
                gamma, reward = self.vec_normalize.gamma, self.vec_normalize.old_reward[index]
                self.vec_normalize.returns[index] = returns[index] * gamma + reward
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
        if spec.normalize_reward_reset == "termination":
            venv = ReturnsGoOnAtCuts(venv)
    if not spec.bootstrap_timeouts:
        venv = TimeoutsAsTerminal(venv)
    if for_evaluation:
        venv.seed(spec.seed)
    return venv
