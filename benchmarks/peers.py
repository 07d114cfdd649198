"""Peers of the jax engine on the same spec: sbx (SB3's JAX port) and rejax (pure-JAX PPO, one ``jit``).

``benchmarks/engine_speed.py --peers`` calls ``measure_peer`` here for CartPole-v1 and Acrobot-v1 (the
paper suite's specs); this file also runs alone:

    .venv/bin/python benchmarks/peers.py --setup                          # make the venvs (minutes, network)
    .venv/bin/python benchmarks/peers.py --envs CartPole-v1 --timesteps CartPole-v1=100000 --group-seeds 30
    .venv/bin/python benchmarks/peers.py --envs CartPole-v1 --timesteps CartPole-v1=2048 --group-seeds 2  # smoke

**Own venvs.** Neither peer shares the project's venv: rejax 0.1.3 needs gymnax < 1.0 (it calls
gymnax's ``step`` with 0.0.x's signature; the project runs gymnax 1.0.1, which itself imports ``six``
without declaring it), and sbx needs ``tfp-nightly`` and ``rich``, which the project does not carry
(and installing them there would change the environment that every run and test of the project uses).
Each gets ``benchmarks/.peers-venv/<peer>/`` (gitignored), made by ``ensure_venv`` with the pinned
requirements of ``PEERS`` (``torch`` comes as the CPU build pinned like the Makefile's; jax and jaxlib
are pinned to 0.10.1 as in the project: 0.10.2 miscompiles, jax-ml/jax#39103). Making a venv needs
PyPI and takes minutes, so it is never part of ``make test``. The measurement runs in that venv as a
subprocess (this file with ``--child``; it imports no clipdecay) that prints one JSON line. A peer
that cannot be installed or run is reported with the reason (the tail of pip's or the child's
error), as a row that says so, never silently left out.

**The spec.** Each peer gets the paper suite's fields of the task (``peer_spec``): n_envs, n_steps,
batch_size, n_epochs, learning rate, gamma, gae_lambda, clip range (constant 0.2, the constant
schedule), ent_coef, vf_coef, max_grad_norm, pi/vf MLP sizes, tanh, VecNormalize's obs/reward
normalization (Acrobot), total steps; evaluation off. How each peer takes them, and what it cannot match:

* **sbx 0.28** (``sbx.PPO``, SB3's API: SB3's ``VecEnv`` stack stepped on the host, one jitted
  gradient step per minibatch called from SB3's Python loops): every field by its SB3 name; ``policy_kwargs=dict(net_arch=dict(pi=...,
  vf=...), activation_fn=flax.linen.tanh, ortho_init=True)``; CartPole's linear learning rate as SB3's
  schedule ``lambda p: p * 1e-3``; Acrobot's normalization as SB3's ``VecNormalize(norm_obs, norm_reward,
  gamma)``; the paper's terminal time-limit cut (``bootstrap_timeouts: false``) by dropping
  ``TimeLimit.truncated`` as ``clipdecay.envs.TimeoutsAsTerminal`` does. Not matched: sbx's
  ``ortho_init`` initialises only the action head orthogonally (ours: every layer, SB3's gains); sbx
  keeps actor and critic in two train states, each with its own Adam and its own global-norm clip
  at max_grad_norm (ours: one Adam and one clip over both networks, the loss weighted by vf_coef). Its
  rate counts from the start of ``learn`` minus JAX's compile events (as engine_speed does for ours).
* **rejax 0.1.3** (``rejax.PPO.create``; the whole run is one ``jit``, gymnax's env): ``num_envs`` =
  n_envs, ``num_steps`` = n_steps, ``num_minibatches`` = n_steps * n_envs / batch_size, ``num_epochs`` =
  n_epochs, ``learning_rate``, ``gamma``, ``gae_lambda``, ``clip_eps`` = clip range, ``vf_coef``,
  ``ent_coef`` (rejax's default is 0.01; set to the spec's 0.0), ``max_grad_norm``,
  ``normalize_observations`` / ``normalize_rewards`` with ``reward_normalization_discount`` = gamma,
  ``agent_kwargs = {activation: tanh, hidden_layer_sizes: pi's sizes}``, ``total_timesteps``;
  ``eval_freq`` = total_timesteps with ``skip_initial_evaluation`` and the evaluation callback
  replaced by a no-op (so: no evaluation; ``ceil(T / rollout)`` updates, as SB3's ``learn``). Not
  matched: **the learning-rate schedule** (rejax's is a constant: CartPole runs at a constant 1e-3
  where the spec decays it linearly); **gradient clipping** (rejax's ``optax.clip`` clips each
  element to +-max_grad_norm, not the global norm); **two optimizers** (actor and critic have their own
  Adam and take two gradient steps per minibatch; ours is one over both networks, the loss weighted
  by vf_coef); **value clipping** with clip_eps (SB3: none); **one MLP size** for both networks
  (``hidden_layer_sizes``; the paper's pi and vf are both 64x64, so no difference here); **init**
  (lecun-normal, no orthogonal gains); **time limits** (gymnax's done ends an episode at its limit
  without bootstrap, which is the paper's treatment); **observation / reward normalization** without
  SB3's clip at +-10. The group is ``jit(vmap(train))`` over 30 seeds of the constant clip (rejax has
  no clip schedule), whose cost per member is the same. Its rate is steps / seconds of the compiled
  call (compiled ahead of time, so compile is not in it).

What none of the peers does and the jax engine does: write run files (monitor, updates,
result, model.zip) and evaluate. Their rows are of training alone.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import roofline  # benchmarks/roofline.py: pin_cores (its imports are the standard library's, so a peer's venv loads it)

HERE = Path(__file__).resolve().parent
VENVS = HERE / ".peers-venv"
PEER_ENVS = ("CartPole-v1", "Acrobot-v1")
# jax/jaxlib 0.10.1 as the project (0.10.2 miscompiles, jax-ml/jax#39103); torch's CPU build as the
# Makefile pins it (sbx needs SB3, which needs torch).
JAX_PINS = ["jax==0.10.1", "jaxlib==0.10.1"]
PEERS: dict[str, dict[str, Any]] = {
    "sbx": {
        "first": ["torch==2.13.0"],
        "requirements": [
            *JAX_PINS,
            "sbx-rl==0.28.0",
            "stable-baselines3==2.9.2",
            "gymnasium==1.3.0",
            "flax==0.12.8",
            "optax==0.2.9",
            "tfp-nightly==0.26.0.dev20261128",  # sbx's distributions; resolved 2026-12-14
        ],
        "distribution": "sbx-rl",
    },
    "rejax": {
        "first": [],
        "requirements": [
            *JAX_PINS,
            "rejax==0.1.3",
            "gymnax==0.0.9",  # < 1.0 for rejax 0.1.3; 0.0.9 is the last 0.0.x
            "flax==0.12.8",
            "optax==0.2.9",
            "distrax==0.1.9",
            "chex==0.1.92",
            "tfp-nightly==0.26.0.dev20261128",  # distrax's distributions; resolved 2026-12-14
        ],
        "distribution": "rejax",
    },
}
CHILD_TIMEOUT = 3600  # seconds for one peer measurement


class PeerUnavailable(RuntimeError):
    """The peer could not be installed or run here; the message says why."""


# --- the parent side (the project's venv) -------------------------------------------------------


def peer_spec(spec: Any) -> dict[str, Any]:
    """The fields a peer takes, from a clipdecay ``RunSpec`` (JSON-able)."""
    learning_rate = spec.learning_rate
    clip = spec.clip_range
    return {
        "env_id": spec.env_id,
        "n_envs": spec.n_envs,
        "n_steps": spec.n_steps,
        "batch_size": spec.batch_size,
        "n_epochs": spec.n_epochs,
        "learning_rate": float(getattr(learning_rate, "initial", learning_rate)),
        "learning_rate_schedule": getattr(learning_rate, "type_name", "constant"),
        "gamma": spec.gamma,
        "gae_lambda": spec.gae_lambda,
        "clip_range": float(getattr(clip, "initial", clip)),
        "clip_schedule": getattr(clip, "type_name", "constant"),
        "ent_coef": spec.ent_coef,
        "vf_coef": spec.vf_coef,
        "max_grad_norm": spec.max_grad_norm,
        "net_arch_pi": list(spec.net_arch_pi),
        "net_arch_vf": list(spec.net_arch_vf),
        "activation": spec.activation,
        "ortho_init": spec.ortho_init,
        "normalize_obs": spec.normalize_obs,
        "normalize_reward": spec.normalize_reward,
        "bootstrap_timeouts": spec.bootstrap_timeouts,
        "total_timesteps": spec.total_timesteps,
        "seed": spec.seed,
    }


def venv_python(peer: str) -> Path:
    return VENVS / peer / "bin" / "python"


def ensure_venv(peer: str, log: Any = sys.stderr) -> Path:
    """The python of ``peer``'s venv, made and installed first if missing or made with other pins."""
    pins = PEERS[peer]
    stamp_text = json.dumps(pins, sort_keys=True)
    stamp = VENVS / peer / ".pins"
    python = venv_python(peer)
    if python.exists() and stamp.exists() and stamp.read_text() == stamp_text:
        return python
    print(f"peers: making {VENVS / peer} ({', '.join(pins['first'] + pins['requirements'])})", file=log, flush=True)
    # an existing venv with other pins is installed over (pip leaves what already satisfies them)
    steps = [] if python.exists() else [[sys.executable, "-m", "venv", str(VENVS / peer)]]
    pip = [str(python), "-m", "pip", "install", "--quiet"]
    if pins["first"]:
        steps.append([*pip, *pins["first"]])
    steps.append([*pip, *pins["requirements"]])
    for command in steps:
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-12:]
            raise PeerUnavailable(f"{peer}: `{' '.join(command[-3:])}` failed: " + " | ".join(tail))
    stamp.write_text(stamp_text)
    return python


