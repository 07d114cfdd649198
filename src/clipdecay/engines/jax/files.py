"""The run directory of one jax-engine run, written as training goes (docs/design.md, "The run directory").

``RunFiles`` owns a run's files from ``spec.json`` to ``result.json``: the compiled path and the
host-stepped path both hand it episodes, update rows and evaluation episodes, and it writes them in
the sb3 engine's formats (``monitor.csv`` through SB3's own ``ResultsWriter``, so
``stable_baselines3.common.monitor.load_results`` and ``rundir.read_monitor`` read it).
"""

from __future__ import annotations

import collections
import time
import traceback
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import ResultsWriter

from clipdecay import rundir
from clipdecay.spec import RunSpec


class RunFiles:
    """One run directory, opened for writing.

    :param spec: the run.
    :param run_dir: its directory (created if missing; a stale ``result.json`` is removed first).
    :param versions: library versions for ``spec.json``.
    :param write_monitor: False when something else writes ``monitor.csv`` (the host path's VecMonitor).
    """

    def __init__(self, spec: RunSpec, run_dir: Path, versions: Mapping[str, str], write_monitor: bool = True):
        self.spec = spec
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        (self.run_dir / rundir.RESULT_FILE).unlink(missing_ok=True)  # a stale result must not mark this run complete
        rundir.write_spec(self.run_dir, spec.to_json(), versions)
        self.started = time.time()
        self.total_timesteps = 0
        self.finished = False
        self.error: BaseException | None = None  # why the run failed, once it has
        self._last_returns: collections.deque[float] = collections.deque(maxlen=rundir.LAST_EPISODES)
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

    @property
    def last100(self) -> float | None:
        """Mean raw return of the last 100 finished episodes (SB3's ep_info_buffer), or None."""
        return float(np.mean(self._last_returns)) if self._last_returns else None

    def episode(self, ret: float, length: int, timestep: int, env: int) -> None:
        """A finished training episode (raw return), as VecMonitor writes it."""
        self._last_returns.append(float(ret))
        if self._monitor is not None:
            t = round(time.time() - self.started, 6)
            self._monitor.write_row(
                {"r": round(float(ret), 6), "l": int(length), "t": t, "timestep": timestep, "env": env}
            )

    def returns_seen(self, returns: Sequence[float]) -> None:
        """Episodes written by someone else (VecMonitor), kept for ``last100``."""
        self._last_returns.extend(float(r) for r in returns)

    def update(self, row: Mapping[str, Any]) -> None:
        """One ``updates.csv`` row (``rundir.UPDATE_COLUMNS``)."""
        self.total_timesteps = int(row["timestep"])
        self._updates.write(row)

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

    def done(self) -> None:
        """``result.json`` done with the headline metrics, or failed if a return is not finite."""
        self.close()
        returns = rundir.read_monitor(self.run_dir)["r"].to_numpy()
        if not np.all(np.isfinite(returns)):
            self.failed(FloatingPointError(f"{int(np.sum(~np.isfinite(returns)))} episode return(s) are not finite"))
            return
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
