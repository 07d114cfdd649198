"""The jax engine: its math against direct loops and SB3, its run directories, determinism, groups, learning."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
import torch
from stable_baselines3 import PPO

from clipdecay import rundir
from clipdecay.analysis.load import load_run_dir
from clipdecay.cli import main
from clipdecay.engines.jax import check_spec, ppo, train, train_group
from clipdecay.engines.jax import schedules as jax_schedules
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
        bootstrap_timeouts=True,
    )
    return ppo.Config(**{**fields, **changes})


@pytest.mark.parametrize("clip_range", [0.05, 0.2])
@pytest.mark.parametrize("normalize_advantage", [True, False])
def test_clipped_surrogate_against_a_loop(clip_range, normalize_advantage) -> None:
    config = small_config(normalize_advantage=normalize_advantage)
    network = ppo.ActorCritic(config)
    params = network.init(jax.random.PRNGKey(0), jnp.zeros((1, 3)))
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(6, 3)).astype(np.float32)
    actions = np.array([0, 1, 1, 0, 1, 0], np.int32)
    old_log_prob = np.log(rng.uniform(0.2, 0.8, size=6)).astype(np.float32)
    advantages = rng.normal(size=6).astype(np.float32)
    returns = rng.normal(size=6).astype(np.float32)
    batch = ppo.Batch(obs, actions, np.zeros(6, np.float32), old_log_prob, advantages, returns)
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
    value_loss = np.mean((returns - values) ** 2)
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


@pytest.mark.parametrize(
    ("suite_name", "env_id", "schedule", "overrides"),
    [
        ("paper", "CartPole-v1", "constant", {}),
        ("paper", "CartPole-v1", "exponential", {}),
        # rl-zoo3's tuned Hopper: a Gaussian policy (log_std_init -2), ReLU, PyTorch's default init, an
        # entropy bonus, VecNormalize of observations and rewards, time-limit cuts bootstrapped; with
        # the whole rollout as the one minibatch, as above
        pytest.param("mujoco", "Hopper-v5", "linear", {"batch_size": 512}, marks=pytest.mark.slow),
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


def test_schedules_in_jax_match_the_schedule_classes() -> None:
    from clipdecay.schedules import ConstantClip, CosineClip, ExponentialClip, KLAdaptiveClip, LinearClip, StepClip

    schedules = (
        ConstantClip(0.2),
        LinearClip(0.3),
        ExponentialClip(0.4, alpha=0.95),
        LinearClip(0.2, final=0.1),
        ExponentialClip(0.2, alpha=0.999, final=0.05),
        CosineClip(0.2, final=0.02),
        StepClip(0.2, at=(0.25, 0.5, 0.75), values=(0.15, 0.1, 0.05)),
        KLAdaptiveClip(0.2),
    )
    assert {jax_schedules.KINDS[int(jax_schedules.params(s).kind)] for s in schedules} == set(jax_schedules.KINDS)
    for schedule in schedules:
        for p in (1.0, 0.8, 0.5, 0.49, 0.26, 0.01, -0.002):
            value = float(jax_schedules.value(jax_schedules.params(schedule), jnp.float32(p)))
            assert value == pytest.approx(schedule(p), rel=1e-5, abs=1e-7), (schedule, p)


def test_the_paper_schedules_keep_their_numbers_in_jax() -> None:
    """The formulas of the paper's three as they were before the new kinds (float32, to the bit)."""
    from clipdecay.schedules import ConstantClip, ExponentialClip, LinearClip

    p = jnp.linspace(-0.01, 1.0, 1001, dtype=jnp.float32)
    value = jax.jit(jax.vmap(jax_schedules.value, in_axes=(None, 0)))
    for initial in (0.2, 0.4, 1e-3):
        e0 = jnp.float32(initial)
        constant = value(jax_schedules.params(ConstantClip(initial)), p)
        np.testing.assert_array_equal(constant, jnp.broadcast_to(e0, p.shape))
        np.testing.assert_array_equal(value(jax_schedules.params(LinearClip(initial)), p), jnp.maximum(p * e0, 0.0))
        for alpha in (0.99, 0.95):
            before = jnp.maximum(jnp.float32(alpha) ** (100.0 * (1.0 - p)) * e0, 0.0)
            np.testing.assert_array_equal(value(jax_schedules.params(ExponentialClip(initial, alpha)), p), before)