def measure_peer(
    peer: str, spec: Any, members: int = 1, cores: int | None = None, log: Any = sys.stderr
) -> dict[str, Any]:
    """One measurement of ``peer`` on ``spec`` (``members`` > 1: a vmapped group of that many seeds,
    rejax only), in the peer's venv. Returns the child's JSON (``steps``, ``seconds``, ``compile``,
    ``rate``, ``version``); ``PeerUnavailable`` with the reason when it cannot."""
    python = ensure_venv(peer, log)
    command = [str(python), str(Path(__file__).resolve()), "--child", peer, "--members", str(members)]
    if cores is not None:
        command += ["--cores", str(cores)]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    env.setdefault("OMP_NUM_THREADS", "1")
    try:
        done = subprocess.run(
            command,
            input=json.dumps(peer_spec(spec)),
            capture_output=True,
            text=True,
            timeout=CHILD_TIMEOUT,
            env=env,
        )
    except subprocess.TimeoutExpired:
        raise PeerUnavailable(f"{peer}: no result within {CHILD_TIMEOUT} s") from None
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        tail = done.stderr.strip().splitlines()[-8:]
        raise PeerUnavailable(f"{peer}: the measurement failed (exit {done.returncode}): " + " | ".join(tail))
    return json.loads(lines[-1])


