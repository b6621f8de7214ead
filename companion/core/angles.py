"""Angle helpers (MODEL.md §1)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def ssa(angle_rad: float) -> float:
    """Smallest signed angle: wrap to (-pi, pi].

    Fossen (2011), `ssa`. Non-finite input is returned unchanged (the callers guard it).
    """
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi
