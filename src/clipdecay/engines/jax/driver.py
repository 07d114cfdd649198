"""The jax engine's driver: checks a spec or a group, then trains it, compiled or host-stepped.

* JAX environments (``envs.JAX_ENV_IDS``: CartPole-v1, Acrobot-v1, Pendulum-v1, Pendulum-v0): rollout,
  GAE and the whole update are one jitted call per update; a group of runs that differ only in seed
  and clip schedule is one ``jit(vmap(update))`` over its members.
* Any other Gymnasium id (PyBullet, MuJoCo): ``host.py`` steps the SB3 vector env on the host with a
  jitted policy step and the same jitted update; a group runs its members one after another, so
  ``can_batch`` is false for them and the runner gives each such spec a job of its own.

A thin Python loop calls the jitted update and writes each update's rows and episodes as they come
(docs/jax_engine.md: why not io_callback). ``train`` is ``train_group`` of one spec. At the end each run's
policy is written as SB3's ``model.zip`` (``sb3_model.py``).
"""

from __future__ import annotations

import functools
import operator
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from clipdecay import rundir
from clipdecay.engines import GROUP_VARYING_FIELDS, eval_every
from clipdecay.engines.jax import ppo
from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
from clipdecay.engines.jax.envs import is_jax_env, make_jax_env
from clipdecay.engines.jax.files import RunFiles
from clipdecay.engines.jax.host import train_host
from clipdecay.engines.jax.sb3_model import save_compiled_policy
from clipdecay.registry import check_env_id, check_spaces, env_spaces
from clipdecay.schedules import SCHEDULE_TYPES, is_builtin
from clipdecay.spec import RunSpec

ProgressFn = Callable[[dict[str, Any]], None]
"""Called after every update: ``train`` with the updates.csv row plus ``total_timesteps`` and ``last100``;
``train_group`` with ``update, timestep, total_timesteps, members, fps`` (per member)."""

_VERSIONED = ("clipdecay", "jax", "jaxlib", "gymnax", "optax", "flax", "gymnasium", "pybullet", "numpy")


def library_versions() -> dict[str, str]:
    """Versions of python and of the libraries that shape a run, for ``spec.json``."""
    return rundir.library_versions(_VERSIONED)


# --- checking a spec before any work ------------------------------------------------------------


def check_spec(spec: RunSpec) -> None:
    """Raise ``ValueError`` naming the field when the jax engine cannot run ``spec`` as it says."""
    if spec.engine != "jax":
        raise ValueError(f"engine: the jax engine trains specs with engine 'jax', got {spec.engine!r}")
    if not is_jax_env(spec.env_id):
        try:
            check_env_id(spec.env_id)
        except ValueError as err:
            raise ValueError(f"env_id: neither a JAX environment nor a Gymnasium id: {err}") from None
    try:
        ppo.check_minibatches(spec.n_steps, spec.n_envs, spec.batch_size)
    except ValueError as err:
        raise ValueError(f"batch_size: {err}") from None
    for field, schedule in (("clip_range", spec.clip_schedule()), ("learning_rate", spec.learning_rate_schedule())):
        if not isinstance(schedule, float) and not is_builtin(schedule):
            raise ValueError(
                f"{field}.type: {getattr(spec, field)['type']} is a user's class, which only the sb3 engine runs: "
                "the jax engine compiles a schedule as data, so it takes one of the built-in types "
                f"{sorted(SCHEDULE_TYPES)} (clipdecay list shows their parameters)"
            )
        initial = getattr(schedule, "initial", schedule)
        with np.errstate(over="ignore", under="ignore"):
            as_float32 = np.float32(initial)
        if not np.isfinite(as_float32) or as_float32 == 0:
            raise ValueError(f"{field}: {initial!r} is outside float32's range, which the jax engine computes in")
    if spec.time_feature and is_jax_env(spec.env_id):
        raise ValueError(
            f"time_feature: {spec.env_id} runs as a JAX environment, which has no TimeFeatureWrapper; "
            "use the sb3 engine for it"
        )
    check_spaces(spec.env_id, spec.use_sde)
    if not is_jax_env(spec.env_id):  # host-stepped: the networks take a flat vector and give these actions
        observation_space, action_space = env_spaces(spec.env_id)
        if not (isinstance(observation_space, gym.spaces.Box) and len(observation_space.shape) == 1):
            raise ValueError(
                f"env_id: the jax engine needs a flat Box observation space, {spec.env_id} has {observation_space}"
            )
        flat_box = isinstance(action_space, gym.spaces.Box) and len(action_space.shape) == 1
        if not (flat_box or isinstance(action_space, gym.spaces.Discrete)):
            raise ValueError(
                f"env_id: the jax engine needs a Discrete or flat Box action space, {spec.env_id} has {action_space}"
            )


