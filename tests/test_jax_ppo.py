"""engines/jax/ppo.py: the loss, GAE, the distributions and whole updates, against direct loops and SB3."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import torch

from clipdecay.engines.jax import ppo
from clipdecay.spec import load_suite

# --- the algorithm's pieces ----------------------------------------------------------------------


def small_config(**changes) -> ppo.Config:
    fields = dict(
        observation_size=3,
        discrete=True,
        action_dim=2,
        action_low=(),
        action_high=(),
        n_envs=2,
        n_steps=3,
        batch_size=6,
        n_epochs=1,
        gamma=0.99,
        gae_lambda=0.95,
        ent_coef=0.01,
        vf_coef=0.5,
        clip_range_vf=None,
        value_clip_loss="clipped",
        max_grad_norm=0.5,
        normalize_advantage=True,
        use_sde=False,
        sde_sample_freq=-1,
        net_arch_pi=(4,),
        net_arch_vf=(4,),
        activation="tanh",
        ortho_init=True,
        log_std_init=0.0,
        normalize_obs=False,
        normalize_reward=False,
        normalize_reward_reset="episode_end",
        bootstrap_timeouts=True,
    )
    return ppo.Config(**{**fields, **changes})


@pytest.mark.parametrize(("clip_range_vf", "value_clip_loss"), [(None, "clipped"), (0.1, "clipped"), (0.1, "max")])
@pytest.mark.parametrize("clip_range", [0.05, 0.2])
@pytest.mark.parametrize("normalize_advantage", [True, False])
def test_clipped_surrogate_against_a_loop(clip_range, normalize_advantage, clip_range_vf, value_clip_loss) -> None:
    config = small_config(
        normalize_advantage=normalize_advantage, clip_range_vf=clip_range_vf, value_clip_loss=value_clip_loss
    )
    network = ppo.ActorCritic(config)
    params = network.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(6, 3)).astype(np.float32)
    actions = np.array([0, 1, 1, 0, 1, 0], np.int32)
    old_log_prob = np.log(rng.uniform(0.2, 0.8, size=6)).astype(np.float32)
    advantages = rng.normal(size=6).astype(np.float32)
    returns = rng.normal(size=6).astype(np.float32)
    old_values = rng.normal(scale=0.3, size=6).astype(np.float32)
    batch = ppo.Batch(obs, actions, old_values, old_log_prob, advantages, returns)
    loss, info = ppo.ppo_loss(config, network, params, batch, jnp.float32(clip_range))

    latent, logits, _, values = (
        np.asarray(x, np.float64) if x is not None else None for x in network.apply(params, obs)
    )
    adv = advantages.astype(np.float64)
    if normalize_advantage:
        adv = (adv - adv.mean()) / (adv.std(ddof=1) + 1e-8)
    surrogate, clipped, kl, entropies = [], [], [], []
    for i in range(6):
        log_p = logits[i] - math.log(sum(math.exp(v) for v in logits[i]))
        ratio = math.exp(log_p[actions[i]] - old_log_prob[i])
        surrogate.append(min(adv[i] * ratio, adv[i] * min(max(ratio, 1 - clip_range), 1 + clip_range)))
        clipped.append(abs(ratio - 1) > clip_range)
        kl.append((ratio - 1) - math.log(ratio))
        entropies.append(-sum(math.exp(v) * v for v in log_p))
    policy_loss = -np.mean(surrogate)
    squared_errors = (returns - values) ** 2
    if clip_range_vf is not None:  # SB3: the prediction moves at most clip_range_vf from the rollout's
        clipped_values = old_values + np.clip(values - old_values, -clip_range_vf, clip_range_vf)
        assert np.any(np.abs(network.apply(params, obs)[3] - old_values) > clip_range_vf), "no value was clipped"
        clipped_errors = (returns - clipped_values) ** 2
        if value_clip_loss == "max":  # CleanRL: per sample, the larger of the two
            assert np.any(squared_errors > clipped_errors), "the max never took the unclipped loss"
            squared_errors = np.maximum(squared_errors, clipped_errors)
        else:
            squared_errors = clipped_errors
    value_loss = np.mean(squared_errors)
    assert float(info.policy_loss) == pytest.approx(policy_loss, rel=1e-5, abs=1e-7)
    assert float(info.clip_fraction) == pytest.approx(np.mean(clipped))
    assert float(info.approx_kl) == pytest.approx(np.mean(kl), rel=1e-4, abs=1e-8)
    assert float(info.value_loss) == pytest.approx(value_loss, rel=1e-5)
    assert float(info.entropy) == pytest.approx(np.mean(entropies), rel=1e-5)
    assert float(loss) == pytest.approx(policy_loss - 0.01 * np.mean(entropies) + 0.5 * value_loss, rel=1e-5)


def gae_loop(rewards, values, episode_starts, last_values, last_dones, gamma, lam):
    """GAE written out step by step: a step whose next observation starts an episode ends the chain."""
    n_steps, n_envs = rewards.shape
    advantages = np.zeros_like(rewards, dtype=np.float64)
    for env in range(n_envs):
        running = 0.0
        for t in reversed(range(n_steps)):
            ends = last_dones[env] if t == n_steps - 1 else episode_starts[t + 1, env]
            next_value = last_values[env] if t == n_steps - 1 else values[t + 1, env]
            delta = rewards[t, env] + (0.0 if ends else gamma * next_value) - values[t, env]
            running = delta + (0.0 if ends else gamma * lam * running)
            advantages[t, env] = running
    return advantages, advantages + values


def gae_case(bootstrap: bool, seed: int = 0):
    """Rollout numbers with terminations and time-limit cuts; at a cut the reward gets gamma * V(final obs)
    when bootstrapping (collect_rollouts), and the cut is terminal either way for GAE."""
    rng = np.random.default_rng(seed)
    n_steps, n_envs, gamma = 7, 3, 0.9
    raw = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    dones = rng.uniform(size=(n_steps, n_envs)) < 0.3
    cut = dones & (rng.uniform(size=(n_steps, n_envs)) < 0.5)
    final_values = rng.normal(size=(n_steps, n_envs)).astype(np.float32)
    rewards = raw + (gamma * final_values * cut if bootstrap else 0.0)
    episode_starts = np.concatenate([np.ones((1, n_envs), bool), dones[:-1]]).astype(np.float32)
    last_values = rng.normal(size=n_envs).astype(np.float32)
    return rewards.astype(np.float32), values, episode_starts, last_values, dones[-1].astype(np.float32), gamma


@pytest.mark.parametrize("bootstrap", [True, False])
@pytest.mark.parametrize("seed", [0, 1])
def test_gae_against_a_loop_and_sb3(bootstrap, seed) -> None:
    from gymnasium import spaces
    from stable_baselines3.common.buffers import RolloutBuffer

    rewards, values, starts, last_values, last_dones, gamma = gae_case(bootstrap, seed)
    advantages, returns = ppo.gae(rewards, values, starts, last_values, last_dones, gamma, 0.8)
    expected_adv, expected_ret = gae_loop(rewards, values, starts, last_values, last_dones, gamma, 0.8)
    np.testing.assert_allclose(advantages, expected_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(returns, expected_ret, rtol=1e-5, atol=1e-5)

    n_steps, n_envs = rewards.shape
    buffer = RolloutBuffer(
        n_steps, spaces.Box(-1, 1, (1,)), spaces.Discrete(2), n_envs=n_envs, gamma=gamma, gae_lambda=0.8
    )
    for t in range(n_steps):
        buffer.add(
            np.zeros((n_envs, 1), np.float32),
            np.zeros((n_envs, 1)),
            rewards[t],
            starts[t],
            torch.tensor(values[t]),
            torch.zeros(n_envs),
        )
    buffer.compute_returns_and_advantage(torch.tensor(last_values), last_dones.astype(bool))
    np.testing.assert_allclose(advantages, buffer.advantages, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(returns, buffer.returns, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("kind", ["gsde", "gaussian", "categorical"])
def test_distributions_against_sb3(kind) -> None:
    from stable_baselines3.common.distributions import (
        CategoricalDistribution,
        DiagGaussianDistribution,
        StateDependentNoiseDistribution,
    )

    rng = np.random.default_rng(2)
    latent_dim, action_dim, n = 5, 3, 4
    latent = rng.normal(size=(n, latent_dim)).astype(np.float32)
    head = rng.normal(size=(n, action_dim)).astype(np.float32)
    config = small_config(discrete=kind == "categorical", use_sde=kind == "gsde", action_dim=action_dim)
    if kind == "gsde":
        log_std = rng.normal(scale=0.5, size=(latent_dim, action_dim)).astype(np.float32)
        sb3 = StateDependentNoiseDistribution(action_dim, full_std=True, use_expln=False, learn_features=False)
        sb3.proba_distribution_net(latent_dim, log_std_init=0.0)
        sb3.proba_distribution(torch.tensor(head), torch.tensor(log_std), torch.tensor(latent))
        matrices = rng.normal(size=(n, latent_dim, action_dim)).astype(np.float32)
        sb3.exploration_matrices = torch.tensor(matrices)  # one matrix per env, as reset_noise(n_envs) makes
        actions = sb3.sample().numpy()
        ours = ppo.distribution(config, latent, head, log_std)
        np.testing.assert_allclose(
            ppo.sample(config, jax.random.PRNGKey(0), ours, latent, matrices), actions, rtol=1e-5, atol=1e-5
        )
    elif kind == "gaussian":
        log_std = rng.normal(scale=0.5, size=action_dim).astype(np.float32)
        sb3 = DiagGaussianDistribution(action_dim).proba_distribution(torch.tensor(head), torch.tensor(log_std))
        actions = sb3.sample().numpy()
        ours = ppo.distribution(config, latent, head, log_std)
    else:
        sb3 = CategoricalDistribution(action_dim).proba_distribution(torch.tensor(head))
        actions = sb3.sample().numpy()
        ours = ppo.distribution(config, latent, head, None)
    np.testing.assert_allclose(
        ppo.log_prob(ours, actions), sb3.log_prob(torch.tensor(actions)).numpy(), rtol=1e-5, atol=1e-5
    )
    np.testing.assert_allclose(ppo.entropy(ours), sb3.entropy().numpy(), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ppo.mode(ours), sb3.mode().numpy(), rtol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("suite_name", "env_id", "schedule", "overrides"),
    [
        ("paper", "CartPole-v1", "constant", {}),
        ("paper", "CartPole-v1", "exponential", {}),
        # rl-zoo3's tuned Hopper: a Gaussian policy (log_std_init -2), ReLU, PyTorch's default init, an
        # entropy bonus, VecNormalize of observations and rewards, time-limit cuts bootstrapped; with
        # the whole rollout as the one minibatch, as above
        pytest.param("mujoco-zoo", "Hopper-v5", "linear", {"batch_size": 512}, marks=pytest.mark.slow),
        # CleanRL's recipe: the value clip, the annealed learning rate, time-limit cuts terminal; with
        # SB3's value loss, the one SB3 has (the max form against a hand loop: test_clipped_surrogate...)
        pytest.param(
            "mujoco",
            "Hopper-v5",
            "exponential",
            {"batch_size": 2048, "value_clip_loss": "clipped"},
            marks=pytest.mark.slow,
        ),
    ],
)
def test_whole_updates_equal_sb3_train_from_the_same_parameters_and_rollout(
    suite_name, env_id, schedule, overrides
) -> None:
    """PPO.train against ``ppo.make_learn``: specs whose one minibatch is the whole rollout (the
    paper's CartPole: batch_size 256 = 8 envs x 32 steps), so SB3's shuffle cannot change the loss.
    SB3 collects each rollout; both engines then run a whole update (GAE, every epoch, Adam, gradient
    clipping, the clip and learning-rate schedules) from the same parameters, and SB3 goes on from
    ours, so each update is compared from one point. Adam's moments are each engine's own."""
    from clipdecay.engines.jax.adapters import member_of, spaces_config
    from clipdecay.engines.jax.sb3_model import policy_state_dict
    from clipdecay.engines.sb3 import build_model
    from clipdecay.engines.vec_env import make_vec_env

    spec = load_suite(suite_name).spec(env_id, schedule, 0, overrides, engine="jax")
    env = make_vec_env(spec)
    config = spaces_config(spec, env)
    assert config.batch_size == config.rollout_size, "the test needs one minibatch per epoch"
    member = member_of(spec)
    learner = ppo.init_learner(config, jax.random.PRNGKey(0), member.clip_range)
    model = build_model(spec.model_copy(update={"engine": "sb3"}), env)
    model.policy.load_state_dict(policy_state_dict(config, jax.device_get(learner.params)))
    total, callback = model._setup_learn(spec.total_timesteps, None, True, "PPO", False)
    callback.on_training_start(locals(), globals())
    learn = jax.jit(ppo.make_learn(config))
    for update in range(3):
        model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=model.n_steps)
        model._update_current_progress_remaining(model.num_timesteps, total)
        buffer = model.rollout_buffer
        with torch.no_grad():
            last_values = model.policy.predict_values(torch.as_tensor(model._last_obs)).numpy().ravel()
        rollout = ppo.Rollout(
            obs=jnp.asarray(buffer.observations),
            actions=jnp.asarray(buffer.actions[..., 0], jnp.int32) if config.discrete else jnp.asarray(buffer.actions),
            rewards=jnp.asarray(buffer.rewards),
            episode_starts=jnp.asarray(buffer.episode_starts),
            values=jnp.asarray(buffer.values),
            log_probs=jnp.asarray(buffer.log_probs),
            last_values=jnp.asarray(last_values),
            last_dones=jnp.asarray(model._last_episode_starts, jnp.float32),
        )
        learner, info = learn(learner, rollout, jnp.int32(model.num_timesteps), member, jax.random.PRNGKey(update))
        model.train()
        logged = model.logger.name_to_value
        ours = policy_state_dict(config, jax.device_get(learner.params))
        for name, tensor in model.policy.state_dict().items():
            np.testing.assert_allclose(ours[name].numpy(), tensor.numpy(), rtol=1e-4, atol=1e-5, err_msg=name)
        for ours_value, sb3_key, sign in (
            (info.clip_range, "train/clip_range", 1.0),
            (info.learning_rate, "train/learning_rate", 1.0),
            (info.entropy, "train/entropy_loss", -1.0),
            (info.policy_loss, "train/policy_gradient_loss", 1.0),
            (info.value_loss, "train/value_loss", 1.0),
            (info.clip_fraction, "train/clip_fraction", 1.0),
            (info.approx_kl, "train/approx_kl", 1.0),
        ):
            assert float(ours_value) == pytest.approx(sign * logged[sb3_key], rel=1e-4, abs=1e-6), sb3_key
        model.policy.load_state_dict(ours)  # the next update starts from one point in both


@pytest.mark.slow  # two compiled rollouts per case: about 20 s
@pytest.mark.parametrize("n_steps", [128, 256])
def test_the_running_return_goes_on_through_a_cut_only_when_asked(n_steps) -> None:
    """Pendulum-v0's episodes are cut at step 200. A rollout of 256 steps crosses the cut: VecNormalize's
    running return restarted there, Gymnasium's NormalizeReward's (normalize_reward_reset: termination)
    went on, so it holds more (every reward is negative). A rollout of 128 steps does not cross it, and
    both are the same. Nothing else in the rollout depends on the setting."""
    from clipdecay.engines.jax.adapters import config_from_spec, member_of
    from clipdecay.engines.jax.envs import make_jax_env

    env = make_jax_env("Pendulum-v0")
    runs = {}
    for reset in ("episode_end", "termination"):
        overrides = {"n_steps": n_steps, "n_envs": 2, "batch_size": 64, "normalize_obs": True}
        overrides.update(normalize_reward=True, normalize_reward_reset=reset)
        spec = load_suite("paper-modern").spec("Pendulum-v0", "constant", 0, overrides, engine="jax")
        config = config_from_spec(spec, env.observation_size, False, 1, env.action_low, env.action_high)
        program = ppo.make_train(config, env)
        runner = program.init(member_of(spec))
        rollout = jax.jit(ppo.make_rollout(config, env))
        runner, buffer, episodes, _ = rollout(runner, jax.random.PRNGKey(1), jax.random.PRNGKey(2))
        runs[reset] = (np.asarray(runner.norm.returns), np.asarray(buffer.obs), int(np.sum(episodes.done)))
    (restarted, obs, ended), (going_on, same_obs, same_ended) = runs["episode_end"], runs["termination"]
    np.testing.assert_array_equal(obs, same_obs)
    assert ended == same_ended == (2 if n_steps > 200 else 0)
    if n_steps > 200:
        assert np.all(going_on < restarted), (going_on, restarted)
    else:
        np.testing.assert_array_equal(going_on, restarted)
