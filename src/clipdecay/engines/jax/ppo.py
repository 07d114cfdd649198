"""PPO in JAX: Stable-Baselines3's PPO, written out top to bottom in one file (CleanRL / PureJaxRL style).

Read it in order: config, schedules, networks, action distributions (Categorical, DiagGaussian,
gSDE), the loss, one update over a filled rollout buffer (GAE, epochs, minibatches, Adam), the
rollout on a JAX environment (``make_rollout``), evaluation, and ``make_train`` which puts them
together: an update is a rollout, its evaluations and PPO.train, and K updates are one ``lax.scan``.

Every trick is SB3's and says where it comes from. Paths are relative to the installed package
``stable_baselines3/`` (SB3 2.x):

* ``ppo/ppo.py``                      ``PPO.train``: the loss, clip fraction, approx KL, logging
* ``common/on_policy_algorithm.py``   ``collect_rollouts`` (timeout bootstrap, action clipping, gSDE
                                      resampling) and ``learn`` (the progress_remaining schedule)
* ``common/buffers.py``               ``RolloutBuffer.compute_returns_and_advantage`` (GAE) and ``get``
* ``common/policies.py``              ``ActorCriticPolicy`` (separate pi/vf MLPs, orthogonal init gains)
* ``common/distributions.py``         ``CategoricalDistribution``, ``DiagGaussianDistribution``,
                                      ``StateDependentNoiseDistribution``
* ``common/vec_env/vec_normalize.py`` observation / reward normalization (``normalize.py`` here)

Everything is float32. ``make_train(config, env)`` returns pure functions; ``jax.vmap`` over their
``Member`` argument (seed key and clip / learning-rate schedule parameters) trains many runs as one
program.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from clipdecay.engines.jax import normalize as vecnorm
from clipdecay.engines.jax import schedules

# ------------------------------------------------------------------------------------------------
# 1. Config: the static hyperparameters of a run (everything a group of runs shares)
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    """Static hyperparameters; the RunSpec fields of the same names (SB3's PPO arguments).

    :param observation_size: length of the (flat) observation vector.
    :param discrete: Discrete action space (Categorical policy) or Box (Gaussian / gSDE policy).
    :param action_dim: number of discrete actions, or the Box's dimension.
    :param action_low: Box lower bounds (actions are clipped to them before the env step); () if discrete.
    :param action_high: Box upper bounds; () if discrete.

    The budget is no field here but ``Member.total_timesteps`` (data), so that runs of other budgets
    reuse a compiled program.
    """

    observation_size: int
    discrete: bool
    action_dim: int
    action_low: tuple[float, ...]
    action_high: tuple[float, ...]
    n_envs: int
    n_steps: int
    batch_size: int
    n_epochs: int
    gamma: float
    gae_lambda: float
    ent_coef: float
    vf_coef: float
    clip_range_vf: float | None
    value_clip_loss: str  # "clipped" (SB3) or "max" (CleanRL); see ppo_loss
    max_grad_norm: float
    normalize_advantage: bool
    use_sde: bool
    sde_sample_freq: int
    net_arch_pi: tuple[int, ...]
    net_arch_vf: tuple[int, ...]
    activation: str
    ortho_init: bool
    log_std_init: float
    normalize_obs: bool
    normalize_reward: bool
    normalize_reward_reset: str  # "episode_end" (VecNormalize) or "termination" (Gymnasium's NormalizeReward)
    bootstrap_timeouts: bool

    def __post_init__(self) -> None:
        check_minibatches(self.n_steps, self.n_envs, self.batch_size)

    @property
    def rollout_size(self) -> int:
        return self.n_steps * self.n_envs

    def n_updates(self, total_timesteps: int) -> int:
        """SB3's ``learn`` loops while ``num_timesteps < total_timesteps``: ceil(T / rollout) updates."""
        return -(-total_timesteps // self.rollout_size)


def check_minibatches(n_steps: int, n_envs: int, batch_size: int) -> None:
    """Raise ``ValueError`` unless ``batch_size`` divides the rollout: SB3 would train on a last, smaller
    minibatch, which a compiled program with static shapes does not (the jax engine's ``check_spec``
    asks this too, before anything is created)."""
    rollout = n_steps * n_envs
    if rollout % batch_size:
        raise ValueError(
            f"{batch_size} does not divide n_steps * n_envs = {rollout}; the jax engine needs equal minibatches "
            "(SB3 would train on a last, smaller one): pick a divisor"
        )


# ------------------------------------------------------------------------------------------------
# 2. Schedules as data: a run's clip range and learning rate (``schedules.py``: the arrays of a spec's
#    schedule object, ``schedules.value`` at a progress_remaining, ``schedules.kl_adapt``'s feedback)
# ------------------------------------------------------------------------------------------------


class Member(NamedTuple):
    """What may differ between the runs of one compiled program (vmapped, leading axis = members)."""

    key: jax.Array  # jax.random.PRNGKey(seed)
    total_timesteps: jax.Array  # int32 budget T of progress_remaining = 1 - t / T
    clip_range: schedules.ScheduleParams
    learning_rate: schedules.ScheduleParams


# ------------------------------------------------------------------------------------------------
# 3. Networks: SB3's MlpPolicy with separate pi and vf networks (common/policies.py ActorCriticPolicy)
# ------------------------------------------------------------------------------------------------


def _dense(features: int, fan_in: int, gain: float, ortho_init: bool) -> nn.Dense:
    """A Linear layer initialised as SB3 does it.

    ortho_init (policies.py ``ActorCriticPolicy._build`` -> ``init_weights``): orthogonal weights
    with ``gain`` (sqrt(2) hidden, 0.01 policy head, 1 value head), zero biases. Otherwise PyTorch's
    default ``nn.Linear`` init: kaiming_uniform(a=sqrt(5)) = U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for the
    weights, and the same bound for the biases.
    """
    if ortho_init:
        return nn.Dense(features, kernel_init=nn.initializers.orthogonal(gain), bias_init=nn.initializers.zeros)
    bound = 1.0 / math.sqrt(fan_in)

    def bias_init(key: jax.Array, shape: tuple[int, ...], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, -bound, bound)

    return nn.Dense(
        features, kernel_init=nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform"), bias_init=bias_init
    )


class ActorCritic(nn.Module):
    """pi MLP -> action head (logits or Gaussian mean); vf MLP -> value; plus the log_std parameter.

    ``log_std`` is state independent: shape (action_dim,) for DiagGaussian
    (distributions.py ``DiagGaussianDistribution.proba_distribution_net``) or (latent_dim, action_dim)
    for gSDE with full_std=True (``StateDependentNoiseDistribution.proba_distribution_net``), filled
    with log_std_init and never touched by ortho_init (SB3 initialises modules only).
    """

    config: Config

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array | None, jax.Array]:
        c = self.config
        activation = {"tanh": nn.tanh, "relu": nn.relu}[c.activation]
        latent_pi, fan_in = obs, c.observation_size
        for width in c.net_arch_pi:
            latent_pi, fan_in = activation(_dense(width, fan_in, math.sqrt(2), c.ortho_init)(latent_pi)), width
        head = _dense(c.action_dim, fan_in, 0.01, c.ortho_init)(latent_pi)
        latent_vf, fan_in = obs, c.observation_size
        for width in c.net_arch_vf:
            latent_vf, fan_in = activation(_dense(width, fan_in, math.sqrt(2), c.ortho_init)(latent_vf)), width
        value = _dense(1, fan_in, 1.0, c.ortho_init)(latent_vf)[..., 0]
        log_std = None
        if not c.discrete:
            shape = (c.net_arch_pi[-1], c.action_dim) if c.use_sde else (c.action_dim,)
            log_std = self.param("log_std", nn.initializers.constant(c.log_std_init), shape)
        return latent_pi, head, log_std, value


# ------------------------------------------------------------------------------------------------
# 4. Action distributions (common/distributions.py)
# ------------------------------------------------------------------------------------------------

GSDE_EPSILON = 1e-6  # StateDependentNoiseDistribution(epsilon=1e-6)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


class Distribution(NamedTuple):
    """Categorical logits (``scale`` None), or a diagonal Normal(loc, scale)."""

    loc: jax.Array
    scale: jax.Array | None


def distribution(config: Config, latent_pi: jax.Array, head: jax.Array, log_std: jax.Array | None) -> Distribution:
    """The policy's distribution at these latents (policies.py ``_get_action_dist_from_latent``).

    gSDE: ``variance = (latent_pi ** 2) @ exp(log_std) ** 2`` with the latent detached
    (learn_features=False), ``scale = sqrt(variance + 1e-6)`` (``proba_distribution``).
    """
    if config.discrete:
        return Distribution(head, None)
    if config.use_sde:
        variance = jax.lax.stop_gradient(latent_pi) ** 2 @ jnp.exp(log_std) ** 2
        return Distribution(head, jnp.sqrt(variance + GSDE_EPSILON))
    return Distribution(head, jnp.broadcast_to(jnp.exp(log_std), head.shape))


def log_prob(dist: Distribution, action: jax.Array) -> jax.Array:
    """Log-likelihood of ``action``, summed over action dimensions (``sum_independent_dims``)."""
    if dist.scale is None:
        log_p = jax.nn.log_softmax(dist.loc)
        return jnp.take_along_axis(log_p, action[..., None].astype(jnp.int32), axis=-1)[..., 0]
    z = (action - dist.loc) / dist.scale
    return jnp.sum(-0.5 * z**2 - jnp.log(dist.scale) - _HALF_LOG_2PI, axis=-1)


def entropy(dist: Distribution) -> jax.Array:
    """Analytic entropy (SB3 has one for all three distributions used here)."""
    if dist.scale is None:
        log_p = jax.nn.log_softmax(dist.loc)
        return -jnp.sum(jnp.exp(log_p) * log_p, axis=-1)
    return jnp.sum(0.5 + _HALF_LOG_2PI + jnp.log(dist.scale), axis=-1)


def mode(dist: Distribution) -> jax.Array:
    """The deterministic action (``deterministic=True``): argmax of the logits, or the mean."""
    return jnp.argmax(dist.loc, axis=-1) if dist.scale is None else dist.loc


def exploration_matrices(key: jax.Array, log_std: jax.Array, n_envs: int) -> jax.Array:
    """gSDE's noise weights, one matrix per env: N(0, exp(log_std)) of shape (n_envs, latent, action)
    (``sample_weights(log_std, batch_size=n_envs)``, called by ``policy.reset_noise(n_envs)``)."""
    std = jnp.exp(jax.lax.stop_gradient(log_std))
    return jax.random.normal(key, (n_envs, *log_std.shape)) * std


def sample(
    config: Config, key: jax.Array, dist: Distribution, latent_pi: jax.Array, noise: jax.Array | None
) -> jax.Array:
    """A stochastic action. gSDE: ``mean + latent_pi @ exploration_matrix`` of each env
    (``StateDependentNoiseDistribution.get_noise``: bmm over the per-env matrices), no fresh noise."""
    if dist.scale is None:
        return jax.random.categorical(key, dist.loc).astype(jnp.int32)
    if config.use_sde:
        return dist.loc + jnp.einsum("el,ela->ea", jax.lax.stop_gradient(latent_pi), noise)
    return dist.loc + dist.scale * jax.random.normal(key, dist.loc.shape)


# ------------------------------------------------------------------------------------------------
# 5. The loss (ppo/ppo.py PPO.train), for one minibatch
# ------------------------------------------------------------------------------------------------


class Batch(NamedTuple):
    """A flat rollout buffer (or a minibatch of it)."""

    obs: jax.Array
    actions: jax.Array
    old_values: jax.Array
    old_log_prob: jax.Array
    advantages: jax.Array
    returns: jax.Array


class LossInfo(NamedTuple):
    loss: jax.Array
    policy_loss: jax.Array
    value_loss: jax.Array
    entropy: jax.Array
    clip_fraction: jax.Array
    approx_kl: jax.Array


def ppo_loss(
    config: Config, network: ActorCritic, params: Any, batch: Batch, clip_range: jax.Array
) -> tuple[jax.Array, LossInfo]:
    """The clipped surrogate objective (Schulman et al. 2017, eq. 7) plus value and entropy terms."""
    latent_pi, head, log_std, values = network.apply(params, batch.obs)
    dist = distribution(config, latent_pi, head, log_std)
    new_log_prob = log_prob(dist, batch.actions)

    advantages = batch.advantages
    # per-minibatch normalization, skipped for a minibatch of one (SB3 GH #325); torch's std is the
    # unbiased one (ddof=1)
    if config.normalize_advantage and config.batch_size > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std(ddof=1) + 1e-8)

    log_ratio = new_log_prob - batch.old_log_prob
    ratio = jnp.exp(log_ratio)
    policy_loss = -jnp.minimum(advantages * ratio, advantages * jnp.clip(ratio, 1 - clip_range, 1 + clip_range)).mean()
    if config.clip_range_vf is None:
        value_loss = jnp.mean((batch.returns - values) ** 2)
    else:
        # the prediction kept within clip_range_vf of the rollout's value. SB3's PPO.train takes the loss
        # of the clipped prediction alone; CleanRL's ppo_continuous_action.py (and OpenAI Baselines'
        # PPO2) the larger of the clipped and the unclipped losses, per sample
        clipped = batch.old_values + jnp.clip(values - batch.old_values, -config.clip_range_vf, config.clip_range_vf)
        if config.value_clip_loss == "max":
            value_loss = jnp.mean(jnp.maximum((batch.returns - values) ** 2, (batch.returns - clipped) ** 2))
        else:
            value_loss = jnp.mean((batch.returns - clipped) ** 2)
    mean_entropy = entropy(dist).mean()
    loss = policy_loss - config.ent_coef * mean_entropy + config.vf_coef * value_loss  # entropy_loss = -mean(entropy)

    info = LossInfo(
        loss=loss,
        policy_loss=policy_loss,
        value_loss=value_loss,
        entropy=mean_entropy,
        clip_fraction=jnp.mean(jnp.abs(ratio - 1) > clip_range),
        # http://joschu.net/blog/kl-approx.html, SB3 issue #417
        approx_kl=jax.lax.stop_gradient(jnp.mean((ratio - 1) - log_ratio)),
    )
    return loss, info


