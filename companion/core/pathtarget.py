"""Position + velocity targets on the path, for fully actuated vehicles. Pure.

`guidance.velocity_setpoint: path`. An autopilot that can push sideways as well as ahead
(ArduSub on a BlueROV2) has its own position and velocity loops, with an integrator in the
earth frame that learns a steady current; what it lacks is the path. So instead of a course
to steer, the companion gives it, at every sample, a moving point on the path:

- position: the foot of the perpendicular from the vehicle on the active leg, clamped to
  the leg. The along-track error is zero by construction, so the autopilot's position loop
  acts only across the track;
- velocity: along the leg at the speed of the profile below (the feed-forward that moves
  the point);
- heading: the leg's direction (bow along the path, as a survey wants).

Optionally (`path_cross_gain_1_s` = k > 0) the velocity also carries -k y_e across the track
(y_e the cross-track error, positive to starboard of the leg), on top of the autopilot's own
position gain (PSC_POSXY_P), for an autopilot whose position loop is too soft.

The speed profile slows the point into a corner and speeds it up out of one, with a
constant acceleration `a` (`path_accel_m_s2`):

    v(s) = min(U_d, sqrt(v_in^2 + 2 a s), sqrt(v_out^2 + 2 a max(L - l - s, 0)))

on a leg of length L at along-track position s, with v_in the corner speed of the waypoint
the leg starts at and v_out that of the waypoint it ends at. The braking ends a lead l
(`path_corner_lead_m`) before the corner: the autopilot's velocity loop lags its target
(on ArduSub SITL by about 0.5 s, measured: a BlueROV2 told to brake at the corner arrives
at 0.76 m/s instead of 0.2 and overshoots it by 0.4 m), so the command must get there
first. The corner speed depends on
the turn angle theta between the two legs (`path_corner_speed_m_s` = v_c):

    v_corner(theta) = v_c + (U_d - v_c) max(cos theta, 0)

(U_d on a straight continuation, v_c for a right angle or sharper). The start of the first
leg and the end of the last are corners of v_c. A leg ends when the foot point reaches its
end (no circle of acceptance: the point passes through every waypoint), so the turn
happens at the corner itself, slowly, instead of cutting it.

What this is in the paper's terms: the line-of-sight geometry (22)-(24) answers "which way
to steer", which a fully actuated vehicle does not need to be told: it can be told where to
be. The crab-angle feedback (32)-(33) is not needed either: the autopilot's velocity
integrator already cancels the current, in the earth frame, across turns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.core.geometry import MIN_LEG_LENGTH_M, Leg


@dataclass(frozen=True, slots=True)
class PathTarget:
    """Where the vehicle should be and how fast that point moves (local NED, over ground).

    | field | unit | frame |
    |---|---|---|
    | north_m, east_m | m | local NED position of the point on the path |
    | vel_north_m_s, vel_east_m_s | m/s | NED ground velocity of the point |
    | yaw_rad | rad | heading to hold: the leg's direction |
    | speed_m_s | m/s | the profile's speed |
    """

    north_m: float
    east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    yaw_rad: float
    speed_m_s: float


def corner_speed(
    leg_in: Leg | None, leg_out: Leg | None, *, speed_m_s: float, corner_speed_m_s: float
) -> float:
    """The speed at the waypoint between `leg_in` and `leg_out` (None: the path's start or
    end, a corner of `corner_speed_m_s`); never above `speed_m_s`."""
    v_c = min(corner_speed_m_s, speed_m_s)
    if leg_in is None or leg_out is None:
        return v_c
    cos_turn = leg_in.cos_alpha * leg_out.cos_alpha + leg_in.sin_alpha * leg_out.sin_alpha
    return v_c + (speed_m_s - v_c) * max(cos_turn, 0.0)


def _neighbour(legs: tuple[Leg, ...], index: int, step: int) -> Leg | None:
    """The nearest leg of non-zero length before (`step` -1) or after (+1) `index`."""
    i = index + step
    while 0 <= i < len(legs):
        if legs[i].length_m >= MIN_LEG_LENGTH_M:
            return legs[i]
        i += step
    return None


def leg_end_speed(
    legs: tuple[Leg, ...], index: int, *, speed_m_s: float, corner_speed_m_s: float
) -> float:
    """The speed at the end of leg `index` (`corner_speed` with its next leg)."""
    after = _neighbour(legs, index, +1)
    return corner_speed(legs[index], after, speed_m_s=speed_m_s, corner_speed_m_s=corner_speed_m_s)


def profile_speed(
    legs: tuple[Leg, ...],
    index: int,
    along_m: float,
    *,
    speed_m_s: float,
    accel_m_s2: float,
    corner_speed_m_s: float,
    corner_lead_m: float = 0.0,
) -> float:
    """The speed profile's speed at along-track `along_m` of leg `index` (module docstring):
    up from the corner speed at its start, down to the corner speed `corner_lead_m` before
    its end, at `accel_m_s2`; never above `speed_m_s`."""
    leg = legs[index]
    s = min(max(along_m, 0.0), leg.length_m)
    before = _neighbour(legs, index, -1)
    v_in = corner_speed(before, leg, speed_m_s=speed_m_s, corner_speed_m_s=corner_speed_m_s)
    v_out = leg_end_speed(legs, index, speed_m_s=speed_m_s, corner_speed_m_s=corner_speed_m_s)
    return min(
        speed_m_s,
        math.sqrt(v_in * v_in + 2.0 * accel_m_s2 * s),
        math.sqrt(v_out * v_out + 2.0 * accel_m_s2 * max(leg.length_m - corner_lead_m - s, 0.0)),
    )


def path_target(
    legs: tuple[Leg, ...],
    index: int,
    along_m: float,
    *,
    speed_m_s: float,
    accel_m_s2: float,
    corner_speed_m_s: float,
    cross_m: float = 0.0,
    cross_gain_1_s: float = 0.0,
    corner_lead_m: float = 0.0,
) -> PathTarget:
    """The target on leg `index` for a vehicle at along-track position `along_m` on it
    (module docstring). The leg must have non-zero length (the leg manager skips the others).

    Raises ValueError for a zero-length leg or non-positive speed / acceleration.
    """
    leg = legs[index]
    if leg.length_m < MIN_LEG_LENGTH_M:
        raise ValueError(f"leg {index} has zero length")
    if not (speed_m_s > 0.0 and accel_m_s2 > 0.0 and corner_speed_m_s > 0.0):
        raise ValueError(
            f"speed {speed_m_s!r}, acceleration {accel_m_s2!r} and corner speed "
            f"{corner_speed_m_s!r} must be > 0"
        )
    s = min(max(along_m, 0.0), leg.length_m)
    speed = profile_speed(
        legs,
        index,
        s,
        speed_m_s=speed_m_s,
        accel_m_s2=accel_m_s2,
        corner_speed_m_s=corner_speed_m_s,
        corner_lead_m=corner_lead_m,
    )
    across = -cross_gain_1_s * cross_m  # towards the track, along the starboard normal
    return PathTarget(
        north_m=leg.start_north_m + s * leg.cos_alpha,
        east_m=leg.start_east_m + s * leg.sin_alpha,
        vel_north_m_s=speed * leg.cos_alpha - across * leg.sin_alpha,
        vel_east_m_s=speed * leg.sin_alpha + across * leg.cos_alpha,
        yaw_rad=leg.alpha_rad,
        speed_m_s=speed,
    )
