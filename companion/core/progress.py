"""Mission progress: how far there is to go and how long it will take. Pure.

References: docs/MODEL.md §8 (the current triangle, (C2)-(C4)) and §9 (the best speed made
good, SMG*); docs/MAVLINK.md "Mission progress" for what the ground station gets.

Speed made good on a leg of direction alpha, flown at the leg's speed U (its
DO_CHANGE_SPEED, else U_d), in the estimated current V_c:

    SMG = min(a + c_par, SMG*)

where a + c_par is the ground speed along the course the guidance's current triangle asks
for on the line (`crab.current_triangle`, with its steerage floor and its top speed
through the water: U itself when the vehicle can give it, more in a following current
faster than U - floor) and SMG* = sqrt(V^2 - c_x^2) + c_a the best any heading can make
good while holding the line at the top speed V (`feasibility.achievable_speed_made_good`;
-inf when the cross component is V or more). Without a valid estimate, still water
(SMG = U). The triangle is the default setpoint's (`crab_source: current`); the other modes
ask for the same ground speed along the leg, but `path` slows into corners, which this does
not count.

A leg whose SMG is below `min_speed_made_good_m_s` (the feasibility supervisor's own
threshold) cannot be made good: its time is infinite, and so is every time to go that
includes it.

| quantity | definition |
|---|---|
| DTG_LEG (m) | along-track distance to the end of the active leg, max(L_k - s, 0) |
| DTG_MIS (m) | DTG_LEG + the lengths of the legs after it |
| ETA_LEG (s) | DTG_LEG / SMG_k |
| ETA_MIS (s) | ETA_LEG + sum of L_j / SMG_j over the legs after it |
| XTE (m) | the cross-track error y_e (positive to starboard of the leg) |

The current the times are predicted in is the estimate averaged over
`PROGRESS_CURRENT_TAU_S` (`SlowCurrent`): an ETA minutes ahead assumes the current it
will meet is the one measured so far, and must not swing with the estimate's error in a
turn (the water-track estimate neglects the sway through the water there, docs/MODEL.md
§9; on the lawnmower in 0.5 m/s it read up to 0.72 m/s for a few seconds, which moved
ETA_MIS by 20 % on legs against the current, where the top speed binds).

Zero-length legs (`geometry.MIN_LEG_LENGTH_M`, which the waypoint manager skips) take no
time. Nothing here reads a clock: the vehicle's position on the path (leg, along-track,
cross-track) and the estimate arrive as arguments.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.core.crab import current_triangle
from companion.core.current_estimate import CurrentEstimate
from companion.core.feasibility import achievable_speed_made_good
from companion.core.geometry import MIN_LEG_LENGTH_M, Leg
from companion.core.guidance import Path
from companion.core.guidance_params import GuidanceParams

#: Averaging time of the current the progress is predicted in (s; module docstring): long
#: against a turn (about 10 s on a 5 m connecting leg), short against a mission.
PROGRESS_CURRENT_TAU_S = 30.0


class SlowCurrent:
    """The valid estimates averaged: a running mean until it holds `tau_s` of them, then a
    first-order low-pass of time constant `tau_s` (exact for any sample interval). Samples
    without a valid estimate hold it; `current` is None until the first valid one."""

    def __init__(self, tau_s: float = PROGRESS_CURRENT_TAU_S) -> None:
        if not tau_s > 0.0:
            raise ValueError(f"tau_s must be > 0, got {tau_s!r}")
        self.tau_s = tau_s
        self.current: tuple[float, float] | None = None
        self._t_prev_s: float | None = None
        self._held_s = 0.0

    def update(self, t_s: float, estimate: CurrentEstimate) -> tuple[float, float] | None:
        """Take the estimate at vehicle time `t_s`; return the average (north, east; m/s)."""
        if not estimate.valid:
            self._t_prev_s = None  # a gap is not averaged over
            return self.current
        sample = (estimate.north_m_s, estimate.east_m_s)
        if self.current is None or self._t_prev_s is None:
            if self.current is None:
                self.current = sample
            self._t_prev_s = t_s
            return self.current
        dt = max(t_s - self._t_prev_s, 0.0)
        self._t_prev_s = t_s
        self._held_s += dt
        if self._held_s <= 0.0:
            return self.current
        gain = max(1.0 - math.exp(-dt / self.tau_s), dt / self._held_s)
        n, e = self.current
        self.current = (n + gain * (sample[0] - n), e + gain * (sample[1] - e))
        return self.current


@dataclass(frozen=True, slots=True)
class LegEta:
    """One leg's length, the speed it can be made good at, and the time it takes (inf:
    it cannot be made good; module docstring)."""

    length_m: float
    speed_made_good_m_s: float
    time_s: float

    @property
    def feasible(self) -> bool:
        return math.isfinite(self.time_s)


@dataclass(frozen=True, slots=True)
class Progress:
    """The vehicle's progress along its route (module docstring's table). `blocked_leg`:
    the first remaining leg that cannot be made good (None: every one can), whose ETAs are
    inf; `blocked_smg_m_s` its speed made good."""

    leg: int
    dtg_leg_m: float
    dtg_mission_m: float
    eta_leg_s: float
    eta_mission_s: float
    cross_track_m: float
    blocked_leg: int | None = None
    blocked_smg_m_s: float = math.nan


def leg_speed_made_good(
    p: GuidanceParams,
    alpha_rad: float,
    speed_m_s: float,
    current_ne_m_s: tuple[float, float] | None,
) -> float:
    """SMG on a leg of direction `alpha_rad` at `speed_m_s` (module docstring); `p` gives
    the steerage floor and the top speed through the water."""
    if current_ne_m_s is None:
        return speed_m_s
    cur_n, cur_e = current_ne_m_s
    _, along = current_triangle(p, alpha_rad, speed_m_s, cur_n, cur_e)
    if p.water_speed_max_m_s is None:
        return along
    return min(along, achievable_speed_made_good(alpha_rad, cur_n, cur_e, p.water_speed_max_m_s))


def _leg_eta(
    p: GuidanceParams,
    leg: Leg,
    speed_m_s: float | None,
    current_ne_m_s: tuple[float, float] | None,
    min_smg_m_s: float,
    length_m: float,
) -> LegEta:
    """`length_m` of `leg` still to go (the whole leg, or what is left of the active one)."""
    if leg.length_m < MIN_LEG_LENGTH_M:
        return LegEta(length_m, math.nan, 0.0)  # skipped by the waypoint manager
    u = p.speed_m_s if speed_m_s is None else speed_m_s
    smg = leg_speed_made_good(p, leg.alpha_rad, u, current_ne_m_s)
    if length_m <= 0.0:
        return LegEta(0.0, smg, 0.0)  # at its end: nothing left to make good
    time_s = length_m / smg if smg >= min_smg_m_s else math.inf
    return LegEta(length_m, smg, time_s)


def leg_etas(
    p: GuidanceParams,
    path: Path,
    current_ne_m_s: tuple[float, float] | None,
    min_smg_m_s: float,
) -> tuple[LegEta, ...]:
    """Every leg of `path` (leg k from waypoint k to k + 1, at the speed of waypoint k + 1)."""
    return tuple(
        _leg_eta(p, leg, path.speeds_m_s[k + 1], current_ne_m_s, min_smg_m_s, leg.length_m)
        for k, leg in enumerate(path.legs)
    )


def mission_progress(
    p: GuidanceParams,
    path: Path,
    leg: int,
    along_track_m: float,
    cross_track_m: float,
    current_ne_m_s: tuple[float, float] | None,
    min_smg_m_s: float,
) -> Progress:
    """The progress of a vehicle `along_track_m` into leg `leg` of `path` (module
    docstring); a `leg` past the last one is a finished mission (all zero)."""
    legs: Sequence[Leg] = path.legs
    if leg >= len(legs):
        return Progress(leg, 0.0, 0.0, 0.0, 0.0, cross_track_m)
    active = legs[leg]
    dtg_leg = max(active.length_m - along_track_m, 0.0)
    first = _leg_eta(p, active, path.speeds_m_s[leg + 1], current_ne_m_s, min_smg_m_s, dtg_leg)
    dtg_mission = dtg_leg
    eta_mission = first.time_s
    blocked = None if first.feasible else leg
    blocked_smg = first.speed_made_good_m_s
    for k in range(leg + 1, len(legs)):
        eta = _leg_eta(
            p, legs[k], path.speeds_m_s[k + 1], current_ne_m_s, min_smg_m_s, legs[k].length_m
        )
        dtg_mission += eta.length_m
        eta_mission += eta.time_s
        if blocked is None and not eta.feasible:
            blocked, blocked_smg = k, eta.speed_made_good_m_s
    return Progress(
        leg,
        dtg_leg,
        dtg_mission,
        first.time_s,
        eta_mission,
        cross_track_m,
        blocked,
        blocked_smg if blocked is not None else math.nan,
    )
