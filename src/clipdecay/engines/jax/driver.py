"""The jax engine's driver: checks a spec or a group, then trains it, compiled or host-stepped.

* JAX environments (``envs.JAX_ENV_IDS``: CartPole-v1, Acrobot-v1, Pendulum-v1, Pendulum-v0): K whole
  updates (rollout, evaluations, GAE, every epoch) are one compiled call, ``ppo.Program.chunk``; a
  group of runs that differ only in seed and clip schedule is one ``jit(vmap(chunk))`` over its
  members. K (``default_updates_per_call``) keeps one call near a second or two.
* Any other Gymnasium id (PyBullet, MuJoCo): ``host.py`` steps each member's SB3 vector env on the
  host, with one vmapped policy step per env step and one vmapped update for the whole group.

A thin Python loop calls the compiled chunk, copies its stacked outputs to the host once per call and
writes each update's rows, episodes and evaluations in order (docs/jax_engine.md: why not one jitted
run with io_callback). ``train`` is ``train_group`` of one spec. At the end each run's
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
from clipdecay.engines import compile_cache
from clipdecay.engines.base import GROUP_VARYING_FIELDS, eval_every
from clipdecay.engines.jax import ppo, schedules
from clipdecay.engines.jax.adapters import config_from_spec, eval_key, member_of
from clipdecay.engines.jax.envs import is_jax_env, make_jax_env
from clipdecay.engines.jax.files import RunFiles
from clipdecay.engines.jax.host import train_host
from clipdecay.engines.jax.sb3_model import save_compiled_policy
from clipdecay.registry import check_env_id, check_spaces, env_spaces
from clipdecay.schedules import SCHEDULE_TYPES, is_builtin
from clipdecay.spec import RunSpec

ProgressFn = Callable[[dict[str, Any]], None]
"""Called after every update (on the compiled path: after each call, once per update of it, in order):
``train`` with the updates.csv row plus ``total_timesteps`` and ``last100``; ``train_group`` with
``update, timestep, total_timesteps, members, fps`` (per member)."""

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
    for field, schedule in (("clip_range", spec.clip_range), ("learning_rate", spec.learning_rate)):
        if not isinstance(schedule, float) and not is_builtin(schedule):
            raise ValueError(
                f"{field}.type: {schedule.type_name} is a user's class, which only the sb3 engine runs: "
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


# --- the public entry points --------------------------------------------------------------------


def train(
    spec: RunSpec,
    run_dir: Path,
    progress: ProgressFn | None = None,
    tensorboard_log: str | Path | None = None,
    *,
    updates_per_call: int | None = None,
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
    :param updates_per_call: K, the updates of one compiled call (JAX environments); None:
        ``default_updates_per_call``. It changes how often the files grow, not what is in them.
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
        updates_per_call,
    )


def train_group(
    specs: Sequence[RunSpec],
    run_dirs: Sequence[Path],
    progress: ProgressFn | None = None,
    *,
    updates_per_call: int | None = None,
) -> None:
    """Train runs that differ only in seed, schedule and clip_range as one compiled program.

    Each member gets its complete run directory (its own spec.json and result.json). A member whose
    parameters or returns stop being finite is failed; the others go on and are done. An exception that
    stops the whole group writes failed results for the members without one and is raised again.
    Host-stepped envs (not JAX) step each member's env in turn and compute every member's policy
    step and update in one vmapped call (``host.py``).

    :param specs: the members (``ValueError`` naming the field when they differ in anything else).
    :param run_dirs: one run directory per member, in the same order.
    :param progress: called after every update with ``update``, ``timestep`` and ``total_timesteps``
        (env steps per member), ``members`` (their number) and ``fps`` (env steps per second per member).
    :param updates_per_call: K, as for ``train``.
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

    _train(
        list(specs),
        [Path(d) for d in run_dirs],
        None if progress is None else group_progress,
        updates_per_call=updates_per_call,
    )


def _train(
    specs: list[RunSpec],
    run_dirs: list[Path],
    on_update: Callable[..., None] | None,
    tensorboard_log: str | Path | None = None,
    updates_per_call: int | None = None,
) -> None:
    check_group(specs)
    if updates_per_call is not None and updates_per_call < 1:
        raise ValueError(f"updates_per_call: {updates_per_call} is not a positive number of updates")
    compile_cache.configure()  # before the process's first compile
    versions = library_versions()
    host = not is_jax_env(specs[0].env_id)
    files = [
        RunFiles(spec, run_dir, versions, tensorboard_log=tensorboard_log)
        for spec, run_dir in zip(specs, run_dirs, strict=True)
    ]
    try:
        if host:
            train_host(files, on_update)
        else:
            _train_compiled(specs, files, on_update, updates_per_call)
    except Exception as err:  # a KeyboardInterrupt leaves the runs incomplete, to be redone
        for member_files in files:
            if not member_files.finished:
                member_files.failed(err)
        raise
    if all(member_files.error is not None for member_files in files):  # nothing trained: say so to the caller
        raise files[0].error