# ------------------------------------------------------------------------------------------------
# 6. GAE (buffers.py RolloutBuffer.compute_returns_and_advantage)
# ------------------------------------------------------------------------------------------------


def gae(
    rewards: jax.Array,
    values: jax.Array,
    episode_starts: jax.Array,
    last_values: jax.Array,
    last_dones: jax.Array,
    gamma: float,
    gae_lambda: float,
) -> tuple[jax.Array, jax.Array]:
    """GAE(lambda) advantages and TD(lambda) returns (``returns = advantages + values``).

    Arrays are (n_steps, n_envs). ``episode_starts[t]`` says the observation at t began an episode,
    so the step t-1 before it was the last of its episode (SB3 stores ``_last_episode_starts``).
    ``last_dones`` are the dones of the final step, ``last_values`` V(obs after the final step).
    """
    next_non_terminal = jnp.concatenate([1.0 - episode_starts[1:], (1.0 - last_dones)[None]]).astype(jnp.float32)
    next_values = jnp.concatenate([values[1:], last_values[None]])
    deltas = rewards + gamma * next_values * next_non_terminal - values

    def backward(last_gae_lam: jax.Array, x: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        delta, non_terminal = x
        last_gae_lam = delta + gamma * gae_lambda * non_terminal * last_gae_lam
        return last_gae_lam, last_gae_lam

    _, advantages = jax.lax.scan(backward, jnp.zeros_like(last_values), (deltas, next_non_terminal), reverse=True)
    return advantages, advantages + values


def explained_variance(y_pred: jax.Array, y_true: jax.Array) -> jax.Array:
    """1 - Var[y - y_pred] / Var[y], NaN when Var[y] = 0 (common/utils.py ``explained_variance``)."""
    var_y = jnp.var(y_true)
    return jnp.where(var_y == 0, jnp.nan, 1 - jnp.var(y_true - y_pred) / jnp.where(var_y == 0, 1.0, var_y))


# ------------------------------------------------------------------------------------------------
# 7. One PPO update over a filled buffer: GAE, n_epochs x minibatches, Adam
# ------------------------------------------------------------------------------------------------


def make_optimizer(config: Config) -> optax.GradientTransformation:
    """Global-norm gradient clipping then Adam(eps=1e-5), SB3's ``clip_grad_norm_`` + ``th.optim.Adam``.

    The learning rate is applied outside (``-lr * update``) because it changes every update.
    optax's ``scale_by_adam`` is torch's Adam: both divide the bias-corrected first moment by
    ``sqrt(bias-corrected second moment) + eps`` (eps outside the root; optax's eps_root=0).
    torch's clip coefficient is ``max_norm / (norm + 1e-6)``, optax's ``max_norm / norm``.
    """
    return optax.chain(optax.clip_by_global_norm(config.max_grad_norm), optax.scale_by_adam(eps=1e-5))


class Learner(NamedTuple):
    """What one update hands the next: the network, Adam's state, and kl-adaptive's clip range (the
    value the next update uses; carried for every kind, read for kl-adaptive only)."""

    params: Any
    opt_state: Any
    clip_range: jax.Array


class UpdateInfo(NamedTuple):
    """What PPO.train logs for one update: the updates.csv row (minus update, timestep, fps), and
    ``loss`` and ``std``, which only its TensorBoard scalars carry."""

    progress_remaining: jax.Array
    clip_range: jax.Array
    learning_rate: jax.Array
    clip_fraction: jax.Array  # mean over every minibatch of every epoch
    approx_kl: jax.Array  # mean over the minibatches of the last epoch (SB3's approx_kl_divs list)
    entropy: jax.Array
    policy_loss: jax.Array
    value_loss: jax.Array
    explained_variance: jax.Array
    loss: jax.Array  # the last minibatch's loss (train/loss is loss.item() after the loops)
    std: jax.Array | None  # mean exp(log_std) after the update (train/std); None for a Categorical policy


class Rollout(NamedTuple):
    """What a rollout leaves in SB3's RolloutBuffer, arrays (n_steps, n_envs, ...)."""

    obs: jax.Array
    actions: jax.Array
    rewards: jax.Array  # normalized when the spec says so, with gamma * V(final obs) added at cuts
    episode_starts: jax.Array
    values: jax.Array
    log_probs: jax.Array
    last_values: jax.Array  # (n_envs,) V(obs after the last step)
    last_dones: jax.Array  # (n_envs,)


def make_learn(
    config: Config,
) -> Callable[[Learner, Rollout, jax.Array, Member, jax.Array], tuple[Learner, UpdateInfo]]:
    """``learn(learner, rollout, num_timesteps, member, key)``: PPO.train for one filled buffer."""
    network = ActorCritic(config)
    optimizer = make_optimizer(config)
    n_minibatches = config.rollout_size // config.batch_size

    def learn(
        learner: Learner, rollout: Rollout, num_timesteps: jax.Array, member: Member, key: jax.Array
    ) -> tuple[Learner, UpdateInfo]:
        # the schedules see progress_remaining computed after the rollout (on_policy_algorithm.learn)
        progress_remaining = 1.0 - num_timesteps.astype(jnp.float32) / member.total_timesteps.astype(jnp.float32)
        clip_range = jnp.where(
            member.clip_range.kind == schedules.KL_ADAPTIVE,
            learner.clip_range,  # feedback: what the previous update's KL made it
            schedules.value(member.clip_range, progress_remaining),
        )
        learning_rate = schedules.value(member.learning_rate, progress_remaining)  # _update_learning_rate

        advantages, returns = gae(
            rollout.rewards,
            rollout.values,
            rollout.episode_starts,
            rollout.last_values,
            rollout.last_dones,
            config.gamma,
            config.gae_lambda,
        )

        def flat(x: jax.Array) -> jax.Array:
            return x.reshape((config.rollout_size, *x.shape[2:]))

        buffer = Batch(
            obs=flat(rollout.obs),
            actions=flat(rollout.actions),
            old_values=flat(rollout.values),
            old_log_prob=flat(rollout.log_probs),
            advantages=flat(advantages),
            returns=flat(returns),
        )

        def minibatch_step(learner: Learner, indices: jax.Array) -> tuple[Learner, LossInfo]:
            batch = jax.tree.map(lambda x: x[indices], buffer)
            grads, info = jax.grad(ppo_loss, argnums=2, has_aux=True)(
                config, network, learner.params, batch, clip_range
            )
            updates, opt_state = optimizer.update(grads, learner.opt_state)
            params = optax.apply_updates(learner.params, jax.tree.map(lambda u: -learning_rate * u, updates))
            return Learner(params, opt_state, learner.clip_range), info

        def epoch(learner: Learner, epoch_key: jax.Array) -> tuple[Learner, LossInfo]:
            # RolloutBuffer.get: a fresh permutation per epoch, split into batch_size chunks
            permutation = jax.random.permutation(epoch_key, config.rollout_size)
            return jax.lax.scan(minibatch_step, learner, permutation.reshape(n_minibatches, config.batch_size))

        learner, infos = jax.lax.scan(epoch, learner, jax.random.split(key, config.n_epochs))  # (epochs, minibatches)
        approx_kl = infos.approx_kl[-1].mean()
        learner = learner._replace(clip_range=schedules.kl_adapt(member.clip_range, clip_range, approx_kl))
        info = UpdateInfo(
            progress_remaining=progress_remaining,
            clip_range=clip_range,
            learning_rate=learning_rate,
            clip_fraction=infos.clip_fraction.mean(),
            approx_kl=approx_kl,
            entropy=infos.entropy.mean(),
            policy_loss=infos.policy_loss.mean(),
            value_loss=infos.value_loss.mean(),
            explained_variance=explained_variance(buffer.old_values, buffer.returns),
            loss=infos.loss[-1, -1],
            std=None if config.discrete else jnp.exp(learner.params["params"]["log_std"]).mean(),
        )
        return learner, info

    return learn


def init_learner(config: Config, key: jax.Array, clip_range: schedules.ScheduleParams) -> Learner:
    """Fresh network parameters and optimizer state; the clip schedule's initial value to carry."""
    params = ActorCritic(config).init(key, jnp.zeros((1, config.observation_size), jnp.float32))
    return Learner(params, make_optimizer(config).init(params), clip_range.initial)


def params_finite(params: Any) -> jax.Array:
    """False when any parameter is NaN or infinite (the run is then failed)."""
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(params)]))


