"""The jax engine's environments and normalization against real Gymnasium and real SB3.

Environments: from identical states, the same actions give the same observations, rewards and
terminations as ``gymnasium.make(env_id)`` (float32 tolerance; the state is re-synced from Gymnasium
every step so float64-vs-float32 drift does not accumulate, plus a short free-running stretch); the
time limit, SB3's terminated/truncated split and the auto-reset; jit + vmap.

Normalization: the same stream of observations, rewards and dones through SB3's ``VecNormalize`` and
through ``clipdecay.engines.jax.normalize`` gives the same normalized values and statistics.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from stable_baselines3.common.running_mean_std import RunningMeanStd as SB3RunningMeanStd
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize

from clipdecay.engines.jax.envs import JAX_ENV_IDS, JaxEnv, is_jax_env, make_jax_env
from clipdecay.engines.jax.normalize import (
    Normalizer,
    init_normalizer,
    normalize_obs,
    running_mean_std,
    update_and_normalize_reward,
    update_obs,
    update_running_mean_std,
)
from clipdecay.registry import check_env_id

# The physical state of each env, in Gymnasium's ``env.unwrapped.state`` order, as gymnax names it.
STATE_FIELDS: dict[str, tuple[str, ...]] = {
    "CartPole-v1": ("x", "x_dot", "theta", "theta_dot"),
    "Acrobot-v1": ("joint_angle1", "joint_angle2", "velocity_1", "velocity_2"),
    "Pendulum-v1": ("theta", "theta_dot"),
    "Pendulum-v0": ("theta", "theta_dot"),
}
# Gymnasium's reset distributions: uniform in [-bound, bound] per state component.
RESET_BOUNDS: dict[str, tuple[float, ...]] = {
    "CartPole-v1": (0.05,) * 4,
    "Acrobot-v1": (0.1,) * 4,
    "Pendulum-v1": (np.pi, 1.0),
    "Pendulum-v0": (np.pi, 1.0),
}
# float32 (JAX) against float64 (Gymnasium) after one step from the same float32-rounded state
ONE_STEP = {"rtol": 1e-5, "atol": 1e-5}


@functools.cache
def jax_env(env_id: str) -> tuple[JaxEnv, Callable[..., Any]]:
    """The env and its jitted step, compiled once for all the tests of this file."""
    env = make_jax_env(env_id)
    return env, jax.jit(env.step)


def gym_make(env_id: str) -> gym.Env:
    """``gymnasium.make(env_id)`` with clipdecay's Pendulum-v0 registered, its TimeLimit outermost."""
    check_env_id(env_id)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*Pendulum-v0 is out of date", category=DeprecationWarning)
        return gym.make(env_id)


def synced(env_id: str, state: Any, gym_env: gym.Env) -> Any:
    """``state`` with Gymnasium's physical state (rounded to float32) and elapsed step count."""
    values = np.asarray(gym_env.unwrapped.state, dtype=np.float32)
    fields = {name: jnp.float32(value) for name, value in zip(STATE_FIELDS[env_id], values, strict=True)}
    return state.replace(time=jnp.int32(gym_env._elapsed_steps), **fields)


def physical_state(env_id: str, state: Any) -> np.ndarray:
    """The JAX state's physical components in Gymnasium's order."""
    return np.array([getattr(state, name) for name in STATE_FIELDS[env_id]])


def random_action(env: JaxEnv, rng: np.random.Generator) -> np.ndarray:
    """A random action; continuous ones reach past the bounds, so the clipping is compared too."""
    if env.discrete:
        return np.int32(rng.integers(env.n_actions))
    return rng.uniform(-1.5 * np.array(env.action_high), 1.5 * np.array(env.action_high)).astype(np.float32)


def step_both(
    env: JaxEnv, step: Callable, key: jax.Array, state: Any, gym_env: gym.Env, action: np.ndarray
) -> tuple[tuple, Any]:
    """One step of the JAX env and of Gymnasium from the same state; the Gymnasium results and ours."""
    state = synced(env.env_id, state, gym_env)
    out = step(key, state, jnp.asarray(action))
    gym_action = int(action) if env.discrete else action
    return gym_env.step(gym_action), out


