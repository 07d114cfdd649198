"""engines/jax/sb3_model.py: the trained policy as an SB3 model (model.zip, vecnormalize.pkl)."""


import jax
import numpy as np
import pytest
import torch
from stable_baselines3 import PPO

from clipdecay import rundir
from clipdecay.engines.jax import ppo, train
from clipdecay.engines.jax import schedules as jax_schedules
from jax_specs import jax_spec

# --- the policy as an SB3 model (model.zip, vecnormalize.pkl) --------------------------------------

# discrete; Gaussian with VecNormalize statistics (the compiled path's export); gSDE with the time
# feature on a host-stepped env (its log_std is a matrix, its observation one longer)
POLICIES = {
    "CartPole-v1": {},
    "Pendulum-v0": {"normalize_obs": True, "normalize_reward": True, "net_arch_pi": [32], "net_arch_vf": [16, 8]},
    "MountainCarContinuous-v0": {"use_sde": True, "time_feature": True, "activation": "relu", "log_std_init": -1.0},
}


def engine_config(spec) -> ppo.Config:
    """The ``ppo.Config`` the engine trains ``spec`` with (compiled path: the JAX env's spaces)."""
    from clipdecay.engines.jax.adapters import config_from_spec, spaces_config
    from clipdecay.engines.jax.envs import is_jax_env, make_jax_env
    from clipdecay.engines.vec_env import make_vec_env

    if not is_jax_env(spec.env_id):
        env = make_vec_env(spec)
        config = spaces_config(spec, env)
        env.close()
        return config
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    return config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)


