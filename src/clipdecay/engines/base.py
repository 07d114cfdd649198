"""What every engine shares: the ``Engine`` and ``GroupEngine`` protocols and the few rules all engines
follow alike (which fields a group may vary in, TensorBoard names, evaluation periods).

``clipdecay.engines`` holds the table of engines; the engine modules import this one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from clipdecay.spec import RunSpec

GROUP_VARYING_FIELDS = ("seed", "schedule", "clip_range")
"""The only fields in which the members of one ``train_group`` call may differ."""

ProgressFn = Callable[[dict[str, Any]], None]
"""An engine's progress callback, called after every update with a mapping of its numbers."""


class Engine(Protocol):
    """What every engine module offers (``clipdecay.engines.sb3``, ``clipdecay.engines.jax``)."""

    def check_spec(self, spec: RunSpec) -> None:
        """Raise ``ValueError`` naming the field when this engine cannot run ``spec`` as it says."""
        ...

    def train(
        self,
        spec: RunSpec,
        run_dir: Path,
        progress: ProgressFn | None = None,
        tensorboard_log: str | Path | None = None,
    ) -> None:
        """Train ``spec`` and write its run directory ``run_dir``; ``result.json`` last."""
        ...


@runtime_checkable
class GroupEngine(Engine, Protocol):
    """An engine that also trains a group of specs as one program."""

    def train_group(
        self, specs: Sequence[RunSpec], run_dirs: Sequence[Path], progress: ProgressFn | None = None
    ) -> None:
        """Train ``specs`` (equal but for ``GROUP_VARYING_FIELDS``) into ``run_dirs``, one per spec."""
        ...


def tensorboard_name(spec: RunSpec) -> str:
    """The TensorBoard run of ``spec``: SB3 writes ``<tensorboard_log>/<this>_<n>/`` (n = 1, 2, ... per
    rerun), the same for every engine, so one TensorBoard shows the engines' runs side by side."""
    return f"{spec.suite}_{spec.engine}_{spec.env_id}_{spec.schedule}_seed{spec.seed}"


def eval_every(spec: RunSpec) -> int:
    """Vector-env steps between periodic evaluations, 0 for none: rl-zoo3's ``EvalCallback`` counts
    ``env.step`` calls (vector steps), so it evaluates every ``eval_freq // n_envs`` of them."""
    return max(spec.eval_freq // spec.n_envs, 1) if spec.eval_freq > 0 else 0