def test_user_classes_have_no_data_form() -> None:
    from clipdecay.schedules import LinearClip

    class Mine(LinearClip):  # a subclass may compute anything: not the built-in type
        pass

    with pytest.raises(ValueError, match="no built-in schedule type"):
        jax_schedules.params(Mine(0.2))


# --- run directories ----------------------------------------------------------------------------


def jax_spec(env_id: str, schedule: str = "linear", seed: int = 0, **overrides):
    return load_suite("paper").spec(env_id, schedule, seed, overrides, engine="jax")


CARTPOLE = {"total_timesteps": 4096, "eval_freq": 1024, "eval_episodes": 2}
SMOKE = {
    "CartPole-v1": CARTPOLE,
    "Pendulum-v0": {"n_steps": 128, "total_timesteps": 2048, "eval_freq": 1024, "eval_episodes": 1},
    "HopperBulletEnv-v0": {"n_steps": 32, "n_epochs": 2, "total_timesteps": 1024, "eval_freq": 512, "eval_episodes": 1},
}


def check_run_dir(directory, spec) -> pd.DataFrame:
    result = rundir.read_result(directory)
    assert result["status"] == "done", result
    rollout = spec.n_steps * spec.n_envs
    updates = rundir.read_updates(directory)
    assert tuple(updates.columns) == rundir.UPDATE_COLUMNS
    n = -(-spec.total_timesteps // rollout)
    assert list(updates["update"]) == list(range(1, n + 1))
    assert list(updates["timestep"]) == [rollout * k for k in range(1, n + 1)]
    progress = 1 - updates["timestep"] / spec.total_timesteps
    np.testing.assert_allclose(updates["progress_remaining"], progress, rtol=1e-6)
    schedule = spec.clip_range
    np.testing.assert_allclose(updates["clip_range"], [schedule(p) for p in progress], rtol=1e-5, atol=1e-7)
    assert updates["clip_fraction"].between(0, 1).all()
    monitor = rundir.read_monitor(directory)
    assert list(monitor.columns) == ["r", "l", "t", "timestep", "env"]
    assert monitor["timestep"].max() <= result["total_timesteps"] == n * rollout
    assert set(monitor["env"]) <= set(range(spec.n_envs)) and len(monitor) == result["episodes"]
    assert result["mean_all"] == pytest.approx(monitor["r"].mean())
    assert result["last100"] == pytest.approx(monitor["r"].iloc[-100:].mean())
    evaluations = rundir.read_evaluations(directory)
    every = max(spec.eval_freq // spec.n_envs, 1) * spec.n_envs
    expected = [t for t in range(every, n * rollout + 1, every) for _ in range(spec.eval_episodes)]
    assert list(evaluations["timestep"]) == expected
    stored = json.loads((directory / "spec.json").read_text())
    assert stored["spec"] == spec.to_json()
    assert {"python", "clipdecay", "jax", "jaxlib", "gymnax", "optax", "flax", "gymnasium", "numpy"} <= set(
        stored["versions"]
    )
    run = load_run_dir(directory)  # the analysis reads it as it reads sb3 runs
    assert run.engine == "jax" and run.env_id == spec.env_id and len(run.episodes) == len(monitor)
    model = PPO.load(directory / rundir.MODEL_FILE, device="cpu")  # the policy, as an SB3 model
    assert model.num_timesteps == result["total_timesteps"] and model.use_sde == spec.use_sde
    normalizes = spec.normalize_obs or spec.normalize_reward
    assert (directory / rundir.VECNORMALIZE_FILE).exists() == normalizes
    return monitor


@pytest.mark.parametrize("env_id", list(SMOKE))
@pytest.mark.slow
def test_smoke_writes_a_complete_run_directory(tmp_path, env_id) -> None:
    spec = jax_spec(env_id, "exponential", **SMOKE[env_id])
    directory = spec.run_dir(tmp_path)
    train(spec, directory)
    monitor = check_run_dir(directory, spec)
    if env_id == "CartPole-v1":
        assert (monitor["r"] == monitor["l"]).all()
    if env_id == "Pendulum-v0":
        assert (monitor["l"] == 200).all()


@pytest.mark.slow
def test_same_seed_same_numbers_other_seed_other_numbers(tmp_path) -> None:
    spec = jax_spec("CartPole-v1", seed=3, **CARTPOLE)
    train(spec, tmp_path / "a")
    train(spec, tmp_path / "b")
    train(spec.model_copy(update={"seed": 4}), tmp_path / "c")
    columns = ["r", "l", "timestep", "env"]
    a, b, c = (rundir.read_monitor(tmp_path / name)[columns] for name in "abc")
    pd.testing.assert_frame_equal(a, b)
    assert not a.equals(c)
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    pd.testing.assert_frame_equal(rundir.read_updates(tmp_path / "a")[same], rundir.read_updates(tmp_path / "b")[same])
    pd.testing.assert_frame_equal(rundir.read_evaluations(tmp_path / "a"), rundir.read_evaluations(tmp_path / "b"))


@pytest.mark.slow
def test_evaluation_never_changes_training(tmp_path) -> None:
    with_eval = jax_spec("CartPole-v1", **CARTPOLE)
    train(with_eval, tmp_path / "eval")
    train(with_eval.model_copy(update={"eval_freq": 0}), tmp_path / "plain")
    columns = ["r", "l", "timestep", "env"]
    pd.testing.assert_frame_equal(
        rundir.read_monitor(tmp_path / "eval")[columns], rundir.read_monitor(tmp_path / "plain")[columns]
    )
    assert rundir.read_evaluations(tmp_path / "plain") is None


@pytest.mark.slow
def test_group_members_equal_single_runs(tmp_path) -> None:
    specs = [
        jax_spec("CartPole-v1", schedule, seed, **CARTPOLE) for schedule in ("linear", "constant") for seed in (0, 1)
    ]
    rows = []
    # 16 updates as calls of 5, 5, 5 and 1 (a partial last chunk); the single runs make one call of 16
    group_dirs = [tmp_path / "group" / f"{s.schedule}_{s.seed}" for s in specs]
    train_group(specs, group_dirs, progress=rows.append, updates_per_call=5)
    assert len(rows) == 16 and rows[-1]["members"] == 4 and rows[-1]["timestep"] == 4096
    assert [row["update"] for row in rows] == list(range(1, 17))
    assert rows[-1]["total_timesteps"] == 4096 and rows[-1]["fps"] > 0
    columns = ["r", "l", "timestep", "env"]
    for spec in specs:
        name = f"{spec.schedule}_{spec.seed}"
        train(spec, tmp_path / "single" / name)
        check_run_dir(tmp_path / "group" / name, spec)
        group, single = (rundir.read_monitor(tmp_path / kind / name)[columns] for kind in ("group", "single"))
        pd.testing.assert_frame_equal(group, single)
        evaluations = [rundir.read_evaluations(tmp_path / kind / name) for kind in ("group", "single")]
        pd.testing.assert_frame_equal(*evaluations)
        assert rundir.read_updates(tmp_path / "group" / name)["clip_range"].iloc[-1] == pytest.approx(
            spec.clip_range(0.0), abs=1e-7
        )


# Pendulum-v0 with VecNormalize (the evaluations use the statistics of their step) and gSDE: 7 updates
# of 2 x 64 steps, an evaluation every 40 vector steps, so some rollouts hold two of them
CHUNKED = {
    "n_steps": 64,
    "n_envs": 2,
    "batch_size": 64,
    "n_epochs": 2,
    "total_timesteps": 7 * 128,
    "eval_freq": 80,
    "eval_episodes": 1,
    "normalize_obs": True,
    "normalize_reward": True,
    "use_sde": True,
    "sde_sample_freq": 16,
}


@pytest.mark.slow
def test_chunked_calls_write_the_files_of_one_update_per_call(tmp_path) -> None:
    """K updates per compiled call (here 3, 3 and a partial 1) write exactly what one update per call
    writes: the same program per update, scanned, so XLA computes the same float32 numbers (exact
    equality, checked so; a tolerance would be needed only if XLA fused the scanned body differently)."""
    spec = jax_spec("Pendulum-v0", "exponential", 2, **CHUNKED)
    for k in (1, 3):
        train(spec, tmp_path / f"k{k}", updates_per_call=k)
    check_run_dir(tmp_path / "k3", spec)
    one, three = tmp_path / "k1", tmp_path / "k3"
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    pd.testing.assert_frame_equal(rundir.read_updates(one)[same], rundir.read_updates(three)[same], check_exact=True)
    columns = ["r", "l", "timestep", "env"]
    monitors = [rundir.read_monitor(directory)[columns] for directory in (one, three)]
    pd.testing.assert_frame_equal(*monitors, check_exact=True)
    evaluations = rundir.read_evaluations(three)
    pd.testing.assert_frame_equal(rundir.read_evaluations(one), evaluations, check_exact=True)
    per_update = (evaluations["timestep"] - 1) // (spec.n_steps * spec.n_envs)
    assert per_update.value_counts().max() == 2  # a rollout with two evaluation points
    assert rundir.read_result(one)["last100"] == rundir.read_result(three)["last100"]


@pytest.mark.slow
def test_members_that_go_non_finite_in_a_chunk_stop_at_that_update(tmp_path) -> None:
    """A learning rate that jumps to 1e30 after 30% of training (update 3 of 8) makes the parameters NaN
    in the middle of the first call of 4: rows and episodes up to and including update 3 are written,
    nothing of update 4, each member is failed, and with every member failed the group stops and raises."""
    rate = {"type": "step", "initial": 1e-3, "at": [0.3], "values": [1e30]}
    specs = [
        jax_spec("CartPole-v1", "constant", seed, total_timesteps=8 * 256, eval_freq=256, eval_episodes=1,
                 learning_rate=rate)
        for seed in (0, 1)
    ]  # fmt: skip
    with pytest.raises(FloatingPointError, match="not finite after update 3"):
        train_group(specs, [tmp_path / "0", tmp_path / "1"], updates_per_call=4)
    for seed in "01":
        result = rundir.read_result(tmp_path / seed)
        assert result["status"] == "failed" and "not finite after update 3" in result["error"]
        assert rundir.read_updates(tmp_path / seed)["update"].tolist() == [1, 2, 3]
        assert 512 < rundir.read_monitor(tmp_path / seed)["timestep"].max() <= 768
        assert rundir.read_evaluations(tmp_path / seed)["timestep"].tolist() == [256, 512]  # not the failed one's


@pytest.mark.parametrize(("n_steps", "every"), [(2048, 1250), (32, 128), (64, 40), (3, 2), (5, 1), (16, 16)])
def test_the_plans_hold_evalcallbacks_schedule(n_steps, every) -> None:
    """Every vector step count that is a multiple of ``every`` is in exactly one slot of its update's
    plan, with its step in the rollout; the padding slots of a last, partial chunk plan nothing."""
    from clipdecay.engines.jax.driver import update_plans

    n_updates, k = 7, 3
    slots = -(-n_steps // every)
    planned = []
    for start in range(0, n_updates, k):
        plans = update_plans(start, k, n_updates, n_steps, every, slots)
        assert plans.active.tolist() == [start + slot < n_updates for slot in range(k)]
        assert not plans.eval_on[~plans.active].any()
        for slot, j in zip(*np.nonzero(plans.eval_on), strict=True):
            index = start + slot
            planned.append((index, int(plans.eval_step[slot, j]), int(plans.eval_call[slot, j])))
    expected = [
        (index, step, index * n_steps + step + 1)
        for index in range(n_updates)
        for step in range(n_steps)
        if (index * n_steps + step + 1) % every == 0
    ]
    assert planned == expected


def test_the_plans_stay_unbatched_so_the_conds_branch() -> None:
    """Under ``vmap`` a ``lax.cond`` on a batched predicate becomes a select that computes both branches:
    every evaluation (and every padding slot's update) would run on every update. The plans are
    passed unbatched, so each cond of the chunk keeps a scalar predicate."""
    from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
    from clipdecay.engines.jax.driver import update_plans
    from clipdecay.engines.jax.envs import make_jax_env

    specs = [jax_spec("CartPole-v1", "linear", seed, eval_freq=1024) for seed in (0, 1)]
    env = make_jax_env("CartPole-v1")
    config = config_from_spec(specs[0], env.observation_size, True, env.n_actions, (), ())
    program = ppo.make_train(config, env, eval_episodes=2)
    stack = lambda items: jax.tree.map(lambda *xs: jnp.stack(xs), *items)  # noqa: E731
    members = stack([member_of(s) for s in specs])
    runners = jax.eval_shape(jax.vmap(program.init), members)
    keys = stack([eval_key(s) for s in specs])
    plans = update_plans(0, 3, 10, config.n_steps, 128, 1)
    jaxpr = jax.make_jaxpr(jax.vmap(program.chunk, in_axes=(0, 0, 0, None)))(runners, members, keys, plans)

    def primitives(jaxpr):
        for eqn in jaxpr.eqns:
            yield eqn
            for param in eqn.params.values():
                for sub in param if isinstance(param, (list, tuple)) else [param]:
                    inner = getattr(sub, "jaxpr", sub)
                    if hasattr(inner, "eqns"):
                        yield from primitives(inner)

    conds = [eqn for eqn in primitives(jaxpr.jaxpr) if eqn.primitive.name == "cond"]
    assert len(conds) == 2  # the padding slot's, the evaluation slot's
    assert all(eqn.invars[0].aval.shape == () for eqn in conds)


NEW_KINDS = {
    "cosine": {"type": "cosine", "initial": 0.2, "final": 0.05},
    "step": {"type": "step", "initial": 0.2, "at": [0.4, 0.7], "values": [0.1, 0.05]},
    "exponential-final": {"type": "exponential", "initial": 0.2, "alpha": 0.95, "final": 0.1},
    "kl-adaptive": {"type": "kl-adaptive", "initial": 0.2, "kl_low": 0.0, "kl_high": 0.001, "factor": 1.5},
}


@pytest.mark.slow
def test_a_group_mixing_schedule_kinds_equals_single_runs(tmp_path) -> None:
    tiny = {"total_timesteps": 1024, "eval_freq": 0}  # 4 updates of 8 x 32
    specs = [jax_spec("CartPole-v1", "linear", 0, clip_range=clip, **tiny) for clip in NEW_KINDS.values()]
    train_group(specs, [tmp_path / "group" / name for name in NEW_KINDS])
    same = [col for col in rundir.UPDATE_COLUMNS if col != "fps"]
    for name, spec in zip(NEW_KINDS, specs, strict=True):
        train(spec, tmp_path / "single" / name)
        columns = ["r", "l", "timestep", "env"]
        monitors = [rundir.read_monitor(tmp_path / kind / name)[columns] for kind in ("group", "single")]
        pd.testing.assert_frame_equal(*monitors)
        group, single = (rundir.read_updates(tmp_path / kind / name)[same] for kind in ("group", "single"))
        pd.testing.assert_frame_equal(group, single, rtol=1e-4, atol=1e-6)  # vmapped float32 sums: last bits
        pd.testing.assert_series_equal(group["clip_range"], single["clip_range"], rtol=1e-6)
        if name != "kl-adaptive":
            schedule = spec.clip_range
            expected = [schedule(p) for p in group["progress_remaining"]]
            np.testing.assert_allclose(group["clip_range"], expected, rtol=1e-6)
    assert rundir.read_updates(tmp_path / "group" / "step")["clip_range"].round(6).tolist() == [0.2, 0.1, 0.05, 0.05]


def test_group_rejects_members_that_differ_in_more_than_seed_and_schedule(tmp_path) -> None:
    a = jax_spec("CartPole-v1", **CARTPOLE)
    b = a.with_overrides({"n_epochs": 3})
    with pytest.raises(ValueError, match="n_epochs"):
        train_group([a, b], [tmp_path / "a", tmp_path / "b"])
    assert not (tmp_path / "a").exists()  # checked before any work


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"batch_size": 100}, "batch_size"),
        ({"use_sde": True}, "use_sde"),
        ({"clip_range.initial": 1e39}, "clip_range"),
        ({"time_feature": True}, "time_feature"),  # a JAX env has no TimeFeatureWrapper
    ],
)
def test_fields_the_engine_cannot_honour_are_named(overrides, field) -> None:
    with pytest.raises(ValueError, match=field):
        check_spec(jax_spec("CartPole-v1", **overrides))


