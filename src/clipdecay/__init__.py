"""clipdecay: PPO with decaying clip-range schedules, and the kit that reproduces and extends
"Decaying Clipping Range in Proximal Policy Optimization" (Farsang and Szegletes, 2021)."""

from clipdecay.schedules import ConstantClip, ExponentialClip, LinearClip, schedule_from_config
from clipdecay.spec import RunSpec, Suite, load_suite

__version__ = "0.1.0"

__all__ = [
    "ConstantClip",
    "LinearClip",
    "ExponentialClip",
    "schedule_from_config",
    "RunSpec",
    "Suite",
    "load_suite",
    "__version__",
]
