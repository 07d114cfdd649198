"""clipdecay: PPO with decaying clip-range schedules, and the kit that reproduces and extends
"Decaying Clipping Range in Proximal Policy Optimization" (Farsang and Szegletes, 2021)."""

from clipdecay.schedules import (
    ConstantClip,
    CosineClip,
    ExponentialClip,
    KLAdaptiveClip,
    LinearClip,
    StepClip,
    schedule_from_config,
)
from clipdecay.spec import RunSpec, Suite, load_suite

__version__ = "0.1.0"

__all__ = [
    "ConstantClip",
    "LinearClip",
    "ExponentialClip",
    "CosineClip",
    "StepClip",
    "KLAdaptiveClip",
    "schedule_from_config",
    "RunSpec",
    "Suite",
    "load_suite",
    "__version__",
]
