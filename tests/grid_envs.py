"""Gymnasium ids that make a run fail, for the runner's failure-isolation tests.

Imported by the test and, through ``gym_packages``, by every grid worker (rl-zoo3's
``--gym-packages``): importing this module registers the ids.
"""

import gymnasium as gym
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

EXPLODING = "ExplodingCartPole-v0"
NAN_REWARD = "NaNRewardCartPole-v0"
SEED_1_EXPLODING = "SeedOneExplodingCartPole-v0"
FAIL_AFTER_STEPS = 300


class ExplodingCartPole(CartPoleEnv):
    """CartPole that raises after ``FAIL_AFTER_STEPS`` steps: a run that crashes mid-training."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._steps = 0

    def step(self, action):
        self._steps += 1
        if self._steps > FAIL_AFTER_STEPS:
            raise RuntimeError("ExplodingCartPole: the simulator blew up (on purpose)")
        return super().step(action)


class NaNRewardCartPole(CartPoleEnv):
    """CartPole whose rewards are NaN: a run whose returns are not finite."""

    def step(self, action):
        obs, _, terminated, truncated, info = super().step(action)
        return obs, float("nan"), terminated, truncated, info


class SeedOneExplodingCartPole(ExplodingCartPole):
    """ExplodingCartPole when reset with seed 1, CartPole otherwise: one bad member of a group."""

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._explodes = seed == 1
        return super().reset(seed=seed, options=options)

    def step(self, action):
        return super().step(action) if getattr(self, "_explodes", False) else CartPoleEnv.step(self, action)


for env_id, entry_point in (
    (EXPLODING, ExplodingCartPole),
    (NAN_REWARD, NaNRewardCartPole),
    (SEED_1_EXPLODING, SeedOneExplodingCartPole),
):
    if env_id not in gym.registry:
        gym.register(id=env_id, entry_point=entry_point, max_episode_steps=500)