@pytest.mark.parametrize("env_id", list(POLICIES))
@pytest.mark.slow
def test_the_sb3_model_is_the_jax_policy(tmp_path, env_id) -> None:
    """Weights, biases, heads and log_std moved off their initial values (so that each one matters)
    go through the engine's export; SB3's PPO.load then gives the jax policy's deterministic actions,
    values, log-probabilities and entropies on a batch of observations."""
    from stable_baselines3.common.vec_env import VecNormalize

    from clipdecay.engines.jax import normalize as vecnorm
    from clipdecay.engines.jax.sb3_model import save_compiled_policy, save_policy
    from clipdecay.engines.vec_env import make_vec_env

    spec = jax_spec(env_id, **POLICIES[env_id])
    config = engine_config(spec)
    init = jax.jit(ppo.init_learner, static_argnums=0)
    params = init(config, jax.random.PRNGKey(0), jax_schedules.params(0.2)).params
    leaves, tree = jax.tree.flatten(params)
    keys = jax.random.split(jax.random.PRNGKey(1), len(leaves))
    params = jax.tree.unflatten(tree, [x + 0.3 * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])
    rng = np.random.default_rng(0)
    raw_obs = rng.normal(scale=2.0, size=(64, config.observation_size)).astype(np.float32)
    obs = raw_obs
    if spec.normalize_obs:  # the compiled path's statistics, written as VecNormalize's
        size = config.observation_size
        normalizer = vecnorm.Normalizer(
            obs_rms=vecnorm.RunningMeanStd(rng.normal(size=size), rng.uniform(0.5, 3.0, size), np.float32(1234.0)),
            return_rms=vecnorm.RunningMeanStd(np.float32(0.3), np.float32(40.0), np.float32(1234.0)),
            returns=np.zeros(spec.n_envs, np.float32),
        )
        save_compiled_policy(tmp_path, spec, config, params, normalizer, num_timesteps=2048)
        saved = VecNormalize.load(str(tmp_path / rundir.VECNORMALIZE_FILE), make_vec_env(spec))
        assert saved.ret_rms.var == pytest.approx(40.0) and saved.obs_rms.count == 1234.0
        sb3_obs = saved.normalize_obs(raw_obs)
        obs = np.asarray(vecnorm.normalize_obs(normalizer, raw_obs))
        np.testing.assert_allclose(sb3_obs, obs, rtol=1e-5, atol=1e-5)
    else:
        save_policy(tmp_path, spec, make_vec_env(spec), config, params, num_timesteps=2048)
        assert not (tmp_path / rundir.VECNORMALIZE_FILE).exists()
        sb3_obs = obs

    model = PPO.load(tmp_path / rundir.MODEL_FILE, device="cpu")
    assert model.num_timesteps == 2048
    actions, _ = model.predict(sb3_obs, deterministic=True)
    expected = np.asarray(jax.jit(ppo.make_predict(config))(params, obs))
    if config.discrete:
        np.testing.assert_array_equal(actions, expected)
    else:
        np.testing.assert_allclose(actions, expected, rtol=1e-5, atol=1e-5)
        assert np.any(np.abs(actions) < config.action_high[0])  # not every action is at a bound

    latent_pi, head, log_std, values = ppo.ActorCritic(config).apply(params, obs)
    dist = ppo.distribution(config, latent_pi, head, log_std)
    sampled = ppo.sample(config, jax.random.PRNGKey(2), dist, latent_pi, None) if not config.use_sde else head + 0.5
    with torch.no_grad():
        sb3_values, sb3_log_prob, sb3_entropy = model.policy.evaluate_actions(
            torch.tensor(np.asarray(sb3_obs, np.float32)), torch.tensor(np.asarray(sampled))
        )
    np.testing.assert_allclose(sb3_values.numpy().ravel(), values, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(sb3_log_prob.numpy(), ppo.log_prob(dist, sampled), rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(sb3_entropy.numpy(), ppo.entropy(dist), rtol=1e-4, atol=1e-4)


# Host-stepped runs with one evaluation, at the last env step: it uses the policy of the last rollout,
# and the last update leaves that policy as it is, because the linear learning rate is 0 there
# (progress_remaining is 0 when the budget is a multiple of the rollout). So the evaluated policy is
# the saved one, and SB3's evaluation of model.zip on the same seeded eval env must give its returns.
FINAL_EVALUATION = {
    "CartPole-v0": {"n_envs": 4, "n_steps": 64, "n_epochs": 2, "total_timesteps": 1024, "eval_episodes": 3},
    "MountainCarContinuous-v0": {
        "n_envs": 2,
        "n_steps": 64,
        "n_epochs": 2,
        "total_timesteps": 512,
        "eval_episodes": 2,
        "use_sde": True,
        "sde_sample_freq": 4,
        "time_feature": True,
        "normalize_obs": True,
        "normalize_reward": True,
        "log_std_init": -1.0,
    },
}


@pytest.mark.parametrize("env_id", list(FINAL_EVALUATION))
@pytest.mark.filterwarnings("ignore:.*CartPole-v0 is out of date")  # v0: a discrete env that is not JAX
@pytest.mark.slow
def test_sb3_evaluates_the_saved_model_as_the_engine_did(tmp_path, env_id) -> None:
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecNormalize, unwrap_vec_normalize

    from clipdecay.engines.vec_env import make_vec_env

    overrides = FINAL_EVALUATION[env_id]
    spec = jax_spec(
        env_id,
        **overrides,
        batch_size=64,
        learning_rate={"type": "linear", "initial": 1e-3},
        eval_freq=overrides["total_timesteps"],
    )
    train(spec, tmp_path)
    logged = rundir.read_evaluations(tmp_path)
    assert list(logged["timestep"]) == [spec.total_timesteps] * spec.eval_episodes
    assert rundir.read_updates(tmp_path)["learning_rate"].iloc[-1] == 0.0

    model = PPO.load(tmp_path / rundir.MODEL_FILE, device="cpu")
    eval_env = make_vec_env(spec, for_evaluation=True)  # the engine's eval env: seeded with the run's seed
    if spec.normalize_obs:  # the training statistics, as the engine synced them into its eval env
        saved = VecNormalize.load(str(tmp_path / rundir.VECNORMALIZE_FILE), make_vec_env(spec))
        unwrap_vec_normalize(eval_env).obs_rms = saved.obs_rms
    returns, lengths = evaluate_policy(
        model, eval_env, n_eval_episodes=spec.eval_episodes, deterministic=True, return_episode_rewards=True
    )
    assert lengths == logged["length"].tolist()
    if model.action_space.shape:  # continuous: torch and XLA round the same sums differently
        np.testing.assert_allclose(returns, logged["return"], rtol=1e-4)
    else:
        assert returns == logged["return"].tolist()
