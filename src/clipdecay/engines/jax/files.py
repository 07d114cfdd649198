"""One jax-engine run's files: the run directory through ``rundir``, plus what SB3 would also have.

``RunFiles`` hands a run's episodes, updates (from ``ppo.UpdateInfo``) and evaluations to the run
directory's ``rundir.RunWriter`` (``spec.json`` to ``result.json``), and keeps what an sb3 run keeps
beside them: SB3's last-100-episode buffer (``last100``, for the progress bar) and SB3's TensorBoard
scalars.

With ``tensorboard_log`` it writes SB3's TensorBoard scalars through SB3's own logger
(``configure_logger``: ``<tensorboard_log>/<engines.tensorboard_name(spec)>_<n>/``), in SB3's order
(``OnPolicyAlgorithm.learn``): after each rollout, ``dump_logs`` writes ``rollout/ep_rew_mean``,
``rollout/ep_len_mean`` (the last 100 episodes) and ``time/fps`` together with the ``train/*`` values
that the *previous* update recorded, at step ``num_timesteps``; then ``train()`` records this update's
values for the next dump. So ``train/*`` of update k is at the step of rollout k + 1, and the last
update's values are never written, exactly as in an sb3 run.
"""

from __future__ import annotations

import collections
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.utils import configure_logger

from clipdecay import rundir
from clipdecay.engines.base import tensorboard_name
from clipdecay.engines.jax.ppo import UpdateInfo
from clipdecay.spec import RunSpec


class RunFiles:
    """One run directory, opened for writing.

    :param spec: the run.
    :param run_dir: its directory (``rundir.start``: created if missing, a stale ``result.json`` removed).
    :param versions: library versions for ``spec.json``.
    :param tensorboard_log: also write SB3's TensorBoard scalars under this directory (see above).
    """

    def __init__(
        self,
        spec: RunSpec,
        run_dir: Path,
        versions: Mapping[str, str],
        tensorboard_log: str | Path | None = None,
    ):
        self.spec = spec
        self.writer = rundir.start(run_dir, spec.to_json(), versions, monitor=True, evaluations=spec.eval_freq > 0)
        self.run_dir = self.writer.run_dir
        self.error: BaseException | None = None  # why the run failed, once it has
        # SB3's ep_info_buffer: (raw return, length) of the last 100 finished episodes
        self._last_episodes: collections.deque[tuple[float, int]] = collections.deque(maxlen=rundir.LAST_EPISODES)
        self._tensorboard = None
        if tensorboard_log is not None:
            self._tensorboard = configure_logger(
                tensorboard_log=str(tensorboard_log), tb_log_name=tensorboard_name(spec)
            )

    @property
    def finished(self) -> bool:
        """``result.json`` is written (done or failed)."""
        return self.writer.finished

    @property
    def total_timesteps(self) -> int:
        """Env steps of the last update written."""
        return self.writer.total_timesteps

    @property
    def last100(self) -> float | None:
        """Mean raw return of the last 100 finished episodes (SB3's ep_info_buffer), or None."""
        return float(np.mean([ret for ret, _ in self._last_episodes])) if self._last_episodes else None

    def episodes(self, returns: np.ndarray, lengths: np.ndarray, timesteps: np.ndarray, envs: np.ndarray) -> None:
        """Finished training episodes (raw returns) in the order VecMonitor writes them, one row each."""
        for ret, length, timestep, env in zip(
            returns.tolist(), lengths.tolist(), timesteps.tolist(), envs.tolist(), strict=True
        ):
            self._last_episodes.append((ret, length))
            self.writer.write_episode(ret, length, timestep, env)

    def update(self, update: int, timestep: int, info: UpdateInfo, fps: int) -> dict[str, Any]:
        """Update number ``update``, done after ``timestep`` env steps: its ``updates.csv`` row (returned)
        from one member's ``ppo.UpdateInfo`` (host numpy values), and its TensorBoard scalars."""
        metrics = {name: float(getattr(info, name)) for name in rundir.UPDATE_METRICS}
        row = {"update": update, "timestep": timestep, **metrics, "fps": fps}
        self.writer.write_update(row)
        if self._tensorboard is not None:
            self._record_tensorboard(row, info)
        return row

    def _record_tensorboard(self, row: Mapping[str, Any], info: UpdateInfo) -> None:
        """SB3's scalars around one update, in ``learn``'s order (module docstring)."""
        logger = self._tensorboard
        assert logger is not None
        if self._last_episodes:  # dump_logs
            logger.record("rollout/ep_rew_mean", float(np.mean([ret for ret, _ in self._last_episodes])))
            logger.record("rollout/ep_len_mean", float(np.mean([length for _, length in self._last_episodes])))
        logger.record("time/fps", row["fps"])
        logger.dump(step=row["timestep"])
        logger.record("train/learning_rate", row["learning_rate"])  # _update_learning_rate, then PPO.train
        logger.record("train/entropy_loss", -row["entropy"])
        logger.record("train/policy_gradient_loss", row["policy_loss"])
        logger.record("train/value_loss", row["value_loss"])
        logger.record("train/approx_kl", row["approx_kl"])
        logger.record("train/clip_fraction", row["clip_fraction"])
        logger.record("train/loss", float(info.loss))
        logger.record("train/explained_variance", row["explained_variance"])
        if info.std is not None:
            logger.record("train/std", float(info.std))
        logger.record("train/clip_range", row["clip_range"])

    def evaluation(self, timestep: int, returns: Sequence[float], lengths: Sequence[int]) -> None:
        """One periodic evaluation: ``eval_episodes`` rows of ``evaluations.csv``."""
        self.writer.write_evaluation(timestep, returns, lengths)

    def _close_tensorboard(self) -> None:
        if self._tensorboard is not None:
            self._tensorboard.close()  # the last update's train/* values go unwritten, as in SB3
            self._tensorboard = None

    def done(self, save_policy: Callable[[Path], None]) -> None:
        """``result.json`` done with the headline metrics, once ``save_policy(run_dir)`` has written
        ``model.zip``; failed instead (and no model) if a return is not finite."""
        self._close_tensorboard()
        try:
            self.writer.write_done(self.total_timesteps, save_policy)
        except FloatingPointError as err:
            self.failed(err)

    def failed(self, err: BaseException) -> None:
        """``result.json`` failed, with the error and its traceback (when there is one)."""
        self._close_tensorboard()
        self.error = err
        self.writer.write_failed(err)