def test_other_engines_are_refused() -> None:
    with pytest.raises(ValueError, match="engine"):
        check_spec(load_suite("paper").spec("CartPole-v1", "linear", 0))


@pytest.mark.slow
def test_cli_trains_with_the_jax_engine(tmp_path) -> None:
    args = ["train", "--engine", "jax", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0"]
    assert main([*args, "--timesteps", "4096", "--quiet", "--out", str(tmp_path)]) == 0
    assert rundir.is_done(tmp_path / "paper" / "jax" / "CartPole-v1" / "linear" / "seed_0")


@pytest.mark.slow
def test_cartpole_learns(tmp_path) -> None:
    # the paper's CartPole settings with half the budget; a random policy averages about 22
    spec = jax_spec("CartPole-v1", "linear", 0, total_timesteps=50_000, eval_freq=0)
    train(spec, tmp_path)
    assert rundir.read_result(tmp_path)["last100"] > 150


@pytest.mark.slow
def test_an_error_that_stops_a_group_fails_every_member(tmp_path) -> None:
    specs = [jax_spec("CartPole-v1", "linear", seed, **CARTPOLE) for seed in (0, 1)]

    def progress(row) -> None:
        if row["update"] == 2:
            raise RuntimeError("stopped by the progress callback")

    with pytest.raises(RuntimeError, match="stopped"):
        train_group(specs, [tmp_path / "0", tmp_path / "1"], progress=progress)
    for seed in "01":
        result = rundir.read_result(tmp_path / seed)
        assert result["status"] == "failed" and "stopped by the progress callback" in result["error"]
        assert len(rundir.read_updates(tmp_path / seed)) == 2  # what was logged stays


@pytest.mark.parametrize("env_id", ["CartPole-v1", "Acrobot-v1", "Pendulum-v0"])
@pytest.mark.slow
def test_no_compiled_program_runs_a_batched_lapack_kernel(env_id) -> None:
    """The deadlock of docs/jax_engine.md ("The hang"), kept out by construction.

    A batched LAPACK kernel (flax's orthogonal init is a QR, and under ``vmap`` a batched one) is split
    over XLA's intra-op pool by jaxlib 0.10.x while the pool thread that called it blocks; two at once
    on a 2-thread pool wait for each other for good. So the group's chunk has no LAPACK call, and the
    init, compiled for one member, runs each QR on a single matrix (rank 2, which jaxlib runs inline).
    """
    import re

    from clipdecay.engines.jax.adapters import config_from_spec
    from clipdecay.engines.jax.driver import _compiled
    from clipdecay.engines.jax.envs import make_jax_env

    env = make_jax_env(env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    spec = load_suite("paper").spec(env_id, "constant", 0, engine="jax")
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    init, chunk = _compiled(config, env_id, 3, 2, 1, 2)  # 3 members, 2 updates per call, evaluation on
    lapack = re.compile(r'custom_call_target="lapack_\w+".*?operand_layout_constraints=\{\w+\[([\d,]*)\]')
    init_calls = [match.group(1) for match in lapack.finditer(init.as_text())]
    assert init_calls, "the orthogonal init should show its QR; has the init changed?"
    assert all(len(dims.split(",")) == 2 for dims in init_calls), f"batched LAPACK operands in init: {init_calls}"
    assert not lapack.search(chunk.as_text()), "the chunk of updates runs a LAPACK kernel"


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
    params = jax.jit(ppo.init_learner, static_argnums=0)(config, jax.random.PRNGKey(0), jax_schedules.params(0.2)).params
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


def test_a_user_schedule_class_is_refused_by_name_before_training(tmp_path, capsys) -> None:
    args = ["train", "--env", "CartPole-v1", "--schedule", "linear", "--seed", "0", "--engine", "jax"]
    setting = "clip_range.type=user_schedules:SquareRootClip"
    assert main([*args, "--set", setting, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "clip_range.type: user_schedules:SquareRootClip is a user's class, which only the sb3 engine runs" in err
    assert not any(tmp_path.iterdir())
    built_in = jax_spec("CartPole-v1", clip_range={"type": "clipdecay.schedules:CosineClip", "initial": 0.2})
    check_spec(built_in)  # a built-in type named by its path is data: the jax engine runs it