# ------------------------------------------------------------------------------------------------
# 8. The policy step (policies.py ActorCriticPolicy.forward) and evaluation's deterministic action
# ------------------------------------------------------------------------------------------------


def make_act(config: Config) -> Callable[..., tuple[jax.Array, jax.Array, jax.Array, jax.Array]]:
    """``act(params, obs, noise, key) -> (action, env_action, value, log_prob)``.

    ``env_action`` is the action clipped to the Box bounds (collect_rollouts clips before env.step);
    the unclipped ``action`` is what the buffer stores and what the log-prob is of.
    """
    network = ActorCritic(config)

    def act(params: Any, obs: jax.Array, noise: jax.Array | None, key: jax.Array) -> tuple[jax.Array, ...]:
        latent_pi, head, log_std, value = network.apply(params, obs)
        dist = distribution(config, latent_pi, head, log_std)
        action = sample(config, key, dist, latent_pi, noise)
        return action, clip_action(config, action), value, log_prob(dist, action)

    return act


def clip_action(config: Config, action: jax.Array) -> jax.Array:
    if config.discrete:
        return action
    return jnp.clip(action, jnp.asarray(config.action_low), jnp.asarray(config.action_high))


def make_predict(config: Config) -> Callable[[Any, jax.Array], jax.Array]:
    """``predict(params, normalized_obs) -> env action``, deterministic (policy.predict(deterministic=True)
    clips a Box action to its bounds too)."""
    network = ActorCritic(config)

    def predict(params: Any, obs: jax.Array) -> jax.Array:
        latent_pi, head, log_std, _ = network.apply(params, obs)
        return clip_action(config, mode(distribution(config, latent_pi, head, log_std)))

    return predict