def assert_same_step(env_id: str, gym_result: tuple, out: Any, **tolerance: float) -> None:
    """Our step's final obs, reward and flags against Gymnasium's ``(obs, reward, terminated, truncated, info)``."""
    gym_obs, gym_reward, gym_terminated, gym_truncated, _ = gym_result
    np.testing.assert_allclose(np.asarray(out.final_obs), gym_obs, **tolerance)
    np.testing.assert_allclose(float(out.reward), gym_reward, **tolerance)
    assert bool(out.terminated) == gym_terminated
    # SB3's DummyVecEnv: info["TimeLimit.truncated"] = truncated and not terminated
    assert bool(out.truncated) == (gym_truncated and not gym_terminated)


def assert_fresh_episode(env_id: str, out: Any) -> None:
    """After a done: the new episode's state is a Gymnasium reset state and obs is its observation."""
    assert int(out.state.time) == 0
    values = physical_state(env_id, out.state)
    assert np.all(np.abs(values) <= np.array(RESET_BOUNDS[env_id], dtype=np.float32))
    gym_env = gym_make(env_id)
    gym_env.reset(seed=0)
    gym_env.unwrapped.state = values.astype(np.float64)
    if env_id == "CartPole-v1":
        expected = np.array(gym_env.unwrapped.state, dtype=np.float32)
    elif env_id == "Acrobot-v1":
        expected = gym_env.unwrapped._get_ob()
    else:
        expected = gym_env.unwrapped._get_obs()
    np.testing.assert_allclose(np.asarray(out.obs), expected, **ONE_STEP)
    assert out.obs.dtype == jnp.float32


@pytest.mark.parametrize("env_id", JAX_ENV_IDS)
def test_spaces_and_time_limit_are_gymnasiums(env_id: str) -> None:
    (env, _), gym_env = jax_env(env_id), gym_make(env_id)
    assert is_jax_env(env_id)
    assert env.observation_size == gym_env.observation_space.shape[0]
    assert env.max_episode_steps == gym_env.spec.max_episode_steps
    if env.discrete:
        assert isinstance(gym_env.action_space, gym.spaces.Discrete) and env.n_actions == gym_env.action_space.n
    else:
        assert env.action_low == tuple(gym_env.action_space.low) and env.action_high == tuple(gym_env.action_space.high)


def test_unknown_id_names_the_known_ones() -> None:
    assert not is_jax_env("MountainCar-v0")
    with pytest.raises(ValueError, match="CartPole-v1, Acrobot-v1, Pendulum-v1, Pendulum-v0"):
        make_jax_env("MountainCar-v0")


@pytest.mark.slow
@pytest.mark.parametrize("env_id", JAX_ENV_IDS)
def test_steps_match_gymnasium(env_id: str) -> None:
    """300 re-synced steps (episodes reset as they end), then one free-running episode start."""
    env, step = jax_env(env_id)
    gym_env = gym_make(env_id)
    gym_env.reset(seed=1)
    rng = np.random.default_rng(1)
    key = jax.random.key(1)
    state, _ = env.reset(key)
    dones = 0
    for _ in range(300):
        key, step_key = jax.random.split(key)
        gym_result, out = step_both(env, step, step_key, state, gym_env, random_action(env, rng))
        assert_same_step(env_id, gym_result, out, **ONE_STEP)
        state = out.state
        if gym_result[2] or gym_result[3]:
            dones += 1
            gym_env.reset(seed=int(rng.integers(2**31)))
        else:
            np.testing.assert_array_equal(np.asarray(out.obs), np.asarray(out.final_obs))
    assert dones > 0 or env_id == "Acrobot-v1"  # random Acrobot rarely ends within 300 steps

    # free running: synced once at a fresh start, then 40 steps (or to the episode's end) on their own
    gym_env.reset(seed=2)
    state = synced(env_id, state, gym_env)
    for _ in range(40):
        key, step_key = jax.random.split(key)
        action = random_action(env, rng)
        out = step(step_key, state, jnp.asarray(action))
        gym_result = gym_env.step(int(action) if env.discrete else action)
        assert_same_step(env_id, gym_result, out, rtol=1e-4, atol=1e-4)
        if gym_result[2] or gym_result[3]:
            break
        state = out.state


