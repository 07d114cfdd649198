"""JAX environments for the jax engine: single-env, functional, compiled end to end.

``make_jax_env(env_id)`` gives a ``JaxEnv`` whose ``reset(key) -> (state, obs)`` and
``step(key, state, action) -> StepOutput`` are pure functions of one environment; the PPO vmaps them
over its ``n_envs`` (and over seeds) and scans them over a rollout. ``step`` behaves like one slot of
the SB3 stack the sb3 engine trains on, ``gymnasium.make(env_id)`` (its ``TimeLimit`` included) inside
SB3's ``DummyVecEnv``:

* the time limit truncates when the elapsed steps reach ``max_episode_steps``
  (Gymnasium's ``TimeLimit``: ``if self._elapsed_steps >= self._max_episode_steps: truncated = True``,
  https://github.com/Farama-Foundation/Gymnasium/blob/v1.3.0/gymnasium/wrappers/common.py);
* ``truncated`` is SB3's ``info["TimeLimit.truncated"] = truncated and not terminated``: a step that
  both terminates and hits the limit is a termination
  (https://github.com/DLR-RM/stable-baselines3/blob/v2.9.2/stable_baselines3/common/vec_env/dummy_vec_env.py);
* after a done (terminated or truncated) the env resets at once: ``state``/``obs`` are the new
  episode's, ``final_obs`` is the observation the step reached (DummyVecEnv's
  ``info["terminal_observation"]``).

CartPole-v1, Acrobot-v1 and Pendulum-v1 use gymnax's dynamics (``step_env`` and ``reset_env``; not
gymnax's own ``step``, whose auto-reset hides the final observation in ``info`` and whose
``truncated`` is also set on a step that terminates). Pendulum-v0 is written here after
``clipdecay.registry.PendulumV0Env`` (gym < 0.21's integration order) on gymnax's pendulum state and reset.

Checked against Gymnasium 1.3.0 (``gymnasium/envs/classic_control/{cartpole,acrobot,pendulum}.py``) and
gymnax 1.0.1 (``gymnax/environments/classic_control/*.py``); what differs and what is done about it:

1. Time limit and the terminated/truncated split: gymnax's ``is_truncated`` (``time >=
   max_steps_in_episode``) agrees with ``TimeLimit``, but gymnax reports ``truncated`` on a step that
   also terminated. Here ``truncated = time >= max_episode_steps and not terminated`` (SB3's flag), and
   the limits are Gymnasium's registered ones (CartPole-v1 500, Acrobot-v1 500, Pendulum-v1 200;
   Pendulum-v0 200 as ``clipdecay.registry`` registers it), not gymnax's params.
2. CartPole reward: gymnax pays ``1 - prev_terminal`` (0 for a step taken *from* a terminal state);
   Gymnasium pays 1 on every step including the terminating one (and 0 after it, with a warning). The
   auto-reset here never steps a terminal state, so the reward is 1 on every step, as in Gymnasium.
3. Acrobot reward: both pay -1 per step and 0 on the step that reaches the goal (Gymnasium
   ``reward = -1.0 if not terminated else 0.0``, gymnax ``-1.0 * (1 - done_angle)``): no difference.
4. Acrobot angle wrap: gymnax's ``wrap`` maps an angle of exactly +pi to -pi (``go_down = x >=
   big_m``); Gymnasium's keeps +pi (``while x > M``). It matters only for an angle that lands exactly
   on float pi, and there only the sign of sin(pi) ~ 1e-7 in the observation: left as it is.
5. Precision: Gymnasium integrates in float64 (CartPole's state, Acrobot's RK4 from a float32 reset
   state, Pendulum's state) and casts observations to float32; here everything is float32 (JAX's
   default, x64 off). One step agrees to float32 rounding (~1e-6 relative); a free-running trajectory
   drifts apart over many steps (fast in chaotic Acrobot), which changes no distribution.
6. Pendulum-v1: gymnax's step is Gymnasium's v1 (clip the speed, then integrate the angle), same
   reward, g = 10, reset uniform in theta [-pi, pi], theta_dot [-1, 1]: no difference. Pendulum-v0
   integrates the angle with the unclipped speed and then clips it (``clipdecay.registry.PendulumV0Env``;
   gym 0.17 wrote the gravity term as ``-3 * g / (2 * l) * np.sin(th + np.pi)``, equal to
   ``sin(th)`` up to rounding; we follow ``clipdecay.registry``, which writes ``sin(th)``).
7. Observations: gymnax returns float32 arrays built from float32 state, as Gymnasium's float32
   observation spaces say; every observation is cast to float32 here in any case. The env state's
   leaves are made strongly typed (int32 ``time``, float32 others) so that ``reset``'s state and
   ``step``'s state are the same pytree type (``lax.scan`` carries need that; gymnax's reset leaves
   Python ints and weakly typed floats in it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import gymnax
import jax
import jax.numpy as jnp
from gymnax.environments.classic_control.pendulum import EnvParams as PendulumParams
from gymnax.environments.classic_control.pendulum import EnvState as PendulumState
from gymnax.environments.classic_control.pendulum import angle_normalize

JAX_ENV_IDS: tuple[str, ...] = ("CartPole-v1", "Acrobot-v1", "Pendulum-v1", "Pendulum-v0")

# Gymnasium's registered time limits (gymnasium/envs/__init__.py: CartPole-v1 and Acrobot-v1 500,
# Pendulum-v1 200) and clipdecay.registry's Pendulum-v0 (200, gym < 0.21's). Not gymnax's params: the
# limit is the Gymnasium registration's, whatever gymnax's default is.
MAX_EPISODE_STEPS: dict[str, int] = {"CartPole-v1": 500, "Acrobot-v1": 500, "Pendulum-v1": 200, "Pendulum-v0": 200}

# The gymnax environment whose dynamics (or, for Pendulum-v0, state and reset) each id uses.
_GYMNAX_IDS: dict[str, str] = {
    "CartPole-v1": "CartPole-v1",
    "Acrobot-v1": "Acrobot-v1",
    "Pendulum-v1": "Pendulum-v1",
    "Pendulum-v0": "Pendulum-v1",
}


class StepOutput(NamedTuple):
    """One step of one environment, auto-reset included (all leaves are JAX arrays)."""

    state: Any  # env state after the step; after a done, the state of the NEW episode (auto-reset)
    obs: jax.Array  # float32 observation to act on next (the new episode's first obs after a done)
    reward: jax.Array  # float32 scalar, raw
    terminated: jax.Array  # bool: a true terminal state (pole fell, goal reached)
    truncated: jax.Array  # bool: cut by the time limit and NOT terminated (SB3's TimeLimit.truncated)
    final_obs: jax.Array  # the observation the step reached, before any auto-reset (== obs when not done)


@dataclass(frozen=True)
class JaxEnv:
    """A JAX environment: its spaces, its time limit and two pure functions of one env.

    ``reset(key) -> (state, obs)``; ``step(key, state, action) -> StepOutput``. The action is an int32
    scalar for a discrete env and a float32 array of shape ``(len(action_low),)`` for a continuous
    one (clipped to ``[action_low, action_high]`` inside ``step`` as well as by the caller).
    """

    env_id: str
    observation_size: int
    discrete: bool
    n_actions: int  # discrete: number of actions; continuous: 0
    action_low: tuple[float, ...]  # continuous: Box bounds (empty for discrete)
    action_high: tuple[float, ...]
    max_episode_steps: int
    reset: Callable[[jax.Array], tuple[Any, jax.Array]]
    step: Callable[[jax.Array, Any, jax.Array], StepOutput]


def is_jax_env(env_id: str) -> bool:
    """Whether ``env_id`` has a JAX implementation here (the jax engine then compiles the whole run)."""
    return env_id in JAX_ENV_IDS


def make_jax_env(env_id: str) -> JaxEnv:
    """The ``JaxEnv`` of ``env_id``, one of ``JAX_ENV_IDS``; ``ValueError`` naming those otherwise."""
    if not is_jax_env(env_id):
        raise ValueError(f"no JAX implementation of {env_id!r}; JAX environments: {', '.join(JAX_ENV_IDS)}")
    gymnax_env, params = gymnax.make(_GYMNAX_IDS[env_id])
    step_env = _pendulum_v0_step_env if env_id == "Pendulum-v0" else gymnax_env.step_env
    action_space = gymnax_env.action_space(params)
    discrete = hasattr(action_space, "n")
    if discrete:
        action_low: tuple[float, ...] = ()
        action_high: tuple[float, ...] = ()
    else:
        action_low = tuple(float(x) for x in jnp.broadcast_to(action_space.low, action_space.shape))
        action_high = tuple(float(x) for x in jnp.broadcast_to(action_space.high, action_space.shape))
    max_episode_steps = MAX_EPISODE_STEPS[env_id]

    def prepare_action(action: jax.Array) -> jax.Array:
        if discrete:
            return jnp.asarray(action, dtype=jnp.int32)
        # SB3 clips a continuous action to the Box before env.step (OnPolicyAlgorithm.collect_rollouts);
        # clipping again here costs nothing and keeps the env's contract on its own.
        return jnp.clip(jnp.asarray(action, dtype=jnp.float32), jnp.array(action_low), jnp.array(action_high))

    def reset(key: jax.Array) -> tuple[Any, jax.Array]:
        obs, state = gymnax_env.reset_env(key, params)
        return _strongly_typed(state), jnp.asarray(obs, dtype=jnp.float32)

    def step(key: jax.Array, state: Any, action: jax.Array) -> StepOutput:
        key_step, key_reset = jax.random.split(key)
        obs_reached, state_reached, reward, terminated, _ = step_env(key_step, state, prepare_action(action), params)
        state_reached = _strongly_typed(state_reached)
        obs_reached = jnp.asarray(obs_reached, dtype=jnp.float32)
        terminated = jnp.asarray(terminated, dtype=jnp.bool_)
        # TimeLimit: truncate at elapsed >= limit; SB3 reports the cut only when the step did not terminate
        truncated = jnp.logical_and(state_reached.time >= max_episode_steps, jnp.logical_not(terminated))
        done = jnp.logical_or(terminated, truncated)
        # DummyVecEnv resets a done env inside step and returns the new episode's first observation;
        # under jit both branches are computed and one is selected
        state_new, obs_new = reset(key_reset)
        next_state = jax.tree.map(lambda new, reached: jnp.where(done, new, reached), state_new, state_reached)
        return StepOutput(
            state=next_state,
            obs=jnp.where(done, obs_new, obs_reached),
            reward=jnp.asarray(reward, dtype=jnp.float32).reshape(()),
            terminated=terminated,
            truncated=truncated,
            final_obs=obs_reached,
        )

    return JaxEnv(
        env_id=env_id,
        observation_size=int(gymnax_env.observation_space(params).shape[0]),
        discrete=discrete,
        n_actions=int(action_space.n) if discrete else 0,
        action_low=action_low,
        action_high=action_high,
        max_episode_steps=max_episode_steps,
        reset=reset,
        step=step,
    )


def _strongly_typed(state: Any) -> Any:
    """The env state with int32 / float32 leaves that are not weakly typed (see item 7 above)."""

    def leaf(x: Any) -> jax.Array:
        x = jnp.asarray(x)
        return x.astype(jnp.int32 if jnp.issubdtype(x.dtype, jnp.integer) else jnp.float32)

    return jax.tree.map(leaf, state)


def _pendulum_v0_step_env(
    key: jax.Array, state: PendulumState, action: jax.Array, params: PendulumParams
) -> tuple[jax.Array, PendulumState, jax.Array, jax.Array, dict[str, Any]]:
    """gym < 0.21's Pendulum-v0 step in gymnax's ``step_env`` form, after ``clipdecay.registry.PendulumV0Env``.

    The cost uses the state before the step; the angle moves with the new, *unclipped* angular
    velocity, which is clipped to ``max_speed`` afterwards (Pendulum-v1 clips first). Never terminates.
    """
    del key  # deterministic dynamics
    u = jnp.clip(action, -params.max_torque, params.max_torque)[0]
    costs = angle_normalize(state.theta) ** 2 + 0.1 * state.theta_dot**2 + 0.001 * u**2
    g, m, length, dt = params.g, params.m, params.l, params.dt
    new_theta_dot = state.theta_dot + (3 * g / (2 * length) * jnp.sin(state.theta) + 3.0 / (m * length**2) * u) * dt
    new_theta = state.theta + new_theta_dot * dt  # v0: the unclipped velocity moves the angle
    new_theta_dot = jnp.clip(new_theta_dot, -params.max_speed, params.max_speed)
    new_state = state.replace(theta=new_theta, theta_dot=new_theta_dot, last_u=u, time=state.time + 1)
    obs = jnp.array([jnp.cos(new_theta), jnp.sin(new_theta), new_theta_dot])
    return obs, new_state, -costs, jnp.array(False), {}