def make_value(config: Config) -> Callable[[Any, jax.Array], jax.Array]:
    """``value(params, normalized_obs) -> V`` (policy.predict_values)."""
    network = ActorCritic(config)
    return lambda params, obs: network.apply(params, obs)[3]


# ------------------------------------------------------------------------------------------------
# 9. The compiled path: the rollout on a JAX env (on_policy_algorithm.collect_rollouts), evaluation,
#    whole updates, and chunks of K updates in one program
# ------------------------------------------------------------------------------------------------


class RunnerState(NamedTuple):
    """Everything a run carries from one update to the next."""

    learner: Learner
    env_state: Any  # (n_envs, ...) JAX env states
    last_obs: jax.Array  # (n_envs, obs) as the policy sees it (normalized with the stats of its step)
    episode_starts: jax.Array  # (n_envs,) bool, SB3's _last_episode_starts
    norm: vecnorm.Normalizer  # VecNormalize statistics (normalize.py)
    episode_return: jax.Array  # (n_envs,) raw return of the running episode (Monitor)
    episode_length: jax.Array  # (n_envs,) int32
    num_timesteps: jax.Array  # int32 global env steps
    key: jax.Array


class Episodes(NamedTuple):
    """Per step of a rollout (n_steps, n_envs): the Monitor's view (raw rewards)."""

    done: jax.Array
    returns: jax.Array
    lengths: jax.Array


