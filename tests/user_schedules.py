"""A user's own clip schedule, as ``--set clip_range.type=user_schedules:SquareRootClip`` names it."""

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SquareRootClip:
    """``eps(p) = initial * sqrt(max(p, 0))``: the interface of an SB3 schedule, nothing of clipdecay's."""

    initial: float

    def __call__(self, progress_remaining: float) -> float:
        return self.initial * math.sqrt(max(progress_remaining, 0.0))
