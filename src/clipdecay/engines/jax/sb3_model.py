"""A jax-trained policy as an SB3 model: ``model.zip`` (and ``vecnormalize.pkl``) for ``PPO.load``.

``ppo.ActorCritic`` is SB3's ``MlpPolicy`` with separate pi and vf networks, so its parameters map
one to one onto the torch policy that the sb3 engine's ``build_model`` makes for the same spec
(``stable_baselines3/common/policies.py`` ``ActorCriticPolicy``, ``common/torch_layers.py``
``MlpExtractor``). flax names its ``Dense`` modules in the order ``ActorCritic.__call__`` makes them;
a flax kernel is (in, out), a torch weight (out, in)::

    flax params["params"]                      torch policy.state_dict()
    Dense_0 .. Dense_{P-1}  (net_arch_pi)      mlp_extractor.policy_net.{0, 2, ...}.weight / .bias
    Dense_P                 (action head)      action_net.weight / .bias
    Dense_{P+1} .. Dense_{P+V} (net_arch_vf)   mlp_extractor.value_net.{0, 2, ...}.weight / .bias
    Dense_{P+V+1}           (value head)       value_net.weight / .bias
    log_std (action_dim,), gSDE (latent, action_dim)   log_std, the same shape

(``policy_net`` and ``value_net`` alternate Linear and activation modules, so the Linear layers are
the even indices.) ``load_state_dict`` is strict: a missing, extra or misshapen tensor is an error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecEnv, unwrap_vec_normalize

from clipdecay.engines.jax import normalize as vecnorm
from clipdecay.engines.jax.ppo import Config
from clipdecay.engines.sb3 import build_model, save_model
from clipdecay.engines.vec_env import make_vec_env
from clipdecay.spec import RunSpec


def policy_state_dict(config: Config, params: Any) -> dict[str, torch.Tensor]:
    """The ``state_dict`` of SB3's ``ActorCriticPolicy`` holding the flax ``params`` (table above)."""
    layers = params["params"]
    dense = iter(layers[f"Dense_{i}"] for i in range(len(config.net_arch_pi) + len(config.net_arch_vf) + 2))
    state: dict[str, torch.Tensor] = {}

    def linear(name: str, layer: Any) -> None:
        state[f"{name}.weight"] = torch.tensor(np.asarray(layer["kernel"]).T.copy())
        state[f"{name}.bias"] = torch.tensor(np.asarray(layer["bias"]).copy())

    for index in range(len(config.net_arch_pi)):
        linear(f"mlp_extractor.policy_net.{2 * index}", next(dense))
    linear("action_net", next(dense))
    for index in range(len(config.net_arch_vf)):
        linear(f"mlp_extractor.value_net.{2 * index}", next(dense))
    linear("value_net", next(dense))
    if not config.discrete:
        state["log_std"] = torch.tensor(np.asarray(layers["log_std"]).copy())
    return state


def save_policy(run_dir: Path, spec: RunSpec, env: VecEnv, config: Config, params: Any, num_timesteps: int) -> None:
    """Write ``params`` into ``run_dir`` as the sb3 engine writes its model: ``model.zip``, and
    ``vecnormalize.pkl`` (``env``'s VecNormalize statistics) when the spec normalizes.

    :param env: a vector env of ``spec`` from ``clipdecay.engines.vec_env.make_vec_env`` (its spaces shape the SB3
        policy; ``save_compiled_policy`` makes one).
    :param num_timesteps: env steps trained, stored as the model's ``num_timesteps``.
    """
    model = build_model(spec, env)
    model.policy.load_state_dict(policy_state_dict(config, params))
    model.num_timesteps = num_timesteps
    save_model(model, run_dir)


def save_compiled_policy(
    run_dir: Path, spec: RunSpec, config: Config, params: Any, normalizer: vecnorm.Normalizer, num_timesteps: int
) -> None:
    """``save_policy`` for the jax engine, whose envs are not SB3's (JAX envs, or the host path's
    ``HostEnvs``): the SB3 model is built on SB3's vector env of ``spec``, whose VecNormalize (when the
    spec normalizes) gets ``normalizer``'s statistics as float64, as VecNormalize keeps them
    (``returns``, each env's running return, is not saved by VecNormalize)."""
    env = make_vec_env(spec)
    try:
        vec_normalize = unwrap_vec_normalize(env)
        if vec_normalize is not None:
            pairs = ((normalizer.obs_rms, vec_normalize.obs_rms), (normalizer.return_rms, vec_normalize.ret_rms))
            for ours, theirs in pairs:
                theirs.mean = np.asarray(ours.mean, np.float64)
                theirs.var = np.asarray(ours.var, np.float64)
                theirs.count = float(ours.count)
        save_policy(run_dir, spec, env, config, params, num_timesteps)
    finally:
        env.close()
