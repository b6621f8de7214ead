"""Depth following: the depth profile along the path and the vertical-velocity law. Pure.

The horizontal guidance (`companion.core.guidance`) steers in the plane; the depth is a
separate, decoupled loop, as ArduSub's own AUTO treats it (docs/MODEL.md §10):

- **Profile.** Each waypoint of the path has a depth (m, down, >= 0); on leg k, from p_k to
  p_{k+1}, the commanded depth is interpolated linearly in the along-track distance s:
  d_cmd(s) = d_k + (d_{k+1} - d_k) clamp(s / L_k, 0, 1), as ArduSub's wpnav moves its
  target along the straight 3-D segment. After the last waypoint: its depth.
- **Law.** w_cmd = w_ff + k_d (d_cmd - d), limited to [-speed_up, speed_down], with the
  feed-forward w_ff = (d_{k+1} - d_k) / L_k * max(s', 0) the rate at which d_cmd moves,
  s' the along-track ground speed (0 outside the leg's span and after the last waypoint).

Signs: NED, so depth and vertical velocity are positive down; `speed_up_m_s` and
`speed_down_m_s` are magnitudes (ArduSub's WPNAV_SPEED_UP / WPNAV_SPEED_DN, in m/s).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from companion.core.geometry import MIN_LEG_LENGTH_M

#: ArduPilot's WPNAV_SPEED_UP / WPNAV_SPEED_DN defaults (AC_WPNav: 250 and 150 cm/s).
DEFAULT_SPEED_UP_M_S = 2.5
DEFAULT_SPEED_DOWN_M_S = 1.5


@dataclass(frozen=True, slots=True)
class DepthParams:
    """The depth law's gain and limits.

    | name | unit | meaning |
    |---|---|---|
    | gain_per_s | 1/s | depth error -> vertical velocity, k_d |
    | speed_up_m_s | m/s | fastest ascent commanded (WPNAV_SPEED_UP) |
    | speed_down_m_s | m/s | fastest descent commanded (WPNAV_SPEED_DN) |
    """

    gain_per_s: float = 1.0
    speed_up_m_s: float = DEFAULT_SPEED_UP_M_S
    speed_down_m_s: float = DEFAULT_SPEED_DOWN_M_S

    def __post_init__(self) -> None:
        for name in ("gain_per_s", "speed_up_m_s", "speed_down_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


#: Steepest depth gain a file may set (1/s): a 0.1 s time constant, faster than any
#: autopilot's depth loop can follow.
MAX_GAIN_PER_S = 10.0


@dataclass(frozen=True, slots=True)
class DepthConfig:
    """The depth law's section of the companion's file and of a scenario (`depth:`): its
    gain k_d. The vertical speed limits are the autopilot's (WPNAV_SPEED_UP / _DN), which
    the companion reads from it."""

    gain_per_s: float = 1.0

    def __post_init__(self) -> None:
        g = self.gain_per_s
        if not (math.isfinite(g) and 0.0 < g <= MAX_GAIN_PER_S):
            raise ValueError(f"gain_per_s must be in (0, {MAX_GAIN_PER_S:g}] 1/s, got {g!r}")

    def params(self) -> DepthParams:
        """The law's parameters with the default vertical speeds (until the autopilot's)."""
        return DepthParams(gain_per_s=self.gain_per_s)


@dataclass(frozen=True, slots=True)
class DepthProfile:
    """Depths (m, down) of the path's waypoints, one per `Path.waypoints_ne_m` entry."""

    depths_m: tuple[float, ...]
    leg_lengths_m: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.leg_lengths_m) != max(len(self.depths_m) - 1, 0) or not self.depths_m:
            raise ValueError("a depth profile needs one depth per waypoint, one length per leg")
        for d in self.depths_m:
            if not (math.isfinite(d) and d >= 0.0):
                raise ValueError(f"depth {d!r} must be finite and >= 0 (below the surface)")

    @classmethod
    def along(
        cls, waypoints_ne_m: tuple[tuple[float, float], ...], depths_m: tuple[float, ...]
    ) -> DepthProfile:
        """The profile of a polyline (the path's waypoints) with these depths."""
        if len(waypoints_ne_m) != len(depths_m):
            raise ValueError(
                f"{len(depths_m)} depths for {len(waypoints_ne_m)} waypoints: need one each"
            )
        lengths = tuple(
            math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(waypoints_ne_m)
        )
        return cls(tuple(float(d) for d in depths_m), lengths)

    def at(self, leg: int, along_track_m: float) -> tuple[float, float]:
        """(d_cmd m, slope dd/ds) on leg `leg` at along-track `along_track_m`.

        The slope is 0 outside the leg's span, on a zero-length leg and once finished
        (`leg` >= number of legs).
        """
        n_legs = len(self.leg_lengths_m)
        if leg >= n_legs:
            return self.depths_m[-1], 0.0
        d0 = self.depths_m[leg]
        d1 = self.depths_m[leg + 1]
        length = self.leg_lengths_m[leg]
        if length < MIN_LEG_LENGTH_M:
            return d1, 0.0
        if along_track_m <= 0.0:
            return d0, 0.0
        if along_track_m >= length:
            return d1, 0.0
        slope = (d1 - d0) / length
        return d0 + slope * along_track_m, slope


@dataclass(frozen=True, slots=True)
class DepthOutput:
    """The depth law's answer (the depth fields of `/guidance/state`).

    | field | unit | meaning |
    |---|---|---|
    | depth_m | m | measured depth |
    | depth_cmd_m | m | the profile's depth here |
    | depth_error_m | m | depth - depth_cmd (positive: too deep) |
    | vel_down_cmd_m_s | m/s | the vertical velocity to command, down positive |
    """

    depth_m: float
    depth_cmd_m: float
    depth_error_m: float
    vel_down_cmd_m_s: float


def depth_step(
    p: DepthParams,
    profile: DepthProfile,
    leg: int,
    along_track_m: float,
    along_speed_m_s: float,
    depth_m: float,
) -> DepthOutput:
    """The vertical-velocity command for one sample (module docstring)."""
    d_cmd, slope = profile.at(leg, along_track_m)
    ff = slope * along_speed_m_s if along_speed_m_s > 0.0 else 0.0
    w = ff + p.gain_per_s * (d_cmd - depth_m)
    if w > p.speed_down_m_s:
        w = p.speed_down_m_s
    elif w < -p.speed_up_m_s:
        w = -p.speed_up_m_s
    return DepthOutput(depth_m, d_cmd, depth_m - d_cmd, w)


def along_speed(
    waypoints_ne_m: tuple[tuple[float, float], ...],
    leg: int,
    vel_north_m_s: float,
    vel_east_m_s: float,
) -> float:
    """The ground velocity's component along leg `leg` (0 when finished or degenerate)."""
    if leg + 1 >= len(waypoints_ne_m):
        return 0.0
    a = waypoints_ne_m[leg]
    b = waypoints_ne_m[leg + 1]
    dn = b[0] - a[0]
    de = b[1] - a[1]
    length = math.hypot(dn, de)
    if length < MIN_LEG_LENGTH_M:
        return 0.0
    return (vel_north_m_s * dn + vel_east_m_s * de) / length


__all__ = [
    "DEFAULT_SPEED_DOWN_M_S",
    "DEFAULT_SPEED_UP_M_S",
    "MAX_GAIN_PER_S",
    "DepthConfig",
    "DepthOutput",
    "DepthParams",
    "DepthProfile",
    "along_speed",
    "depth_step",
]