CALL_FLOP = 5e10
"""The gradient-step work of one compiled call. The rule: a call lasts long enough that its dispatch
costs nothing and short enough (a second or two) for the progress bar, Ctrl-C between calls and the
runner to see a run move; the rollout and the evaluations come on top of its gradient steps.
``benchmarks/roofline.py`` times an update's gradient steps and rollout apart on the real shapes
(its results in ``benchmarks/measured/``), from which the rate behind this figure is read."""


def default_updates_per_call(config: ppo.Config, n_members: int, n_updates: int) -> int:
    """K, the PPO updates of one compiled call: about ``CALL_FLOP`` of gradient steps, at least 1 and
    at most the run's ``n_updates``.

    An update's work is estimated from the config alone: ``members x rollout_size x n_epochs`` samples
    through forward and backward of both MLPs (about 6 FLOP per multiply-accumulate of their layers).
    So K is known before compiling (it is the length of the program's ``lax.scan``) and a call stays
    short enough for the progress bar, Ctrl-C between calls and the runner to see the run move.
    """
    macs = 0
    for widths in ((*config.net_arch_pi, config.action_dim), (*config.net_arch_vf, 1)):
        sizes = (config.observation_size, *widths)
        macs += sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
    per_update = 6 * macs * n_members * config.rollout_size * config.n_epochs
    return max(1, min(n_updates, round(CALL_FLOP / per_update)))


