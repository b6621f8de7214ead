"""How fast the vehicle turns, from its autopilot's parameters and from its own turns. Pure.

The companion sizes three things by the vehicle's yaw (docs/MODEL.md §13.8): the radius
(A2) R_min, R_k >= U_d / r_max + U_d r_max / (2 alpha_max), the speed at a right-angle
corner, and how much slower the measured crab's low-pass runs while turning. Each comes
from the yaw rate r_max and acceleration alpha_max the vehicle reaches in GUIDED:

- ArduSub's parameters: r_max = ATC_RATE_Y_MAX (deg/s; 0: no limit), at most GUIDED's yaw
  slew, 60 deg/s (AUTO_YAW_SLEW_RATE, ArduSub/config.h); alpha_max = ATC_ACCEL_Y_MAX
  (centideg/s^2; 0: no limit).
- The vehicle's own turns (`YawIdentifier`): r_max the plateau of |r| in the latest turns
  that saturate, alpha_max from its rise from 10 % to 90 % of that plateau.

The parameters say what the autopilot asks for; a vehicle whose thrusters cannot give it
(a weak yaw, a heavy payload) turns slower, and the turns it makes say so. The smaller of
the two is used, the vehicle's only when it is clearly smaller (`IDENTIFIED_MARGIN`): a
turn measured at the limit reads a little under it. Without an autopilot limit (not an
ArduSub), (A1)'s yaw time sizes the radius as before and nothing is identified.

`derive_turning` is the rule from (r_max, alpha_max) to the three guidance keys:

- `yaw_rate_max_rad_s` = r_max, `yaw_accel_max_rad_s2` = alpha_max ((A2) above);
- `corner_speed_m_s` = r_max R_min / 2: a 90 deg corner turned at r_max on a circle of half
  R_min, so the turn stays inside the circle of acceptance while the yaw ramps up (0.279 m/s
  at 40 deg/s with R_min = 0.8 m; 0.3 m/s was the measured best, docs/MODEL.md §13.7);
- `sideslip_turn_rate_rad_s` = r_max / 4: the crab's low-pass is 17 times slower at the
  autopilot's full turn rate, 2 times at a quarter of it (10 deg/s at 40 deg/s, the
  value measured on the real firmware, §13.7).
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Final

from companion.core.angles import ssa
from companion.core.crab import current_triangle
from companion.core.geometry import Leg
from companion.core.guidance_params import GuidanceParams

#: GUIDED's yaw target slews at most this fast (ArduSub/config.h AUTO_YAW_SLEW_RATE) [rad/s].
GUIDED_YAW_SLEW_RAD_S: Final = math.radians(60.0)
#: ArduSub's yaw limits, by name, with their units' factor to SI.
ATC_RATE_Y_MAX: Final = "ATC_RATE_Y_MAX"  # deg/s, 0: none
ATC_ACCEL_Y_MAX: Final = "ATC_ACCEL_Y_MAX"  # centideg/s^2, 0: none
#: The vehicle's turn counts when its rate is below this share of the parameter's limit.
IDENTIFIED_MARGIN: Final = 0.85
#: A sample is a saturated turn while the heading error is at least this (rad): GUIDED
#: slews its target at the limit until within 5 deg of the command.
SATURATED_ERROR_RAD: Final = math.radians(15.0)
#: A turn is evidence once saturated this long (s) ...
MIN_TURN_S: Final = 0.6
#: ... its plateau being the largest mean |r| over this window (s) ...
PLATEAU_WINDOW_S: Final = 0.4
#: ... and the estimate the largest plateau of the latest this many turns.
TURNS_KEPT: Final = 3


def autopilot_yaw_limits(
    values: Mapping[str, float], *, is_sub: bool
) -> tuple[float | None, float | None, str]:
    """(r_max rad/s, alpha_max rad/s^2, why) from ArduSub's parameters (module docstring);
    None for no limit. `is_sub`: the autopilot is an ArduSub (FRAME_CONFIG answered), whose
    GUIDED slews the yaw at 60 deg/s at most."""
    rate = values.get(ATC_RATE_Y_MAX)
    accel = values.get(ATC_ACCEL_Y_MAX)
    parts = []
    r_max: float | None = None
    if rate is not None and math.isfinite(rate) and rate > 0.0:
        r_max = math.radians(rate)
        parts.append(f"{ATC_RATE_Y_MAX} {rate:g} deg/s")
    elif rate is not None:
        parts.append(f"{ATC_RATE_Y_MAX} {rate:g} (no limit)")
    if is_sub and (r_max is None or r_max > GUIDED_YAW_SLEW_RAD_S):
        r_max = GUIDED_YAW_SLEW_RAD_S
        parts.append("GUIDED's yaw slew 60 deg/s")
    alpha: float | None = None
    if accel is not None and math.isfinite(accel) and accel > 0.0:
        alpha = math.radians(accel / 100.0)
        parts.append(f"{ATC_ACCEL_Y_MAX} {accel:g} cdeg/s^2")
    return r_max, alpha, ", ".join(parts) if parts else "no yaw limits answered"


@dataclass(frozen=True, slots=True)
class Turning:
    """The guidance keys sized by the yaw (module docstring); None: not limited."""

    yaw_rate_max_rad_s: float | None
    yaw_accel_max_rad_s2: float | None
    corner_speed_m_s: float | None
    sideslip_turn_rate_rad_s: float | None

    def describe(self) -> str:
        def show(value: float | None, scale: float, unit: str) -> str:
            return "none" if value is None else f"{value * scale:.3g} {unit}"

        return (
            f"yaw rate {show(self.yaw_rate_max_rad_s, 180 / math.pi, 'deg/s')}, "
            f"yaw accel {show(self.yaw_accel_max_rad_s2, 180 / math.pi, 'deg/s^2')}, "
            f"corner speed {show(self.corner_speed_m_s, 1.0, 'm/s')}, "
            f"crab turn rate {show(self.sideslip_turn_rate_rad_s, 180 / math.pi, 'deg/s')}"
        )


def derive_turning(
    yaw_rate_max_rad_s: float | None, yaw_accel_max_rad_s2: float | None, *, r_min_m: float
) -> Turning:
    """The three keys from (r_max, alpha_max) (module docstring's rule)."""
    if yaw_rate_max_rad_s is None:
        return Turning(None, yaw_accel_max_rad_s2, None, None)
    return Turning(
        yaw_rate_max_rad_s,
        yaw_accel_max_rad_s2,
        yaw_rate_max_rad_s * r_min_m / 2.0,
        yaw_rate_max_rad_s / 4.0,
    )


def effective_limit(parameter: float | None, identified: float | None) -> float | None:
    """The limit used: the parameter's, or the vehicle's where clearly smaller."""
    if parameter is None:
        return None
    if identified is not None and identified < IDENTIFIED_MARGIN * parameter:
        return identified
    return parameter


@dataclass(slots=True)
class _Turn:
    t0_s: float
    sign: float
    samples: list[tuple[float, float]]  # (t_s, |r| in the turn's direction)


class YawIdentifier:
    """The yaw rate and acceleration the vehicle reaches (module docstring). `observe` each
    navigation sample while steering with the heading commanded then; `rate_rad_s` and
    `accel_rad_s2` are None until a saturated turn has been seen."""

    def __init__(self) -> None:
        self._turn: _Turn | None = None
        self._rates: deque[float] = deque(maxlen=TURNS_KEPT)
        self._accels: deque[float] = deque(maxlen=TURNS_KEPT)
        self.turns = 0

    @property
    def rate_rad_s(self) -> float | None:
        return max(self._rates) if self._rates else None

    @property
    def accel_rad_s2(self) -> float | None:
        return max(self._accels) if self._accels else None

    def observe(
        self, t_s: float, yaw_rad: float, yaw_rate_rad_s: float, heading_cmd_rad: float | None
    ) -> bool:
        """One sample; True when a turn has just ended and changed the estimates."""
        error = None if heading_cmd_rad is None else ssa(heading_cmd_rad - yaw_rad)
        saturated = error is not None and abs(error) >= SATURATED_ERROR_RAD
        sign = math.copysign(1.0, error) if error is not None else 0.0
        turn = self._turn
        changed = False
        if turn is not None and (not saturated or sign != turn.sign):
            self._turn = None
            changed = self._close(turn)
            turn = None
        if saturated:
            if turn is None:
                turn = self._turn = _Turn(t_s, sign, [])
            turn.samples.append((t_s, sign * yaw_rate_rad_s))
        return changed

    def _close(self, turn: _Turn) -> bool:
        """A saturated turn ended: its plateau and rise, if it lasted long enough."""
        samples = turn.samples
        if len(samples) < 3 or samples[-1][0] - turn.t0_s < MIN_TURN_S:
            return False
        plateau = _plateau(samples)
        if not plateau > 0.0:
            return False
        self._rates.append(plateau)
        rise = _rise_time(samples, plateau)
        if rise is not None and rise > 0.0:
            self._accels.append(0.8 * plateau / rise)
        self.turns += 1
        return True


def _plateau(samples: list[tuple[float, float]]) -> float:
    """The largest mean rate over any `PLATEAU_WINDOW_S` of the turn (time-weighted)."""
    best = -math.inf
    start = 0
    for end in range(1, len(samples)):
        while samples[end][0] - samples[start][0] > PLATEAU_WINDOW_S:
            start += 1
        if end - start < 1 or samples[end][0] - samples[start][0] < 0.5 * PLATEAU_WINDOW_S:
            continue
        area = 0.0
        for i in range(start + 1, end + 1):
            dt = samples[i][0] - samples[i - 1][0]
            area += 0.5 * (samples[i][1] + samples[i - 1][1]) * dt
        best = max(best, area / (samples[end][0] - samples[start][0]))
    return best


def _rise_time(samples: list[tuple[float, float]], plateau: float) -> float | None:
    """Time from the rate's first crossing of 10 % of `plateau` to its first of 90 %
    (interpolated between samples); None when the turn began already turning fast."""
    if samples[0][1] >= 0.1 * plateau:
        return None
    t10 = _crossing(samples, 0.1 * plateau)
    t90 = _crossing(samples, 0.9 * plateau)
    if t10 is None or t90 is None:
        return None
    return t90 - t10


def _crossing(samples: list[tuple[float, float]], level: float) -> float | None:
    for (t0, r0), (t1, r1) in itertools.pairwise(samples):
        if r0 < level <= r1:
            return t0 + (t1 - t0) * (level - r0) / (r1 - r0)
    return None


#: Legs closer to straight than this (sin of the angle between them) get no corner lead:
#: the lead divides by sin^2 of it, and a near-straight corner needs no turn to speak of.
MIN_CORNER_SIN: Final = 0.3
#: The lead is at most this share of the leg it shortens.
MAX_LEAD_SHARE: Final = 0.5


def corner_lead_m(
    p: GuidanceParams,
    leg_in: Leg,
    leg_out: Leg,
    speed_in_m_s: float,
    speed_out_m_s: float,
    current_ned_m_s: tuple[float, float],
) -> float:
    """How far before the corner the leg `leg_in` ends so that the turn, drifting with the
    water, ends on `leg_out` (docs/MODEL.md §13.8 "Corners in a current"). Pure.

    The turn from the crab heading of `leg_in` to that of `leg_out` (current triangle
    (C2)-(C3) at each leg's speed) takes T = |dpsi| / r_max + r_max / alpha_max, during which
    the water carries the vehicle D = c T. With u_in, u_out the legs' directions,
    w = u_in - (u_in . u_out) u_out points past `leg_out` (|w| = sin theta); ending `leg_in`
    s = (D . w) / |w|^2 early cancels D's part past `leg_out`. 0 without a yaw rate limit,
    for a drift away from the next leg (the vehicle then reaches it sooner, the circle of
    acceptance stands), or for near-straight corners; at most `MAX_LEAD_SHARE` of `leg_in`.
    """
    rate = p.yaw_rate_max_rad_s
    if rate is None:
        return 0.0
    cur_n, cur_e = current_ned_m_s
    crab_in, _ = current_triangle(p, leg_in.alpha_rad, speed_in_m_s, cur_n, cur_e)
    crab_out, _ = current_triangle(p, leg_out.alpha_rad, speed_out_m_s, cur_n, cur_e)
    turn = abs(ssa((leg_out.alpha_rad - crab_out) - (leg_in.alpha_rad - crab_in)))
    seconds = turn / rate
    if p.yaw_accel_max_rad_s2 is not None:
        seconds += rate / p.yaw_accel_max_rad_s2
    dot = leg_in.cos_alpha * leg_out.cos_alpha + leg_in.sin_alpha * leg_out.sin_alpha
    w_n = leg_in.cos_alpha - dot * leg_out.cos_alpha
    w_e = leg_in.sin_alpha - dot * leg_out.sin_alpha
    sin2 = w_n * w_n + w_e * w_e
    if sin2 < MIN_CORNER_SIN * MIN_CORNER_SIN:
        return 0.0
    past_m = seconds * (cur_n * w_n + cur_e * w_e)
    return min(max(past_m / sin2, 0.0), MAX_LEAD_SHARE * leg_in.length_m)


def drift_allowance_m(
    p: GuidanceParams,
    alpha_rad: float,
    speed_m_s: float,
    cross_m: float,
    yaw_rad: float,
    current_ned_m_s: tuple[float, float],
) -> float:
    """How much of the cross-track error `cross_m` the water will take away while the
    vehicle turns to the leg's crab heading (docs/MODEL.md §13.8): c_across x T_rem, with
    T_rem = |ssa(psi_crab - psi)| / r_max the turn still to make and c_across the current's
    speed across the leg towards it; 0 when the current carries the vehicle away from the
    leg, or without a yaw rate limit. At most |cross_m|. Pure.

    The course law steers by the rest: a vehicle the current is carrying onto the leg
    turns to the leg's heading instead of crossing to it first (which, downstream, takes it
    across the leg at the current's speed plus its own and over it by the turn's drift)."""
    rate = p.yaw_rate_max_rad_s
    if rate is None or cross_m == 0.0:
        return 0.0
    cur_n, cur_e = current_ned_m_s
    across = -cur_n * math.sin(alpha_rad) + cur_e * math.cos(alpha_rad)  # to the right
    if across * cross_m >= 0.0:  # carried away from the leg (or along it)
        return 0.0
    crab, _ = current_triangle(p, alpha_rad, speed_m_s, cur_n, cur_e)
    remaining_s = abs(ssa(alpha_rad - crab - yaw_rad)) / rate
    return min(abs(across) * remaining_s, abs(cross_m))