def check_group(specs: Sequence[RunSpec]) -> None:
    """Raise ``ValueError`` naming the field when ``specs`` differ in more than seed, schedule, clip_range."""
    if not specs:
        raise ValueError("train_group needs at least one spec")
    first = specs[0].to_json()
    for spec in specs[1:]:
        other = spec.to_json()
        differing = sorted(k for k in first if k not in GROUP_VARYING_FIELDS and first[k] != other[k])
        if differing:
            raise ValueError(
                f"{differing[0]}: the specs of a group may differ only in {', '.join(GROUP_VARYING_FIELDS)}; "
                f"{spec.schedule} seed {spec.seed} differs in {', '.join(differing)}"
            )
    for spec in specs:
        check_spec(spec)


def can_batch(spec: RunSpec) -> bool:
    """Whether ``train_group`` trains ``spec`` in one program with the group's other members: a JAX env.

    A host-stepped spec (any other Gymnasium id) is trained by ``_train`` one member after another,
    so a group gains nothing from it; ``engines.group_key`` reads this to give it a job of its own.
    """
    return is_jax_env(spec.env_id)


# --- the public entry points --------------------------------------------------------------------


def train(
    spec: RunSpec, run_dir: Path, progress: ProgressFn | None = None, tensorboard_log: str | Path | None = None
) -> None:
    """Train ``spec`` and write the run directory ``run_dir`` (created if missing).

    ``result.json`` is written last, atomically: ``status: done`` with the headline metrics, or
    ``status: failed`` with the error and traceback, after which the exception is raised again. An
    interrupt (Ctrl-C) writes no ``result.json``.

    :param spec: the run (``engine: jax``).
    :param run_dir: the run directory (normally ``spec.run_dir(out)``, prepared by ``rundir.prepare``).
    :param progress: called after every update with the updates.csv row plus ``total_timesteps`` and
        ``last100`` (the mean of the last 100 episodes, or None), e.g. to draw a progress bar.
    :param tensorboard_log: also write SB3's TensorBoard scalars (SB3's names and steps) under this
        directory, in ``<tensorboard_log>/<engines.tensorboard_name(spec)>_<n>/`` (``files.py``).
    """
    _train(
        [spec],
        [Path(run_dir)],
        None
        if progress is None
        else lambda rows, files, _: progress(
            {**rows[0], "total_timesteps": spec.total_timesteps, "last100": files[0].last100}
        ),
        tensorboard_log,
    )


def train_group(specs: Sequence[RunSpec], run_dirs: Sequence[Path], progress: ProgressFn | None = None) -> None:
    """Train runs that differ only in seed, schedule and clip_range as one compiled program.

    Each member gets its complete run directory (its own spec.json and result.json). A member whose
    parameters or returns stop being finite is failed; the others go on and are done. An exception that
    stops the whole group writes failed results for the members without one and is raised again.
    Host-stepped envs (not JAX, ``can_batch`` false) run their members one after another: the runner
    never forms such a group (each spec is its own job), but a Python caller may pass one.

    :param specs: the members (``ValueError`` naming the field when they differ in anything else).
    :param run_dirs: one run directory per member, in the same order.
    :param progress: called after every update with ``update``, ``timestep`` and ``total_timesteps``
        (env steps per member), ``members`` (their number) and ``fps`` (env steps per second per member).
    """
    if len(specs) != len(run_dirs):
        raise ValueError(f"run_dirs: {len(run_dirs)} directories for {len(specs)} specs")

    def group_progress(rows: list[dict[str, Any]], files: list[RunFiles], members: int) -> None:
        row = rows[0]
        progress(
            {
                "update": row["update"],
                "timestep": row["timestep"],
                "total_timesteps": specs[0].total_timesteps,
                "members": members,
                "fps": row["fps"],
            }
        )

    _train(list(specs), [Path(d) for d in run_dirs], None if progress is None else group_progress)


def _train(
    specs: list[RunSpec],
    run_dirs: list[Path],
    on_update: Callable[..., None] | None,
    tensorboard_log: str | Path | None = None,
) -> None:
    check_group(specs)
    versions = library_versions()
    host = not is_jax_env(specs[0].env_id)
    files = [
        RunFiles(spec, run_dir, versions, write_monitor=not host, tensorboard_log=tensorboard_log)
        for spec, run_dir in zip(specs, run_dirs, strict=True)
    ]
    try:
        if host:
            for member_files in files:  # one after another (docs/jax_engine.md)
                train_host(member_files, on_update)
        else:
            _train_compiled(specs, files, on_update)
    except Exception as err:  # a KeyboardInterrupt leaves the runs incomplete, to be redone
        for member_files in files:
            if not member_files.finished:
                member_files.failed(err)
        raise
    if all(member_files.error is not None for member_files in files):  # nothing trained: say so to the caller
        raise files[0].error


