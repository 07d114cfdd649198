"""The optional parts of clipdecay and the pip extras that bring them (pyproject.toml).

``pip install clipdecay`` is the core: the schedules, the sb3 engine, suites, grids and the report.
An engine, a family of tasks or an executor beyond it needs its extra; asking for one without it
raises ``MissingExtra``, which the CLI prints as one line (exit 2) naming the pip command::

    the jax engine needs the jax extra: pip install 'clipdecay[jax]'
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

EXTRA_MODULES: dict[str, tuple[str, ...]] = {
    "jax": ("jax", "jaxlib", "gymnax", "optax", "flax", "six"),
    "bullet": ("pybullet", "pybullet_envs_gymnasium", "pybullet_envs", "pybullet_data"),
    "mujoco": ("mujoco",),
    "ray": ("ray",),
    "tensorboard": ("tensorboard",),
}
"""Each extra, by its name in pyproject.toml, and the top-level modules it installs: a failed import
of one of them means that extra is missing."""


class MissingExtra(ImportError):
    """Something optional was asked for without the extra that installs it.

    :param what: what was asked for, as the message starts (``the jax engine``, ``--executor ray``).
    :param extra: the extra's name in pyproject.toml (a key of ``EXTRA_MODULES``).
    """

    def __init__(self, what: str, extra: str):
        super().__init__(f"{what} needs the {extra} extra: pip install 'clipdecay[{extra}]'")
        self.extra = extra


def is_missing(err: ModuleNotFoundError, extra: str) -> bool:
    """Whether ``err`` is the failed import of a module that ``extra`` installs."""
    return (err.name or "").partition(".")[0] in EXTRA_MODULES[extra]


@contextmanager
def needs(extra: str, what: str) -> Iterator[None]:
    """Turn the failed import of one of ``extra``'s modules inside the block into ``MissingExtra(what, extra)``;
    any other import error is raised as it is (a broken install is not a missing extra)."""
    try:
        yield
    except ModuleNotFoundError as err:
        if is_missing(err, extra):
            raise MissingExtra(what, extra) from err
        raise