def pins_digest() -> str:
    return hashlib.sha256(json.dumps(PEERS, sort_keys=True).encode()).hexdigest()[:12]


# --- the child side (the peer's venv; no clipdecay here) ----------------------------------------


def _child_sbx(spec: dict[str, Any], members: int) -> dict[str, Any]:
    import importlib.metadata

    import flax.linen as nn
    import jax
    import numpy as np
    from sbx import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecEnvWrapper, VecNormalize

    if members != 1:
        raise SystemExit("sbx trains one run per process: no group")

    # a copy of clipdecay.engines.vec_env.TimeoutsAsTerminal (the paper's cut): this child runs in the
    # peer's own venv, which has no clipdecay to import it from
    class TimeoutsAsTerminal(VecEnvWrapper):
        def reset(self) -> Any:
            return self.venv.reset()

        def step_wait(self) -> Any:
            obs, rewards, dones, infos = self.venv.step_wait()
            for index in np.flatnonzero(dones):
                infos[index].pop("TimeLimit.truncated", None)
            return obs, rewards, dones, infos

    compile_seconds = [0.0]
    jax.monitoring.register_event_duration_secs_listener(
        lambda event, duration, **_: compile_seconds.__setitem__(0, compile_seconds[0] + duration)
        if event.startswith("/jax/core/compile/")
        else None
    )
    venv = make_vec_env(spec["env_id"], n_envs=spec["n_envs"], seed=spec["seed"])
    if spec["normalize_obs"] or spec["normalize_reward"]:
        venv = VecNormalize(
            venv, norm_obs=spec["normalize_obs"], norm_reward=spec["normalize_reward"], gamma=spec["gamma"]
        )
    if not spec["bootstrap_timeouts"]:
        venv = TimeoutsAsTerminal(venv)
    lr = spec["learning_rate"]
    schedule = (lambda p: p * lr) if spec["learning_rate_schedule"] == "linear" else lr
    model = PPO(
        "MlpPolicy",
        venv,
        learning_rate=schedule,
        n_steps=spec["n_steps"],
        batch_size=spec["batch_size"],
        n_epochs=spec["n_epochs"],
        gamma=spec["gamma"],
        gae_lambda=spec["gae_lambda"],
        clip_range=spec["clip_range"],
        ent_coef=spec["ent_coef"],
        vf_coef=spec["vf_coef"],
        max_grad_norm=spec["max_grad_norm"],
        policy_kwargs={
            "net_arch": {"pi": spec["net_arch_pi"], "vf": spec["net_arch_vf"]},
            "activation_fn": {"tanh": nn.tanh, "relu": nn.relu}[spec["activation"]],
            "ortho_init": spec["ortho_init"],
        },
        seed=spec["seed"],
        verbose=0,
    )
    compile_seconds[0] = 0.0  # only what learn compiles is taken off its seconds
    started = time.perf_counter()
    model.learn(spec["total_timesteps"])
    seconds = time.perf_counter() - started
    steps = int(model.num_timesteps)
    return {
        "peer": "sbx",
        "version": importlib.metadata.version("sbx-rl"),
        "versions": {p: importlib.metadata.version(p) for p in ("jax", "jaxlib", "stable-baselines3", "flax", "optax")},
        "members": 1,
        "steps": steps,
        "seconds": seconds,
        "compile": compile_seconds[0],
        "rate": steps / (seconds - compile_seconds[0]),
    }