def make_rollout(
    config: Config, env: Any
) -> Callable[[RunnerState, jax.Array, jax.Array], tuple[RunnerState, Rollout, Episodes, vecnorm.Normalizer | None]]:
    """``rollout(runner, noise_key, rollout_key) -> (runner, buffer, episodes, step_norms)``:
    ``collect_rollouts``, ``n_steps`` vector steps of ``n_envs`` envs with the runner's policy.

    ``runner`` comes back with the envs, the Monitor counters, the VecNormalize statistics and
    ``num_timesteps`` advanced (its learner and key untouched); ``step_norms`` are the statistics
    after each step (n_steps, ...), which the evaluations at those steps use (None when the
    observations are not normalized).
    """
    act = make_act(config)
    value_fn = make_value(config)

    def rollout(
        runner: RunnerState, noise_key: jax.Array, rollout_key: jax.Array
    ) -> tuple[RunnerState, Rollout, Episodes, vecnorm.Normalizer | None]:
        params = runner.learner.params
        noise = None
        if config.use_sde:  # policy.reset_noise(n_envs) at the start of collect_rollouts
            noise = exploration_matrices(noise_key, params["params"]["log_std"], config.n_envs)

        def env_step(carry: tuple, x: tuple[jax.Array, jax.Array]) -> tuple[tuple, tuple]:
            env_state, last_obs, episode_starts, norm, ep_return, ep_length, noise = carry
            step_index, step_key = x
            act_key, env_key, resample_key = jax.random.split(step_key, 3)
            if config.use_sde and config.sde_sample_freq > 0:  # a new matrix every sde_sample_freq steps
                noise = jax.lax.cond(
                    (step_index % config.sde_sample_freq == 0) & (step_index > 0),
                    lambda: exploration_matrices(resample_key, params["params"]["log_std"], config.n_envs),
                    lambda: noise,
                )
            action, env_action, value, action_log_prob = act(params, last_obs, noise, act_key)
            out = jax.vmap(env.step)(jax.random.split(env_key, config.n_envs), env_state, env_action)
            done = out.terminated | out.truncated

            # Monitor: raw rewards, one row per finished episode
            ep_return = ep_return + out.reward
            ep_length = ep_length + 1
            episodes = Episodes(done, ep_return, ep_length)
            ep_return = jnp.where(done, 0.0, ep_return)
            ep_length = jnp.where(done, 0, ep_length)

            # VecNormalize.step_wait: update stats with the new obs, normalize obs and final obs, scale reward
            obs, final_obs, reward = out.obs, out.final_obs, out.reward
            if config.normalize_obs:
                norm = vecnorm.update_obs(norm, obs)
                obs, final_obs = vecnorm.normalize_obs(norm, obs), vecnorm.normalize_obs(norm, final_obs)
            if config.normalize_reward:
                # the running return restarts at any episode end (VecNormalize) or at a termination only
                restart = out.terminated if config.normalize_reward_reset == "termination" else done
                norm, reward = vecnorm.update_and_normalize_reward(norm, reward, restart, config.gamma)
            if config.bootstrap_timeouts:
                # collect_rollouts (SB3 GH #633): at a time-limit cut, bootstrap with V(terminal obs)
                cut = out.truncated & ~out.terminated
                reward = reward + jnp.where(cut, config.gamma * value_fn(params, final_obs), 0.0)
            transition = (last_obs, action, reward, episode_starts, value, action_log_prob)
            step_norm = norm if config.normalize_obs else None
            return (out.state, obs, done, norm, ep_return, ep_length, noise), (transition, episodes, step_norm)

        r = runner
        carry = (r.env_state, r.last_obs, r.episode_starts, r.norm, r.episode_return, r.episode_length, noise)
        xs = (jnp.arange(config.n_steps), jax.random.split(rollout_key, config.n_steps))
        carry, (transitions, episodes, step_norms) = jax.lax.scan(env_step, carry, xs)
        env_state, last_obs, last_dones, norm, ep_return, ep_length, _ = carry
        obs, actions, rewards, episode_starts, values, log_probs = transitions
        buffer = Rollout(
            obs=obs,
            actions=actions,
            rewards=rewards,
            episode_starts=episode_starts,
            values=values,
            log_probs=log_probs,
            last_values=value_fn(params, last_obs),
            last_dones=last_dones,
        )
        runner = runner._replace(
            env_state=env_state,
            last_obs=last_obs,
            episode_starts=last_dones,
            norm=norm,
            episode_return=ep_return,
            episode_length=ep_length,
            num_timesteps=runner.num_timesteps + config.rollout_size,
        )
        return runner, buffer, episodes, step_norms

    return rollout


