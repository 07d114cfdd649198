"""The run directory of one jax-engine run, written as training goes (docs/design.md, "The run directory").

``RunFiles`` owns a run's files from ``spec.json`` to ``result.json``: the compiled path and the
host-stepped path both hand it episodes, updates and evaluation episodes, and it writes them in
the sb3 engine's formats (``monitor.csv`` through SB3's own ``ResultsWriter``, so
``stable_baselines3.common.monitor.load_results`` and ``rundir.read_monitor`` read it).

With ``tensorboard_log`` it also writes SB3's TensorBoard scalars through SB3's own logger
(``configure_logger``: ``<tensorboard_log>/<engines.tensorboard_name(spec)>_<n>/``), in SB3's order
(``OnPolicyAlgorithm.learn``): after each rollout, ``dump_logs`` writes ``rollout/ep_rew_mean``,
``rollout/ep_len_mean`` (the last 100 episodes) and ``time/fps`` together with the ``train/*`` values
that the *previous* update recorded, at step ``num_timesteps``; then ``train()`` records this update's
values for the next dump. So ``train/*`` of update k is at the step of rollout k + 1, and the last
update's values are never written, exactly as in an sb3 run.
"""

from __future__ import annotations

import collections
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.utils import configure_logger

from clipdecay import rundir
from clipdecay.engines import tensorboard_name
from clipdecay.engines.jax.ppo import UpdateInfo
from clipdecay.spec import RunSpec


class RunFiles:
    """One run directory, opened for writing.

    :param spec: the run.
    :param run_dir: its directory (created if missing; a stale ``result.json`` is removed first).
    :param versions: library versions for ``spec.json``.
    :param write_monitor: False when something else writes ``monitor.csv`` (the host path's VecMonitor).
    :param tensorboard_log: also write SB3's TensorBoard scalars under this directory (see above).
    """

    def __init__(
        self,
        spec: RunSpec,
        run_dir: Path,
        versions: Mapping[str, str],
        write_monitor: bool = True,
        tensorboard_log: str | Path | None = None,
    ):
        self.spec = spec
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / rundir.RESULT_FILE).unlink(missing_ok=True)  # a stale result must not mark this run complete
        rundir.write_spec(self.run_dir, spec.to_json(), versions)
        self.started = time.time()
        self.total_timesteps = 0
        self.finished = False
        self.error: BaseException | None = None  # why the run failed, once it has
        # SB3's ep_info_buffer: (raw return, length) of the last 100 finished episodes
        self._last_episodes: collections.deque[tuple[float, int]] = collections.deque(maxlen=rundir.LAST_EPISODES)
        self._monitor = None
        if write_monitor:
            self._monitor = ResultsWriter(
                str(self.run_dir / rundir.MONITOR_FILE),
                header={"t_start": self.started, "env_id": spec.env_id},
                extra_keys=rundir.MONITOR_EXTRA_COLUMNS,
            )
        self._updates = rundir.CsvLog(self.run_dir / rundir.UPDATES_FILE, rundir.UPDATE_COLUMNS)
        self._evaluations = None
        if spec.eval_freq > 0:
            self._evaluations = rundir.CsvLog(self.run_dir / rundir.EVALUATIONS_FILE, rundir.EVALUATION_COLUMNS)
        self._tensorboard = None
        if tensorboard_log is not None:
            self._tensorboard = configure_logger(
                tensorboard_log=str(tensorboard_log), tb_log_name=tensorboard_name(spec)
            )

    @property
    def last100(self) -> float | None:
        """Mean raw return of the last 100 finished episodes (SB3's ep_info_buffer), or None."""
        return float(np.mean([ret for ret, _ in self._last_episodes])) if self._last_episodes else None

    def episode(self, ret: float, length: int, timestep: int, env: int) -> None:
        """A finished training episode (raw return), as VecMonitor writes it."""
        self._last_episodes.append((float(ret), int(length)))
        if self._monitor is not None:
            t = round(time.time() - self.started, 6)
            self._monitor.write_row(
                {"r": round(float(ret), 6), "l": int(length), "t": t, "timestep": timestep, "env": env}
            )

    def episodes_seen(self, episodes: Sequence[tuple[float, int]]) -> None:
        """Episodes (return, length) written by someone else (VecMonitor), kept as ep_info_buffer keeps them."""
        self._last_episodes.extend((float(ret), int(length)) for ret, length in episodes)

    def update(self, update: int, timestep: int, info: UpdateInfo, fps: int) -> dict[str, Any]:
        """Update number ``update``, done after ``timestep`` env steps: its ``updates.csv`` row (returned)
        from one member's ``ppo.UpdateInfo`` (host numpy values), and its TensorBoard scalars."""
        row = {
            "update": update,
            "timestep": timestep,
            "progress_remaining": float(info.progress_remaining),
            "clip_range": float(info.clip_range),
            "clip_fraction": float(info.clip_fraction),
            "approx_kl": float(info.approx_kl),
            "entropy": float(info.entropy),
            "policy_loss": float(info.policy_loss),
            "value_loss": float(info.value_loss),
            "learning_rate": float(info.learning_rate),
            "explained_variance": float(info.explained_variance),
            "fps": fps,
        }
        self.total_timesteps = timestep
        self._updates.write(row)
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
        assert self._evaluations is not None, "evaluation() needs a spec with eval_freq > 0"
        for episode, (ret, length) in enumerate(zip(returns, lengths, strict=True)):
            self._evaluations.write(
                {"timestep": timestep, "episode": episode, "return": float(ret), "length": int(length)}
            )

    def close(self) -> None:
        if self._monitor is not None:
            self._monitor.close()
        self._updates.close()
        if self._evaluations is not None:
            self._evaluations.close()
        if self._tensorboard is not None:
            self._tensorboard.close()  # the last update's train/* values go unwritten, as in SB3

    def done(self, save_policy: Callable[[Path], None]) -> None:
        """``result.json`` done with the headline metrics, once ``save_policy(run_dir)`` has written
        ``model.zip``; failed instead (and no model) if a return is not finite."""
        self.close()
        returns = rundir.read_monitor(self.run_dir)["r"].to_numpy()
        if not np.all(np.isfinite(returns)):
            self.failed(FloatingPointError(f"{int(np.sum(~np.isfinite(returns)))} episode return(s) are not finite"))
            return
        save_policy(self.run_dir)
        rundir.write_result(
            self.run_dir,
            {
                "status": "done",
                "error": None,
                "wall_seconds": time.time() - self.started,
                "total_timesteps": self.total_timesteps,
                **rundir.headline_metrics(returns),
            },
        )
        self.finished = True

    def failed(self, err: BaseException) -> None:
        """``result.json`` failed, with the error and its traceback (when there is one)."""
        self.close()
        self.error = err
        trace = "".join(traceback.format_exception(err)) if err.__traceback__ is not None else ""
        rundir.write_result(
            self.run_dir,
            {
                "status": "failed",
                "error": f"{type(err).__name__}: {err}\n{trace}",
                "wall_seconds": time.time() - self.started,
                "total_timesteps": self.total_timesteps,
            },
        )
        self.finished = True