# A policy that lasts a whole episode in each env: CartPole balanced by a linear controller, Acrobot
# left hanging (zero torque never reaches the goal), Pendulum random (it never terminates).
def lasting_action(env_id: str, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    if env_id == "CartPole-v1":
        x, x_dot, theta, theta_dot = obs
        return np.int32(theta + 0.5 * theta_dot + 0.05 * x + 0.2 * x_dot > 0)
    if env_id == "Acrobot-v1":
        return np.int32(1)
    return rng.uniform(-2.0, 2.0, size=(1,)).astype(np.float32)


@pytest.mark.slow
@pytest.mark.parametrize("env_id", JAX_ENV_IDS)
def test_episode_ends_by_time_limit_as_truncated(env_id: str) -> None:
    env, step = jax_env(env_id)
    gym_env = gym_make(env_id)
    obs, _ = gym_env.reset(seed=3)
    rng = np.random.default_rng(3)
    key = jax.random.key(3)
    state, _ = env.reset(key)
    for t in range(1, env.max_episode_steps + 1):
        key, step_key = jax.random.split(key)
        gym_result, out = step_both(env, step, step_key, state, gym_env, lasting_action(env_id, obs, rng))
        assert_same_step(env_id, gym_result, out, **ONE_STEP)
        assert not bool(out.terminated)
        assert bool(out.truncated) == (t == env.max_episode_steps)
        obs, state = gym_result[0], out.state
    assert_fresh_episode(env_id, out)


# A state from which one step ends the episode, and the elapsed steps before it: CartPole's pole falls
# (and, separately, its cart leaves the track on the step that also reaches the time limit, where SB3
# reports a termination, not a cut), Acrobot starts at the goal, Pendulum's time is up.
ENDING_STEPS = [
    ("CartPole-v1", (0.0, 0.0, 0.2, 2.0), 10, "terminated"),
    ("CartPole-v1", (2.39, 1.0, 0.0, 0.0), 499, "terminated"),
    ("CartPole-v1", (0.0, 0.0, 0.0, 0.0), 499, "truncated"),
    ("Acrobot-v1", (3.0, 0.0, 0.0, 0.0), 10, "terminated"),
    ("Pendulum-v1", (1.0, 0.5), 199, "truncated"),
    ("Pendulum-v0", (1.0, 7.9), 199, "truncated"),
]


@pytest.mark.parametrize(("env_id", "values", "elapsed", "ending"), ENDING_STEPS)
def test_auto_reset_after_a_done(env_id: str, values: tuple[float, ...], elapsed: int, ending: str) -> None:
    """final_obs is the observation reached (Gymnasium's), obs the new episode's first; flags as SB3's."""
    env, step = jax_env(env_id)
    gym_env = DummyVecEnv([lambda: gym_make(env_id)])  # SB3's own terminated/truncated handling
    gym_env.reset()
    single = gym_env.envs[0]
    single.unwrapped.state = np.array(values, dtype=np.float64)
    single._elapsed_steps = elapsed
    state, _ = env.reset(jax.random.key(4))
    action = np.array([0], dtype=np.int32) if env.discrete else np.array([[1.0]], dtype=np.float32)
    out = step(jax.random.key(5), synced(env_id, state, single), jnp.asarray(action[0]))
    _, rewards, dones, infos = gym_env.step(action)

    assert dones[0] and (bool(out.terminated) or bool(out.truncated))
    assert bool(out.terminated) == (ending == "terminated")
    assert bool(out.truncated) == infos[0]["TimeLimit.truncated"] == (ending == "truncated")
    np.testing.assert_allclose(float(out.reward), rewards[0], **ONE_STEP)
    np.testing.assert_allclose(np.asarray(out.final_obs), infos[0]["terminal_observation"], **ONE_STEP)
    assert_fresh_episode(env_id, out)


@pytest.mark.parametrize("env_id", JAX_ENV_IDS)
def test_reset_distribution(env_id: str) -> None:
    states, obs = jax.jit(jax.vmap(jax_env(env_id)[0].reset))(jax.random.split(jax.random.key(6), 2000))
    values = np.stack([np.asarray(getattr(states, name)) for name in STATE_FIELDS[env_id]], axis=1)
    bounds = np.array(RESET_BOUNDS[env_id], dtype=np.float32)
    assert np.all(np.abs(values) <= bounds)
    assert np.all(values.max(axis=0) > 0.95 * bounds) and np.all(values.min(axis=0) < -0.95 * bounds)
    assert np.all(np.asarray(states.time) == 0) and obs.dtype == jnp.float32


@pytest.mark.parametrize("env_id", JAX_ENV_IDS)
@pytest.mark.slow
def test_jit_vmap_scan_over_8_envs(env_id: str) -> None:
    env, _ = jax_env(env_id)
    n_envs, n_steps = 8, 500

    def rollout(key: jax.Array) -> tuple[Any, Any]:
        key, reset_key = jax.random.split(key)
        state, _ = jax.vmap(env.reset)(jax.random.split(reset_key, n_envs))

        def one_step(carry: tuple[Any, jax.Array], _: None) -> tuple[tuple[Any, jax.Array], Any]:
            state, key = carry
            key, action_key, step_key = jax.random.split(key, 3)
            if env.discrete:
                action = jax.random.randint(action_key, (n_envs,), 0, env.n_actions)
            else:
                action = jax.random.uniform(action_key, (n_envs, 1), minval=-2.0, maxval=2.0)
            out = jax.vmap(env.step)(jax.random.split(step_key, n_envs), state, action)
            return (out.state, key), out

        return jax.lax.scan(one_step, (state, key), None, length=n_steps)

    (state, _), outs = jax.jit(rollout)(jax.random.key(7))
    assert outs.obs.shape == (n_steps, n_envs, env.observation_size) and outs.obs.dtype == jnp.float32
    assert outs.reward.shape == (n_steps, n_envs) and outs.reward.dtype == jnp.float32
    assert np.all(np.isfinite(np.asarray(outs.obs)))
    done = np.asarray(outs.terminated | outs.truncated)
    assert not np.any(np.asarray(outs.terminated & outs.truncated))
    assert np.all(np.asarray(state.time) <= env.max_episode_steps) and done.any()
    if env_id.startswith("Pendulum"):  # every episode is exactly 200 steps
        assert np.all(done == (np.arange(1, n_steps + 1) % 200 == 0)[:, None])
    same = np.all(np.asarray(outs.obs) == np.asarray(outs.final_obs), axis=-1)
    np.testing.assert_array_equal(same, ~done)


# ---------------------------------------------------------------- normalization


def test_update_running_mean_std_by_hand() -> None:
    rms = update_running_mean_std(running_mean_std(()), jnp.array([1.0, 3.0]))
    # SB3: mean 0, var 1, count 1e-4, merged with a batch of mean 2, var 1, count 2
    count = 2.0001
    assert float(rms.count) == pytest.approx(count, rel=1e-7)
    assert float(rms.mean) == pytest.approx(2 * 2 / count, rel=1e-6)
    assert float(rms.var) == pytest.approx((1e-4 + 2 + 4 * 1e-4 * 2 / count) / count, rel=1e-6)
    # a second batch: the statistics of 1, 3, 5, 7 (mean 4, population var 5), but for the 1e-4 prior
    rms = update_running_mean_std(rms, jnp.array([5.0, 7.0]))
    assert (float(rms.mean), float(rms.var), float(rms.count)) == pytest.approx((4.0, 5.0, 4.0001), rel=1e-4)
    # per component for a vector stream
    rms = update_running_mean_std(running_mean_std((2,), epsilon=0.0), jnp.array([[0.0, 10.0], [2.0, 10.0]]))
    np.testing.assert_allclose(np.asarray(rms.mean), [1.0, 10.0])
    np.testing.assert_allclose(np.asarray(rms.var), [1.0, 0.0])


@pytest.mark.slow
def test_float32_statistics_stay_close_over_a_paper_length_stream() -> None:
    """62,500 updates of 16 (a paper Acrobot run's observation count): float32 against SB3's float64."""
    rng = np.random.default_rng(8)
    mean, std = np.array([0.9, 0.1, 0.5, -0.2, 3.0, -1.0]), np.array([0.1, 0.3, 0.5, 0.5, 2.0, 4.0])
    stream = (mean + std * rng.standard_normal((62_500, 16, 6))).astype(np.float32)
    reference = SB3RunningMeanStd(shape=(6,))
    for batch in stream:
        reference.update(batch)

    def one_batch(rms: Any, batch: jax.Array) -> tuple[Any, None]:
        return update_running_mean_std(rms, batch), None

    rms, _ = jax.jit(lambda data: jax.lax.scan(one_batch, running_mean_std((6,)), data))(jnp.asarray(stream))
    np.testing.assert_allclose(np.asarray(rms.mean), reference.mean, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(rms.var), reference.var, rtol=1e-4)
    assert float(rms.count) == pytest.approx(reference.count, rel=1e-7)


class Recorder(VecEnvWrapper):
    """Keeps the raw stream VecNormalize sees: first obs, then per step obs, rewards, dones, final obs."""

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self.first_obs: np.ndarray | None = None
        self.steps: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def reset(self) -> np.ndarray:
        self.first_obs = self.venv.reset()
        return self.first_obs

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        final_obs = np.array(
            [info["terminal_observation"] if done else o for o, done, info in zip(obs, dones, infos, strict=True)]
        )
        self.steps.append((obs.copy(), rewards.copy(), dones.copy(), final_obs))
        return obs, rewards, dones, infos


@pytest.mark.slow
@pytest.mark.parametrize(("norm_obs", "norm_reward"), [(True, True), (True, False), (False, True)])
def test_normalization_matches_vecnormalize(norm_obs: bool, norm_reward: bool) -> None:
    """A random-action Acrobot-v1 stream (4 envs, 1200 steps: every slot ends an episode) through SB3's
    VecNormalize and through our functions, calling only those the settings ask for."""
    n_envs, n_steps, gamma = 4, 1200, 0.99
    recorder = Recorder(DummyVecEnv([lambda: gym_make("Acrobot-v1")] * n_envs))
    recorder.seed(9)
    venv = VecNormalize(recorder, norm_obs=norm_obs, norm_reward=norm_reward, gamma=gamma)
    rng = np.random.default_rng(9)
    sb3_first = venv.reset()
    sb3_steps = []
    for _ in range(n_steps):
        obs, rewards, dones, infos = venv.step(rng.integers(3, size=n_envs))
        final = np.array(
            [info["terminal_observation"] if done else o for o, done, info in zip(obs, dones, infos, strict=True)]
        )
        sb3_steps.append((obs, rewards, final))
    assert sum(int(dones.any()) for _, _, dones, _ in recorder.steps) > 0

    raw_obs, raw_rewards, raw_dones, raw_final = (jnp.asarray(np.stack(x)) for x in zip(*recorder.steps, strict=True))

    def one_step(norm: Normalizer, step: tuple[jax.Array, ...]) -> tuple[Normalizer, tuple[jax.Array, ...]]:
        obs, reward, done, final_obs = step
        if norm_obs:
            norm = update_obs(norm, obs)
            obs, final_obs = normalize_obs(norm, obs), normalize_obs(norm, final_obs)
        if norm_reward:
            norm, reward = update_and_normalize_reward(norm, reward, done, gamma)
        return norm, (obs, reward, final_obs)

    def run(first_obs: jax.Array, steps: tuple[jax.Array, ...]) -> tuple[jax.Array, Normalizer, tuple[jax.Array, ...]]:
        norm = init_normalizer(first_obs.shape[1], first_obs.shape[0])
        if norm_obs:
            norm = update_obs(norm, first_obs)
            first_obs = normalize_obs(norm, first_obs)
        norm, outs = jax.lax.scan(one_step, norm, steps)
        return first_obs, norm, outs

    first, norm, (obs, rewards, final) = jax.jit(run)(
        jnp.asarray(recorder.first_obs), (raw_obs, raw_rewards, raw_dones, raw_final)
    )
    # float32 statistics against float64 ones: the early, tiny variances (cos of angles near 0, var ~1e-5)
    # divide float32 rounding by ~3e-3, so a few normalized values differ by ~1e-5 absolute (measured 1.3e-5)
    tolerance = {"rtol": 1e-5, "atol": 3e-5}
    np.testing.assert_allclose(np.asarray(first), sb3_first, **tolerance)
    np.testing.assert_allclose(np.asarray(obs), np.stack([s[0] for s in sb3_steps]), **tolerance)
    np.testing.assert_allclose(np.asarray(rewards), np.stack([s[1] for s in sb3_steps]), **tolerance)
    np.testing.assert_allclose(np.asarray(final), np.stack([s[2] for s in sb3_steps]), **tolerance)
    if norm_obs:
        np.testing.assert_allclose(np.asarray(norm.obs_rms.mean), venv.obs_rms.mean, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(np.asarray(norm.obs_rms.var), venv.obs_rms.var, rtol=1e-5)
        assert float(norm.obs_rms.count) == pytest.approx(venv.obs_rms.count, rel=1e-7)
    if norm_reward:
        np.testing.assert_allclose(float(norm.return_rms.mean), venv.ret_rms.mean, rtol=1e-5)
        np.testing.assert_allclose(float(norm.return_rms.var), venv.ret_rms.var, rtol=1e-5)
        np.testing.assert_allclose(np.asarray(norm.returns), venv.returns, rtol=1e-5)