def make_evaluate(config: Config, env: Any, eval_episodes: int = 5) -> Callable[..., tuple[jax.Array, jax.Array]]:
    """``evaluate(params, norm, key) -> (returns, lengths)`` of ``eval_episodes`` episodes on ``env``."""
    predict = make_predict(config)

    def evaluate(params: Any, norm: vecnorm.Normalizer | None, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """rl-zoo3's EvalCallback (``evaluate_policy``): ``eval_episodes`` deterministic episodes on one
        env, observations normalized with the training statistics (frozen), raw rewards.
        ``key`` is the evaluation's own stream: evaluation never draws from training's."""
        reset_key, key = jax.random.split(key)
        env_state, obs = env.reset(reset_key)

        def cond(carry: tuple) -> jax.Array:
            return carry[4] < eval_episodes

        def body(carry: tuple) -> tuple:
            env_state, obs, ep_return, ep_length, count, returns, lengths, key = carry
            key, step_key = jax.random.split(key)
            normalized = vecnorm.normalize_obs(norm, obs) if config.normalize_obs else obs
            out = env.step(step_key, env_state, predict(params, normalized))
            ep_return, ep_length = ep_return + out.reward, ep_length + 1
            done = out.terminated | out.truncated
            returns = jnp.where(done, returns.at[count].set(ep_return), returns)
            lengths = jnp.where(done, lengths.at[count].set(ep_length), lengths)
            return (
                out.state,
                out.obs,
                jnp.where(done, 0.0, ep_return),
                jnp.where(done, 0, ep_length),
                count + done.astype(jnp.int32),
                returns,
                lengths,
                key,
            )

        zeros = jnp.zeros(eval_episodes, jnp.float32)
        carry = (env_state, obs, jnp.float32(0), jnp.int32(0), jnp.int32(0), zeros, zeros.astype(jnp.int32), key)
        carry = jax.lax.while_loop(cond, body, carry)
        return carry[5], carry[6]

    return evaluate


class UpdatePlan(NamedTuple):
    """What the host decides for one update of a chunk, the same for every member: passed unbatched
    (``vmap`` ``in_axes=None``), so that the ``lax.cond``s on it stay branches under ``vmap``. A
    batched predicate would turn each cond into a select that computes both sides for every update.

    EvalCallback's schedule depends only on the count of vector steps, so it is known ahead: an
    update's rollout holds at most ``ceil(n_steps / eval_every)`` evaluation points (Pendulum's 2048
    steps with one every 1250 hold one or two), the static number of evaluation slots.
    """

    active: jax.Array  # bool: False for the padding slots of a run's last, partial chunk
    eval_on: jax.Array  # (slots,) bool: an evaluation in this slot
    eval_step: jax.Array  # (slots,) int32: after which step of the rollout (0-based)
    eval_call: jax.Array  # (slots,) int32: EvalCallback's n_calls there, folded into the evaluation key


class UpdateOutput(NamedTuple):
    """What the host gets of one update (stacked along a leading K axis by ``Program.chunk``)."""

    info: UpdateInfo
    episodes: Episodes
    eval_returns: jax.Array  # (slots, eval_episodes) float32, raw returns; zeros in a slot without evaluation
    eval_lengths: jax.Array  # (slots, eval_episodes) int32
    finite: jax.Array  # parameters finite after the update


class Program(NamedTuple):
    """``make_train``'s functions (pure, jittable; ``chunk`` vmappable over members with ``in_axes``
    ``(0, 0, 0, None)``)."""

    init: Callable[[Member], RunnerState]
    chunk: Callable[[RunnerState, Member, jax.Array, UpdatePlan], tuple[RunnerState, UpdateOutput]]


def make_train(config: Config, env: Any, eval_episodes: int = 5) -> Program:
    """PPO on a JAX environment (``clipdecay.engines.jax.envs.JaxEnv``, single env with auto-reset).

    ``chunk(runner, member, eval_key, plans)`` runs K updates as one ``lax.scan`` (K is the leading
    length of ``plans``; PureJaxRL's whole-run scan cut into pieces), each one rollout, its
    evaluations and PPO.train, and returns every update's ``UpdateOutput`` stacked. The engine's
    driver calls it from a thin Python loop and writes the K updates' rows and episodes after each
    call, so the run files grow while training runs (docs/jax_engine.md says why and how K is chosen).
    """
    rollout = make_rollout(config, env)
    learn = make_learn(config)
    evaluate = make_evaluate(config, env, eval_episodes)

    def init(member: Member) -> RunnerState:
        key, init_key, reset_key = jax.random.split(member.key, 3)
        env_state, obs = jax.vmap(env.reset)(jax.random.split(reset_key, config.n_envs))
        norm = vecnorm.init_normalizer(config.observation_size, config.n_envs)
        if config.normalize_obs:  # VecNormalize.reset: the first observations update the statistics too
            norm = vecnorm.update_obs(norm, obs)
            obs = vecnorm.normalize_obs(norm, obs)
        return RunnerState(
            learner=init_learner(config, init_key, member.clip_range),
            env_state=env_state,
            last_obs=obs,
            episode_starts=jnp.ones(config.n_envs, bool),
            norm=norm,
            episode_return=jnp.zeros(config.n_envs, jnp.float32),
            episode_length=jnp.zeros(config.n_envs, jnp.int32),
            num_timesteps=jnp.int32(0),
            key=key,
        )

    def evaluations(
        params: Any, step_norms: vecnorm.Normalizer | None, eval_key: jax.Array, plan: UpdatePlan
    ) -> tuple[jax.Array, jax.Array]:
        """The evaluations that fall in this rollout: EvalCallback evaluates in the middle of
        collect_rollouts with the policy of the rollout (``params``) and the VecNormalize statistics of
        that step, here taken from ``step_norms``; a slot without one costs nothing (``lax.cond``)."""
        none = (jnp.zeros(eval_episodes, jnp.float32), jnp.zeros(eval_episodes, jnp.int32))
        if plan.eval_on.shape[0] == 0:  # evaluation off: no slots, nothing compiled
            return jax.tree.map(lambda x: x[None][:0], none)

        def slot(_: None, x: tuple[jax.Array, jax.Array, jax.Array]) -> tuple[None, tuple[jax.Array, jax.Array]]:
            on, step, call = x

            def run() -> tuple[jax.Array, jax.Array]:
                norm = None if step_norms is None else jax.tree.map(lambda s: s[step], step_norms)
                return evaluate(params, norm, jax.random.fold_in(eval_key, call))

            return None, jax.lax.cond(on, run, lambda: none)

        _, results = jax.lax.scan(slot, None, (plan.eval_on, plan.eval_step, plan.eval_call))
        return results

    def update(runner: RunnerState, member: Member, eval_key: jax.Array, plan: UpdatePlan) -> tuple:
        key, noise_key, rollout_key, learn_key = jax.random.split(runner.key, 4)
        params = runner.learner.params  # the policy of this rollout, which its evaluations see
        runner, buffer, episodes, step_norms = rollout(runner, noise_key, rollout_key)
        # the schedules see num_timesteps after the rollout (on_policy_algorithm.learn)
        learner, info = learn(runner.learner, buffer, runner.num_timesteps, member, learn_key)
        eval_returns, eval_lengths = evaluations(params, step_norms, eval_key, plan)
        output = UpdateOutput(info, episodes, eval_returns, eval_lengths, params_finite(learner.params))
        return runner._replace(learner=learner, key=key), output

    def chunk(
        runner: RunnerState, member: Member, eval_key: jax.Array, plans: UpdatePlan
    ) -> tuple[RunnerState, UpdateOutput]:
        first = jax.tree.map(operator.itemgetter(0), plans)
        shapes = jax.eval_shape(update, runner, member, eval_key, first)[1]
        skipped = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

        def step(runner: RunnerState, plan: UpdatePlan) -> tuple[RunnerState, UpdateOutput]:
            # a padding slot leaves the state as it is and computes nothing (an unbatched predicate)
            return jax.lax.cond(plan.active, lambda: update(runner, member, eval_key, plan), lambda: (runner, skipped))

        return jax.lax.scan(step, runner, plans)

    return Program(init=init, chunk=chunk)