@functools.cache
def _compiled(config: ppo.Config, env_id: str, n_members: int) -> tuple[Any, Any]:
    """``jit(init)`` of one member and ``jit(vmap(update))`` of ``n_members``, compiled once per process
    for each config and member count (another seed, schedule or budget reuses them).

    ``init`` is deliberately not vmapped. Flax's orthogonal initializer calls ``jnp.linalg.qr``; under
    ``vmap`` that is a batched LAPACK ``geqrf``, which jaxlib 0.10.x splits into chunks on XLA's
    intra-op thread pool while the calling pool thread blocks on a ``BlockingCounter``
    (``jaxlib/cpu/lapack_kernels.cc``, ``ParallelBatchMap``). When two of the program's independent QRs
    run at once on a 2-thread pool, both threads wait for chunks that no thread is left to run: the
    process deadlocks with every thread idle (backtraces in docs/jax_engine.md). One member's QR is a
    batch of one, which jaxlib runs inline, so initialising members one by one never schedules on
    the pool. Upstream turned the parallel batching off for open-source builds after 0.11.0.
    """
    program = ppo.make_train(config, make_jax_env(env_id))
    schedule = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), ppo.schedule_params(1.0))
    member = ppo.Member(jax.ShapeDtypeStruct((2,), jnp.uint32), jax.ShapeDtypeStruct((), jnp.int32), schedule, schedule)
    init = jax.jit(program.init).lower(member).compile()
    batched = functools.partial(jax.tree.map, lambda x: jax.ShapeDtypeStruct((n_members, *x.shape), x.dtype))
    members = batched(member)
    runners = batched(jax.eval_shape(program.init, member))
    update = jax.jit(jax.vmap(program.update)).lower(runners, members).compile()
    return init, update


@functools.cache
def _evaluator(config: ppo.Config, env_id: str, episodes: int) -> Any:
    """``jit(vmap(evaluate))`` of ``episodes`` episodes (compiled at its first call, then kept)."""
    return jax.jit(jax.vmap(ppo.make_evaluate(config, make_jax_env(env_id), episodes)))


def _train_compiled(specs: list[RunSpec], files: list[RunFiles], on_update: Callable[..., None] | None) -> None:
    """All members as one ``jit(vmap(update))``, driven update by update from here."""
    spec = specs[0]
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    stack = functools.partial(jax.tree.map, lambda *xs: jnp.stack(xs))
    one_by_one = [member_of(s) for s in specs]
    members = stack(*one_by_one)
    eval_keys = jnp.stack([eval_key(s) for s in specs])
    # compiled before the clock starts (fps counts training, as SB3's does)
    init, update = _compiled(config, spec.env_id, len(specs))
    evaluate = _evaluator(config, spec.env_id, spec.eval_episodes)
    runner = stack(*[init(member) for member in one_by_one])  # one by one: see _compiled
    evaluate_every = eval_every(spec)

    alive = [True] * len(specs)
    started = time.time()
    for index in range(config.n_updates(spec.total_timesteps)):
        params = runner.learner.params  # the policy of this update's rollout, for its evaluations
        runner, out = update(runner, members)
        out = jax.device_get(out)
        start_step = index * config.rollout_size
        timestep = start_step + config.rollout_size
        fps = int(timestep / max(time.time() - started, 1e-9))
        rows = []
        for m, member_files in enumerate(files):
            if not alive[m]:
                continue
            done = out.episodes.done[m]
            for step, env_index in zip(*np.nonzero(done), strict=True):  # in order of step, then env
                member_files.episode(
                    out.episodes.returns[m, step, env_index],
                    out.episodes.lengths[m, step, env_index],
                    start_step + (int(step) + 1) * config.n_envs,
                    int(env_index),
                )
            rows.append(member_files.update(index + 1, timestep, jax.tree.map(operator.itemgetter(m), out.info), fps))
            if not out.finite[m]:
                alive[m] = False
                member_files.failed(FloatingPointError(f"parameters are not finite after update {index + 1}"))
        if evaluate_every:
            calls = index * config.n_steps + np.arange(1, config.n_steps + 1)
            for step in np.flatnonzero(calls % evaluate_every == 0):
                at_step = operator.itemgetter((slice(None), step))  # members x steps -> members
                norm = None if out.normalizers is None else jax.tree.map(at_step, out.normalizers)
                keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(eval_keys, int(calls[step]))
                returns, lengths = jax.device_get(evaluate(params, norm, keys))
                for m, member_files in enumerate(files):
                    if alive[m]:
                        member_files.evaluation(int(calls[step]) * config.n_envs, returns[m], lengths[m])
        if on_update is not None and rows:
            on_update(rows, [f for f, a in zip(files, alive, strict=True) if a], sum(alive))
        if not any(alive):
            break
    for m, member_files in enumerate(files):
        if alive[m]:
            final = jax.tree.map(operator.itemgetter(m), (runner.learner.params, runner.norm))
            params, normalizer = jax.device_get(final)
            member_files.done(
                functools.partial(
                    save_compiled_policy,
                    spec=specs[m],
                    config=config,
                    params=params,
                    normalizer=normalizer,
                    num_timesteps=member_files.total_timesteps,
                )
            )