def _child_rejax(spec: dict[str, Any], members: int) -> dict[str, Any]:
    import importlib.metadata

    import jax
    import jax.numpy as jnp
    from rejax import PPO

    rollout = spec["n_envs"] * spec["n_steps"]
    if rollout % spec["batch_size"]:
        raise SystemExit(f"batch_size {spec['batch_size']} does not divide the rollout {rollout}")
    if spec["net_arch_pi"] != spec["net_arch_vf"]:
        raise SystemExit("rejax has one hidden_layer_sizes for both networks; the spec's pi and vf differ")
    algo = PPO.create(
        env=spec["env_id"],
        num_envs=spec["n_envs"],
        num_steps=spec["n_steps"],
        num_minibatches=rollout // spec["batch_size"],
        num_epochs=spec["n_epochs"],
        learning_rate=spec["learning_rate"],  # constant: rejax has no schedule
        gamma=spec["gamma"],
        gae_lambda=spec["gae_lambda"],
        clip_eps=spec["clip_range"],
        vf_coef=spec["vf_coef"],
        ent_coef=spec["ent_coef"],
        max_grad_norm=spec["max_grad_norm"],
        normalize_observations=spec["normalize_obs"],
        normalize_rewards=spec["normalize_reward"],
        reward_normalization_discount=spec["gamma"],
        agent_kwargs={"activation": spec["activation"], "hidden_layer_sizes": spec["net_arch_pi"]},
        total_timesteps=spec["total_timesteps"],
        eval_freq=spec["total_timesteps"],
        skip_initial_evaluation=True,
    )
    algo = algo.replace(eval_callback=lambda algo, ts, rng: jnp.float32(0))
    updates = math.ceil(spec["total_timesteps"] / rollout)
    if members == 1:
        train, keys = jax.jit(algo.train), jax.random.PRNGKey(spec["seed"])
    else:
        train = jax.jit(jax.vmap(algo.train))
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(spec["seed"], spec["seed"] + members))
    started = time.perf_counter()
    compiled = train.lower(keys).compile()
    compile_seconds = time.perf_counter() - started
    started = time.perf_counter()
    train_state, _ = compiled(keys)
    jax.block_until_ready(train_state)
    seconds = time.perf_counter() - started
    steps = members * updates * rollout
    global_step = int(jnp.ravel(jnp.asarray(train_state.global_step))[0])
    if global_step != updates * rollout:
        raise SystemExit(f"rejax stepped {global_step} env steps per member, expected {updates * rollout}")
    return {
        "peer": "rejax",
        "version": importlib.metadata.version("rejax"),
        "versions": {p: importlib.metadata.version(p) for p in ("jax", "jaxlib", "gymnax", "flax", "optax", "distrax")},
        "members": members,
        "steps": steps,
        "seconds": seconds,
        "compile": compile_seconds,
        "rate": steps / seconds,
    }


