"""Straight-leg geometry in local NED (MODEL.md §1).

For leg k from p_k to p_{k+1}:

| quantity | formula | unit |
|---|---|---|
| path angle `alpha_k` | atan2(dE, dN) | rad, from north, clockwise |
| along-track `s` | (N - N_k) cos a + (E - E_k) sin a | m, from p_k towards p_{k+1} |
| cross-track `y_e` | -(N - N_k) sin a + (E - E_k) cos a | m, positive to starboard of the path |
"""

from __future__ import annotations

import math
from dataclasses import dataclass

#: A leg shorter than this has no direction; the waypoint manager skips it.
MIN_LEG_LENGTH_M = 1e-6


@dataclass(frozen=True, slots=True)
class Leg:
    """A straight path segment, precomputed once per leg."""

    start_north_m: float
    start_east_m: float
    end_north_m: float
    end_east_m: float
    alpha_rad: float
    cos_alpha: float
    sin_alpha: float
    length_m: float

    @classmethod
    def between(cls, start_ne_m: tuple[float, float], end_ne_m: tuple[float, float]) -> Leg:
        """The leg from `start_ne_m` to `end_ne_m`.

        A zero-length leg gets alpha = 0 (north) so that its fields stay finite; callers
        skip it by checking `length_m` (STYLE.md: every singular case has a branch).
        """
        d_north = end_ne_m[0] - start_ne_m[0]
        d_east = end_ne_m[1] - start_ne_m[1]
        length = math.hypot(d_north, d_east)
        alpha = math.atan2(d_east, d_north) if length >= MIN_LEG_LENGTH_M else 0.0
        return cls(
            start_north_m=start_ne_m[0],
            start_east_m=start_ne_m[1],
            end_north_m=end_ne_m[0],
            end_east_m=end_ne_m[1],
            alpha_rad=alpha,
            cos_alpha=math.cos(alpha),
            sin_alpha=math.sin(alpha),
            length_m=length,
        )

    def track_errors(self, north_m: float, east_m: float) -> tuple[float, float]:
        """(along-track s, cross-track y_e) of a point, MODEL.md §1."""
        dn = north_m - self.start_north_m
        de = east_m - self.start_east_m
        along = dn * self.cos_alpha + de * self.sin_alpha
        cross = -dn * self.sin_alpha + de * self.cos_alpha
        return along, cross
