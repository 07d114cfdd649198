"""The reference engine: Stable-Baselines3 PPO configured as the paper's rl-baselines3-zoo ran it.

``train(spec, run_dir)`` writes the run directory of docs/design.md. What SB3 does not log by itself
is added through callbacks, so the algorithm is SB3's own, untouched:

* ``UpdateLog`` writes one ``updates.csv`` row per PPO update from the values SB3's ``train()``
  records (``train/clip_range``, ``train/clip_fraction``, ...), read before the logger is dumped
  (``AfterEachUpdate``, the base of ``KLAdaptiveCallback`` too).
  It also writes the last update, which SB3's own logger never dumps (``learn`` dumps before
  ``train``, so the final update's values are left in the logger when training ends).
* ``KLAdaptiveCallback`` moves a ``kl-adaptive`` clip range after each update by the KL it measured.
* ``EvaluationLog`` is rl-zoo3's ``EvalCallback`` (deterministic episodes on a separate env that
  shares the normalization statistics; ``evaluations.npz`` as the zoo writes it) that also writes
  ``evaluations.csv``. Evaluation uses its own env and deterministic actions, so it draws nothing
  from the training's random streams and never changes training (tested).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.utils import FloatSchedule, safe_mean

from clipdecay import rundir
from clipdecay.engines.base import eval_every, tensorboard_name
from clipdecay.engines.vec_env import make_vec_env
from clipdecay.registry import check_spaces
from clipdecay.schedules import KLAdaptiveClip, Schedule, UserSchedule
from clipdecay.spec import RunSpec

ProgressFn = Callable[[dict[str, Any]], None]
"""Called after every update with the ``updates.csv`` row plus ``total_timesteps`` and ``last100``."""

_ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
_VERSIONED = ("clipdecay", "stable-baselines3", "sb3-contrib", "torch", "gymnasium", "pybullet", "numpy")


def library_versions() -> dict[str, str]:
    """Versions of python and of the libraries that shape a run, for ``spec.json``."""
    return rundir.library_versions(_VERSIONED)


def check_spec(spec: RunSpec) -> None:
    """Raise ``ValueError`` naming the field when SB3's PPO cannot run ``spec`` (gSDE on discrete actions,
    CleanRL's value loss)."""
    if spec.engine != "sb3":
        raise ValueError(f"engine: the sb3 engine trains specs with engine 'sb3', got {spec.engine!r}")
    if spec.value_clip_loss != "clipped":
        raise ValueError(
            f"value_clip_loss: SB3's PPO has only the clipped prediction's loss ('clipped'), got "
            f"{spec.value_clip_loss!r}; use --engine jax, or --set value_clip_loss=clipped"
        )
    check_spaces(spec.env_id, spec.use_sde)


def sb3_schedule(schedule: float | Schedule | UserSchedule) -> Any:
    """What SB3's PPO is given for a spec's schedule: the number or the ``Schedule`` itself, and a user's
    class as the user built it (so ``model.zip`` pickles the user's object, not clipdecay's holder)."""
    return schedule.instance if isinstance(schedule, UserSchedule) else schedule


def build_model(spec: RunSpec, env: Any, tensorboard_log: str | None = None) -> PPO:
    """SB3's PPO with every hyperparameter of ``spec`` (nothing left to SB3's defaults by accident)."""
    policy_kwargs = dict(
        net_arch=dict(pi=list(spec.net_arch_pi), vf=list(spec.net_arch_vf)),
        activation_fn=_ACTIVATIONS[spec.activation],
        ortho_init=spec.ortho_init,
        log_std_init=spec.log_std_init,
    )
    return PPO(
        "MlpPolicy",
        env,
        learning_rate=sb3_schedule(spec.learning_rate),
        n_steps=spec.n_steps,
        batch_size=spec.batch_size,
        n_epochs=spec.n_epochs,
        gamma=spec.gamma,
        gae_lambda=spec.gae_lambda,
        clip_range=sb3_schedule(spec.clip_range),
        clip_range_vf=spec.clip_range_vf,
        normalize_advantage=spec.normalize_advantage,
        ent_coef=spec.ent_coef,
        vf_coef=spec.vf_coef,
        max_grad_norm=spec.max_grad_norm,
        use_sde=spec.use_sde,
        sde_sample_freq=spec.sde_sample_freq,
        policy_kwargs=policy_kwargs,
        tensorboard_log=tensorboard_log,
        seed=spec.seed,
        device="cpu",
        verbose=0,
    )


def save_model(model: PPO, run_dir: Path) -> None:
    """``model.zip`` and, when the model's env normalizes, ``vecnormalize.pkl``: what ``PPO.load`` and
    ``VecNormalize.load`` (rl-zoo3's ``enjoy``) read."""
    model.save(Path(run_dir) / rundir.MODEL_FILE)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        vec_normalize.save(str(Path(run_dir) / rundir.VECNORMALIZE_FILE))


class AfterEachUpdate(BaseCallback):
    """Calls ``after_update()`` once per PPO update, the last one included, while the logger still
    holds that update's ``train/*`` values.

    SB3 records them in ``train()``; the next rollout starts (or training ends) before the logger is
    dumped, so they are read there.
    """

    def __init__(self) -> None:
        super().__init__()
        self._seen_gradient_steps = 0

    def _on_rollout_start(self) -> None:
        self._after_update_if_new()

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        self._after_update_if_new()

    def _after_update_if_new(self) -> None:
        if self.model._n_updates == self._seen_gradient_steps:  # no train() since the last call
            return
        self._seen_gradient_steps = self.model._n_updates
        self.after_update()

    def after_update(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class UpdateLog(AfterEachUpdate):
    """Writes one ``updates.csv`` row per PPO update, the last one included.

    :param writer: the run directory's writer (``rundir.start``).
    :param progress: called with each row (plus ``total_timesteps`` and ``last100``), or None.
    """

    def __init__(self, writer: rundir.RunWriter, total_timesteps: int, progress: ProgressFn | None = None):
        super().__init__()
        self.writer = writer
        self.total_timesteps = total_timesteps
        self.progress = progress
        self.updates_logged = 0
        self._start_time = 0.0

    def _on_training_start(self) -> None:
        self._start_time = time.time()

    def after_update(self) -> None:
        self.updates_logged += 1
        values = self.model.logger.name_to_value
        elapsed = max(time.time() - self._start_time, 1e-9)
        row = {
            "update": self.updates_logged,
            "timestep": self.model.num_timesteps,
            "progress_remaining": self.model._current_progress_remaining,
            "clip_range": values["train/clip_range"],
            "clip_fraction": values["train/clip_fraction"],
            "approx_kl": values["train/approx_kl"],
            "entropy": -values["train/entropy_loss"],
            "policy_loss": values["train/policy_gradient_loss"],
            "value_loss": values["train/value_loss"],
            "learning_rate": values["train/learning_rate"],
            "explained_variance": values["train/explained_variance"],
            "fps": int(self.model.num_timesteps / elapsed),
        }
        self.writer.write_update(row)
        if self.progress is not None:
            episodes = [info["r"] for info in self.model.ep_info_buffer]
            last100 = float(safe_mean(episodes)) if episodes else None
            self.progress({**row, "total_timesteps": self.total_timesteps, "last100": last100})


class KLAdaptiveCallback(AfterEachUpdate):
    """kl-adaptive in SB3: after each update the model's clip schedule becomes the ``KLAdaptiveClip`` of
    the next value (``KLAdaptiveClip.next`` of the clip range and ``train/approx_kl`` that update
    logged), so the next ``train()`` clips with it and ``model.zip`` stores where it got to.
    """

    def after_update(self) -> None:
        schedule = getattr(self.model.clip_range, "value_schedule", self.model.clip_range)  # SB3's FloatSchedule
        values = self.model.logger.name_to_value
        following = schedule.next(float(values["train/clip_range"]), float(values["train/approx_kl"]))
        self.model.clip_range = FloatSchedule(dataclasses.replace(schedule, initial=following))


class EvaluationLog(EvalCallback):
    """rl-zoo3's periodic evaluation, also written to ``evaluations.csv`` (one row per episode).

    :param eval_env: the evaluation env (``make_vec_env(spec, for_evaluation=True)``).
    :param writer: the run directory's writer; ``evaluations.npz`` goes into its directory too.
    :param every_calls: vector-env steps between evaluations (``engines.eval_every(spec)``).
    :param episodes: episodes per evaluation.
    """

    def __init__(self, eval_env: Any, writer: rundir.RunWriter, every_calls: int, episodes: int):
        super().__init__(
            eval_env,
            n_eval_episodes=episodes,
            eval_freq=every_calls,
            log_path=str(writer.run_dir),
            deterministic=True,
            verbose=0,
            warn=False,
        )
        self.writer = writer

    def _on_step(self) -> bool:
        evaluations_before = len(self.evaluations_timesteps)
        keep_going = super()._on_step()
        if len(self.evaluations_timesteps) > evaluations_before:
            timestep = self.evaluations_timesteps[-1]
            self.writer.write_evaluation(timestep, self.evaluations_results[-1], self.evaluations_length[-1])
        return keep_going


def train(
    spec: RunSpec,
    run_dir: Path,
    progress: ProgressFn | None = None,
    tensorboard_log: str | Path | None = None,
) -> None:
    """Train ``spec`` with SB3 PPO and write the run directory ``run_dir`` (created if missing).

    ``result.json`` is written last, atomically: ``status: done`` with the headline metrics, or
    ``status: failed`` with the error and traceback, after which the exception is raised again.
    An interrupt (Ctrl-C) writes no ``result.json``: the run stays incomplete and is redone.

    :param spec: the run.
    :param run_dir: the run directory (normally ``spec.run_dir(out)``, prepared by ``rundir.prepare``).
    :param progress: called after every update (see ``ProgressFn``), e.g. to draw a progress bar.
    :param tensorboard_log: also write SB3's usual TensorBoard logs under this directory, in
        ``<tensorboard_log>/<engines.tensorboard_name(spec)>_<n>/``.
    """
    check_spec(spec)
    writer = rundir.start(run_dir, spec.to_json(), library_versions(), monitor=False, evaluations=spec.eval_freq > 0)
    torch.set_num_threads(spec.torch_threads)
    model = None
    try:
        env = make_vec_env(spec, monitor_path=writer.run_dir / rundir.MONITOR_FILE)
        model = build_model(spec, env, str(tensorboard_log) if tensorboard_log is not None else None)
        callbacks: list[BaseCallback] = [UpdateLog(writer, spec.total_timesteps, progress)]
        if isinstance(sb3_schedule(spec.clip_range), KLAdaptiveClip):
            callbacks.append(KLAdaptiveCallback())
        if spec.eval_freq > 0:
            eval_env = make_vec_env(spec, for_evaluation=True)
            callbacks.append(EvaluationLog(eval_env, writer, eval_every(spec), spec.eval_episodes))
        model.learn(
            total_timesteps=spec.total_timesteps,
            callback=callbacks,
            tb_log_name=tensorboard_name(spec),
        )
        env.close()
        writer.write_done(int(model.num_timesteps), functools.partial(save_model, model))
    except Exception as err:  # a KeyboardInterrupt leaves the run incomplete, to be redone
        writer.write_failed(err, int(model.num_timesteps) if model is not None else 0)
        raise