def eval_slots(config: ppo.Config, evaluate_every: int) -> int:
    """The most evaluations one rollout can hold: ``n_steps`` consecutive vector steps contain at most
    ``ceil(n_steps / evaluate_every)`` multiples of ``evaluate_every`` (0 when evaluation is off)."""
    return -(-config.n_steps // evaluate_every) if evaluate_every else 0


@functools.cache
def _compiled(
    config: ppo.Config, env_id: str, n_members: int, k: int, slots: int, eval_episodes: int
) -> tuple[Any, Any]:
    """``jit(init)`` of one member and ``jit(vmap(chunk))`` of ``n_members`` over ``k`` updates with
    ``slots`` evaluation slots of ``eval_episodes`` episodes each, compiled once per process for each
    of these (another seed, schedule or budget reuses them, unless the budget changes K).

    ``init`` is deliberately not vmapped. Flax's orthogonal initializer calls ``jnp.linalg.qr``; under
    ``vmap`` that is a batched LAPACK ``geqrf``, which jaxlib 0.10.x splits into chunks on XLA's
    intra-op thread pool while the calling pool thread blocks on a ``BlockingCounter``
    (``jaxlib/cpu/lapack_kernels.cc``, ``ParallelBatchMap``). When two of the program's independent QRs
    run at once on a 2-thread pool, both threads wait for chunks that no thread is left to run: the
    process deadlocks with every thread idle (backtraces in docs/jax_engine.md). One member's QR is a
    batch of one, which jaxlib runs inline, so initialising members one by one never schedules on
    the pool. Upstream turned the parallel batching off for open-source builds after 0.11.0.

    The plans (``ppo.UpdatePlan``) are unbatched (``in_axes=None``): every member has the same schedule,
    and the program's conds on it stay branches (a batched predicate would make them selects).
    """
    program = ppo.make_train(config, make_jax_env(env_id), eval_episodes)
    schedule = schedules.shapes()
    key = jax.ShapeDtypeStruct((2,), jnp.uint32)
    member = ppo.Member(key, jax.ShapeDtypeStruct((), jnp.int32), schedule, schedule)
    init = jax.jit(program.init).lower(member).compile()
    batched = functools.partial(jax.tree.map, lambda x: jax.ShapeDtypeStruct((n_members, *x.shape), x.dtype))
    members = batched(member)
    runners = batched(jax.eval_shape(program.init, member))
    plans = ppo.UpdatePlan(
        active=jax.ShapeDtypeStruct((k,), jnp.bool_),
        eval_on=jax.ShapeDtypeStruct((k, slots), jnp.bool_),
        eval_step=jax.ShapeDtypeStruct((k, slots), jnp.int32),
        eval_call=jax.ShapeDtypeStruct((k, slots), jnp.int32),
    )
    chunk = jax.jit(jax.vmap(program.chunk, in_axes=(0, 0, 0, None)))
    return init, chunk.lower(runners, members, batched(key), plans).compile()


def update_plans(start: int, k: int, n_updates: int, n_steps: int, evaluate_every: int, slots: int) -> ppo.UpdatePlan:
    """The plans of updates ``start .. start + k - 1`` (0-based): active while below ``n_updates``;
    EvalCallback's evaluations at every vector step count (``n_calls``) that is a multiple of
    ``evaluate_every`` (update i makes calls ``i * n_steps + 1 .. (i + 1) * n_steps``)."""
    index = start + np.arange(k)
    active = index < n_updates
    first_call = index * n_steps + 1
    # slot j: the j-th multiple of evaluate_every from the update's first call on, if the update reaches it
    first_multiple = -(-first_call // max(evaluate_every, 1)) * evaluate_every
    calls = first_multiple[:, None] + evaluate_every * np.arange(slots)
    on = active[:, None] & (calls <= ((index + 1) * n_steps)[:, None])
    return ppo.UpdatePlan(
        active=active,
        eval_on=on,
        eval_step=np.where(on, calls - first_call[:, None], 0).astype(np.int32),
        eval_call=np.where(on, calls, 0).astype(np.int32),
    )


def _train_compiled(
    specs: list[RunSpec],
    files: list[RunFiles],
    on_update: Callable[..., None] | None,
    updates_per_call: int | None = None,
) -> None:
    """All members as one ``jit(vmap(chunk))`` of K updates, called chunk after chunk from here; each
    call's rows, episodes and evaluations are written after it, update by update."""
    spec = specs[0]
    env = make_jax_env(spec.env_id)
    action_dim = env.n_actions if env.discrete else len(env.action_low)
    config = config_from_spec(spec, env.observation_size, env.discrete, action_dim, env.action_low, env.action_high)
    n_updates = config.n_updates(spec.total_timesteps)
    n_members = len(specs)
    k = updates_per_call or default_updates_per_call(config, n_members, n_updates)
    evaluate_every = eval_every(spec)
    slots = eval_slots(config, evaluate_every)
    stack = functools.partial(jax.tree.map, lambda *xs: jnp.stack(xs))
    one_by_one = [member_of(s) for s in specs]
    members = stack(*one_by_one)
    eval_keys = jnp.stack([eval_key(s) for s in specs])
    # compiled before the clock starts (fps counts training, as SB3's does)
    init, chunk = _compiled(config, spec.env_id, n_members, k, slots, spec.eval_episodes)
    runner = stack(*[init(member) for member in one_by_one])  # one by one: see _compiled

    alive = [True] * n_members
    started = ready = time.time()
    plans = update_plans(0, k, n_updates, config.n_steps, evaluate_every, slots)
    pending = chunk(runner, members, eval_keys, plans)
    for start in range(0, n_updates, k):
        runner, out = pending
        # Dispatch is asynchronous: the next call is queued on its predecessor's (not yet ready) state and
        # computes while this one's files are written below, so the host's writing hides behind it.
        next_plans = update_plans(start + k, k, n_updates, config.n_steps, evaluate_every, slots)
        if start + k < n_updates:
            pending = chunk(runner, members, eval_keys, next_plans)
        out = jax.device_get(out)  # the one host synchronisation of the call
        call_started, ready = ready, time.time()  # the call's share of the wall: since the last one was ready
        call_seconds = ready - call_started
        n_active = int(plans.active.sum())
        episodes = _Episodes(out.episodes, start, config)
        for slot in range(n_active):
            index = start + slot
            timestep = (index + 1) * config.rollout_size
            # the call's time shared evenly among its updates: each row's fps as if written when it finished
            elapsed = call_started - started + call_seconds * (slot + 1) / n_active
            fps = int(timestep / max(elapsed, 1e-9))
            rows = []
            for m, member_files in enumerate(files):
                if not alive[m]:
                    continue
                member_files.episodes(*episodes.of(m, slot))
                info = jax.tree.map(operator.itemgetter((m, slot)), out.info)
                rows.append(member_files.update(index + 1, timestep, info, fps))
                if not out.finite[m, slot]:
                    alive[m] = False
                    member_files.failed(FloatingPointError(f"parameters are not finite after update {index + 1}"))
            for j in np.flatnonzero(plans.eval_on[slot]):
                call = int(plans.eval_call[slot, j])
                for m, member_files in enumerate(files):
                    if alive[m]:
                        member_files.evaluation(
                            call * config.n_envs, out.eval_returns[m, slot, j], out.eval_lengths[m, slot, j]
                        )
            if on_update is not None and rows:
                on_update(rows, [f for f, a in zip(files, alive, strict=True) if a], sum(alive))
            if not any(alive):
                break
        if not any(alive):
            break
        plans = next_plans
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


class _Episodes:
    """The finished episodes of one call's ``ppo.Episodes`` (members, K, n_steps, n_envs), found with
    one ``np.nonzero`` and handed out per member and update, in order of step, then env (VecMonitor's)."""

    def __init__(self, episodes: ppo.Episodes, start: int, config: ppo.Config):
        members, k = episodes.done.shape[:2]
        member, slot, step, env = np.nonzero(episodes.done)  # row-major: sorted by member, update, step, env
        self._k = k
        self._columns = (
            episodes.returns[member, slot, step, env],
            episodes.lengths[member, slot, step, env],
            (start + slot) * config.rollout_size + (step + 1) * config.n_envs,  # global env steps at its end
            env,
        )
        self._bounds = np.searchsorted(member * k + slot, np.arange(members * k + 1))

    def of(self, member: int, slot: int) -> tuple[np.ndarray, ...]:
        """(returns, lengths, timesteps, envs) of the episodes that ended in update ``slot`` of ``member``."""
        group = member * self._k + slot
        rows = slice(self._bounds[group], self._bounds[group + 1])
        return tuple(column[rows] for column in self._columns)
