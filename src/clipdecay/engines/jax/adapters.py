"""From a RunSpec to the jax engine's data: ``ppo.Config`` (static), ``ppo.Member`` (per run), keys.

Used by the compiled path (``driver.py``) and the host-stepped path (``host.py``) alike.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp

from clipdecay.engines.jax import ppo, schedules
from clipdecay.spec import RunSpec

EVAL_STREAM = 0xE7A1  # fold_in(PRNGKey(seed), EVAL_STREAM): the evaluation's key stream, apart from training's


def config_from_spec(
    spec: RunSpec, observation_size: int, discrete: bool, action_dim: int, low: Any, high: Any
) -> ppo.Config:
    """The static ``ppo.Config`` of ``spec`` on an env with these spaces."""
    return ppo.Config(
        observation_size=observation_size,
        discrete=discrete,
        action_dim=action_dim,
        action_low=tuple(float(x) for x in low),
        action_high=tuple(float(x) for x in high),
        n_envs=spec.n_envs,
        n_steps=spec.n_steps,
        batch_size=spec.batch_size,
        n_epochs=spec.n_epochs,
        gamma=spec.gamma,
        gae_lambda=spec.gae_lambda,
        ent_coef=spec.ent_coef,
        vf_coef=spec.vf_coef,
        clip_range_vf=spec.clip_range_vf,
        value_clip_loss=spec.value_clip_loss,
        max_grad_norm=spec.max_grad_norm,
        normalize_advantage=spec.normalize_advantage,
        use_sde=spec.use_sde,
        sde_sample_freq=spec.sde_sample_freq,
        net_arch_pi=tuple(spec.net_arch_pi),
        net_arch_vf=tuple(spec.net_arch_vf),
        activation=spec.activation,
        ortho_init=spec.ortho_init,
        log_std_init=spec.log_std_init,
        normalize_obs=spec.normalize_obs,
        normalize_reward=spec.normalize_reward,
        normalize_reward_reset=spec.normalize_reward_reset,
        bootstrap_timeouts=spec.bootstrap_timeouts,
    )


def member_of(spec: RunSpec) -> ppo.Member:
    """The per-run data of ``spec``: its seed's key, its clip schedule and its learning-rate schedule."""
    return ppo.Member(
        key=jax.random.PRNGKey(spec.seed),
        total_timesteps=jnp.int32(spec.total_timesteps),
        clip_range=schedules.params(spec.clip_range),
        learning_rate=schedules.params(spec.learning_rate),
    )


def eval_key(spec: RunSpec) -> jax.Array:
    """The base key of the evaluations of ``spec`` (each evaluation folds in its env-step count)."""
    return jax.random.fold_in(jax.random.PRNGKey(spec.seed), EVAL_STREAM)


def spaces_config(spec: RunSpec, env: Any) -> ppo.Config:
    """The ``ppo.Config`` of ``spec`` on ``env``'s spaces (a flat Box observation; Discrete or flat Box
    actions, which ``check_spec`` has made sure of)."""
    obs_space, action_space = env.observation_space, env.action_space
    if isinstance(action_space, gym.spaces.Discrete):
        return config_from_spec(spec, obs_space.shape[0], True, int(action_space.n), (), ())
    return config_from_spec(spec, obs_space.shape[0], False, action_space.shape[0], action_space.low, action_space.high)