def child_main(peer: str, members: int, cores: int | None) -> None:
    roofline.pin_cores(cores)
    spec = json.loads(sys.stdin.read())
    result = {"sbx": _child_sbx, "rejax": _child_rejax}[peer](spec, members)
    result["cores"] = len(os.sched_getaffinity(0))
    print(json.dumps(result), flush=True)


# --- alone: a table of the peers ---------------------------------------------------------------


def rows_for(
    env_id: str,
    spec: Any,
    group_size: int,
    cores: int | None,
    log: Any = sys.stderr,
    skip: Sequence[str] = (),
) -> list[dict[str, Any]]:
    """The peers' measurements of one task: sbx and rejax single runs, rejax's group of
    ``group_size`` seeds (0: none), but none of the peers named in ``skip``. A peer that fails gives a
    row with its ``error``."""
    plan = [("sbx", 1), ("rejax", 1)] + ([("rejax", group_size)] if group_size > 1 else [])
    plan = [(peer, members) for peer, members in plan if peer not in skip]
    rows = []
    for peer, members in plan:
        try:
            result = measure_peer(peer, spec, members, cores, log)
        except PeerUnavailable as err:
            result = {"peer": peer, "members": members, "error": str(err)}
            print(f"peers: {err}", file=log, flush=True)
        result["env_id"] = env_id
        rows.append(result)
    return rows


def row_name(result: dict[str, Any]) -> str:
    name = f"{result['peer']} {result.get('version', '')}".strip()
    return name if result["members"] == 1 else f"{name}, vmapped group of {result['members']} seeds"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--child", choices=sorted(PEERS), help=argparse.SUPPRESS)
    parser.add_argument("--members", type=int, default=1, help=argparse.SUPPRESS)
    parser.add_argument("--setup", action="store_true", help="only make the peers' venvs")
    parser.add_argument("--envs", nargs="+", default=list(PEER_ENVS))
    parser.add_argument("--timesteps", nargs="+", default=[], metavar="ENV=STEPS", help="budget per task")
    parser.add_argument("--group-seeds", type=int, default=30, help="rejax's vmapped group (0: none)")
    parser.add_argument("--cores", type=int, default=None, help="pin each measurement to this many cores")
    args = parser.parse_args()
    if args.child:
        child_main(args.child, args.members, args.cores)
        return
    if args.setup:
        for peer in PEERS:
            try:
                print(f"{peer}: {ensure_venv(peer)}")
            except PeerUnavailable as err:
                print(f"{peer}: unavailable: {err}")
        return
    from clipdecay.spec import load_suite

    budgets = dict(pair.split("=") for pair in args.timesteps)
    suite = load_suite("paper")
    for env_id in args.envs:
        overrides = {"eval_freq": 0, **({"total_timesteps": int(budgets[env_id])} if env_id in budgets else {})}
        spec = suite.spec(env_id, "constant", 0, overrides)
        for result in rows_for(env_id, spec, args.group_seeds, args.cores):
            if "error" in result:
                print(f"{env_id} | {row_name(result)} | unavailable: {result['error']}")
            else:
                print(
                    f"{env_id} | {row_name(result)} | {result['steps']:,} steps | {result['seconds']:.1f} s"
                    f" (+ {result['compile']:.1f} s compile) | {result['rate']:,.0f} steps/s"
                )


if __name__ == "__main__":
    main()
