"""The guidance law's choice and gains: `GuidanceParams` and the enums it holds.

References
----------
- The paper: SELOS (29)-(30) and its gains a, c, R_min; §6 for the default values.
- MODEL.md §3 for the laws and the admissibility conditions implemented (and §6 for the
  errata), §8 for the crab source and the actuator radius (A1).

Typed, validated once (STYLE.md practice 2, 7): a `GuidanceParams` that exists is admissible.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from companion.core.radius import selos_continuous_min_a

#: Fastest desired ground speed accepted (m/s): far above any underwater vehicle's, low
#: enough that every derived length and time of a run stays finite.
MAX_SPEED_M_S = 20.0


class Law(enum.Enum):
    """Guidance law names, as in ARCHITECTURE.md."""

    SELOS = "selos"  # paper (29)
    SELOS_CONTINUOUS = "selos_continuous"  # paper (30)
    ELOS = "elos"  # constant R
    ELOS_LINEAR = "elos_linear"  # Moreira et al. 2007, corrected (25)
    ELOS_EXPONENTIAL = "elos_exponential"  # Khaled & Chalhoub 2013, corrected (26)-(28)
    LLOS = "llos"  # constant lookahead
    ILOS = "ilos"  # Børhaug et al. 2008
    ALOS = "alos"  # Fossen 2023

    @property
    def uses_ground_velocity(self) -> bool:
        """ELOS family and LLOS feed back the measured crab angle; ILOS/ALOS use position only."""
        return self not in (Law.ILOS, Law.ALOS)


class FirstLeg(enum.Enum):
    """Where the first leg starts (ARCHITECTURE.md, `guidance.first_leg_from`)."""

    VEHICLE = "vehicle"  # engagement position is the zeroth waypoint (paper §6)
    FIRST_WAYPOINT = "first_waypoint"  # join leg wp1 -> wp2 directly (pure path following)


class CrabSource(enum.Enum):
    """Where the heading command's crab angle comes from (docs/MODEL.md §8).

    `current` (default): from the estimated current and the desired course, the current
    triangle (C2)-(C4): it does not depend on the vehicle's instantaneous heading, so it
    closes no fast loop through the slow yaw. The estimate comes from the caller
    (`guidance_step`'s `current_ned_m_s`: companion/core/current_estimate.py, the same
    estimate the operator sees); without a valid one the law falls back to `measured`.
    `measured`: the paper's (32)-(33), the crab angle measured from the ground velocity at
    the vehicle's actual heading, low-pass filtered.
    """

    CURRENT = "current"
    MEASURED = "measured"


class VelocitySetpoint(enum.Enum):
    """How the setpoint's ground velocity is built (MAVLINK.md "Setpoints").

    `surge` (default): the desired ground velocity (u_d, v) in the commanded heading's axes,
    rotated to NED. Its body-x component at psi_cmd is exactly paper (18)'s u_d with the
    steerage floor, which an underactuated vehicle (the Girona 500, or any autopilot that
    maps the velocity's body-x component to surge) tracks; its direction is close to chi_d.
    `course`: U_d along chi_d, MAVLINK.md's recommendation for a fully actuated ArduSub
    vehicle, whose own velocity loop then holds the ground track.
    `path`: for a fully actuated vehicle, a position on the path (the foot of the
    perpendicular on the active leg) with the velocity that moves it along the leg and the
    leg's direction as heading (`companion.core.pathtarget`); the autopilot's position loop
    holds the track. No circle of acceptance: a leg ends at its end.
    """

    SURGE = "surge"
    COURSE = "course"
    PATH = "path"


@dataclass(frozen=True, slots=True)
class GuidanceParams:
    """Guidance law and gains. Defaults are the paper's §6 values (MODEL.md §4).

    | name | unit | meaning |
    |---|---|---|
    | speed_m_s | m/s | desired ground speed U_d (paper (16)) |
    | r_min_m | m | R_min of the ELOS family (constant R for `elos`) |
    | a | 1 | SELOS slope outside R_min, paper (29)–(30) |
    | c | m | sigmoid width of paper (30) (slope 1/c) |
    | d | 1/m | decay rate d of the exponential scheme |
    | lookahead_m | m | constant Delta of LLOS / ILOS / ALOS |
    | kappa_m_s | m/s | ILOS integral gain (None: U_d / 4, MODEL.md §3) |
    | gamma_per_m_s | 1/(m s) | ALOS adaptation gain (None: U_d / (4 Delta^2)) |
    | alos_beta_max_rad | rad | ALOS projection bound on beta_hat |
    | acceptance_radius_m | m | default circle of acceptance R_k |
    | sideslip | bool | crab-angle feedback, paper (33) (ELOS family, LLOS) |
    | sideslip_tau_s | s | low-pass time constant of beta (MODEL.md §3) |
    | sideslip_min_speed_m_s | m/s | below this ground speed beta is 0; full from twice it |
    | sideslip_turn_rate_rad_s | rad/s | at yaw rate r beta's tau grows 1 + (r / this)^2 times |
    | steerage_speed_m_s | m/s | floor of the surge command (MODEL.md §3) |
    | velocity_setpoint | - | `surge`, `course` or `path` (`VelocitySetpoint`) |
    | path_accel_m_s2 | m/s^2 | `path`: acceleration of the speed profile into / out of corners |
    | path_corner_speed_m_s | m/s | `path`: speed at a right-angle corner, path start and end |
    | path_cross_gain_1_s | 1/s | `path`: extra velocity towards the track per m off it |
    | path_corner_lead_m | m | `path`: the braking for a corner ends this far before it |
    | crab_source | - | `current` or `measured` (`CrabSource`) |
    | water_speed_max_m_s | m/s | the vehicle's top speed through the water (None: unbounded) |
    | yaw_time_s | s | the vehicle's yaw time sqrt(m33 / tau_N_max) (None: no scaling) |
    | radius_yaw_gain | 1 | R_min and R_k are at least this x U_d x yaw_time_s (A1) |
    | yaw_rate_max_rad_s | rad/s | the autopilot's yaw rate limit (None: none); (A2) |
    | yaw_accel_max_rad_s2 | rad/s^2 | the autopilot's yaw acceleration limit (None: none); (A2) |
    | corner_speed_m_s | m/s | `surge`, `course`: speed at a right-angle corner (None: U_d) |

    The defaults of `water_speed_max_m_s` and `yaw_time_s` are the paper's Girona 500
    (350 N, 350 N m: 1.43 m/s, sqrt(65 / 350) = 0.431 s), for which (A1) gives the paper's
    R_min = 0.8 m; a scenario derives both from its vehicle file, a companion on another
    vehicle sets them in its configuration. (A2): R_min and R_k are at least the turn radius
    U_d / yaw_rate_max_rad_s, for an autopilot that limits the yaw rate below what the
    vehicle could turn at (ArduSub's ATC_RATE_Y_MAX, GUIDED's 60 deg/s slew), plus, with
    `yaw_accel_max_rad_s2` (ATC_ACCEL_Y_MAX), the U_d r_max / (2 alpha_max) the vehicle runs
    on while its yaw rate ramps up (MODEL.md §13.8). With no configuration they come from the
    autopilot (companion/core/turning.py).
    `corner_speed_m_s`: in `surge` and `course` the desired ground speed follows `path`'s
    profile (companion/core/pathtarget.py: down to the corner's speed at `path_accel_m_s2`
    by the circle of acceptance, up again after it), and (A1)/(A2) take the corner's speed
    for the circle of acceptance: a vehicle whose autopilot turns it slowly turns slowly
    moving, not wide (MODEL.md §13.7).
    """

    law: Law = Law.SELOS_CONTINUOUS
    speed_m_s: float = 1.0
    r_min_m: float = 0.8
    a: float = 1.001
    c: float = 0.001
    d: float = 0.05
    lookahead_m: float = 2.0
    kappa_m_s: float | None = None
    gamma_per_m_s: float | None = None
    alos_beta_max_rad: float = math.radians(60.0)
    acceptance_radius_m: float = 0.8
    sideslip: bool = True
    sideslip_tau_s: float = 1.0
    sideslip_min_speed_m_s: float = 0.05
    sideslip_turn_rate_rad_s: float | None = None
    steerage_speed_m_s: float = 0.2
    first_leg_from: FirstLeg = FirstLeg.VEHICLE
    velocity_setpoint: VelocitySetpoint = VelocitySetpoint.SURGE
    crab_source: CrabSource = CrabSource.CURRENT
    water_speed_max_m_s: float | None = 1.4308
    yaw_time_s: float | None = 0.43095
    radius_yaw_gain: float = 1.856
    yaw_rate_max_rad_s: float | None = None
    yaw_accel_max_rad_s2: float | None = None
    corner_speed_m_s: float | None = None
    path_accel_m_s2: float = 0.5
    path_corner_speed_m_s: float = 0.2
    path_cross_gain_1_s: float = 1.5
    path_corner_lead_m: float = 0.8

    def __post_init__(self) -> None:
        problems = admissibility_problems(self)
        if problems:
            raise ValueError("; ".join(problems))

    def actuator_radius_m(self, speed_m_s: float) -> float:
        """The radius the yaw needs at this speed: (A1) from the yaw authority (0 without a
        yaw time) and (A2) the turn radius at the autopilot's yaw rate limit (0 without one),
        the larger (MODEL.md §8, §13.7)."""
        radius = 0.0
        if self.yaw_time_s is not None:
            radius = self.radius_yaw_gain * speed_m_s * self.yaw_time_s
        rate = self.yaw_rate_max_rad_s
        if rate is not None:
            turn = speed_m_s / rate
            if self.yaw_accel_max_rad_s2 is not None:
                turn += speed_m_s * rate / (2.0 * self.yaw_accel_max_rad_s2)  # the ramp's run
            radius = max(radius, turn)
        return radius

    @property
    def sideslip_feedback(self) -> bool:
        """Whether the heading command subtracts the measured crab angle."""
        return self.sideslip and self.law.uses_ground_velocity


def admissibility_problems(p: GuidanceParams) -> list[str]:
    """Every violated gain condition, each naming the gains (empty when admissible)."""
    problems: list[str] = []
    positive = {
        "speed_m_s": p.speed_m_s,
        "r_min_m": p.r_min_m,
        "c": p.c,
        "d": p.d,
        "lookahead_m": p.lookahead_m,
        "acceptance_radius_m": p.acceptance_radius_m,
        "sideslip_tau_s": p.sideslip_tau_s,
        "path_accel_m_s2": p.path_accel_m_s2,
        "path_corner_speed_m_s": p.path_corner_speed_m_s,
    }
    for name, value in positive.items():
        if not (math.isfinite(value) and value > 0.0):
            problems.append(f"{name} must be a finite number > 0, got {value!r}")
    if math.isfinite(p.speed_m_s) and p.speed_m_s > MAX_SPEED_M_S:
        problems.append(f"speed_m_s must be at most {MAX_SPEED_M_S:g} m/s, got {p.speed_m_s!r}")
    for name, value in {
        "sideslip_min_speed_m_s": p.sideslip_min_speed_m_s,
        "steerage_speed_m_s": p.steerage_speed_m_s,
        "radius_yaw_gain": p.radius_yaw_gain,
        "path_cross_gain_1_s": p.path_cross_gain_1_s,
        "path_corner_lead_m": p.path_corner_lead_m,
    }.items():
        if not (math.isfinite(value) and value >= 0.0):
            problems.append(f"{name} must be a finite number >= 0, got {value!r}")
    if not (math.isfinite(p.a) and p.a >= 1.0):
        problems.append(f"a must be >= 1 (paper (29): R >= |y_e|), got {p.a!r}")
    elif p.law is Law.SELOS_CONTINUOUS and p.r_min_m > 0 and p.c > 0:
        a_min = selos_continuous_min_a(p.r_min_m, p.c)
        if p.a < a_min:
            problems.append(
                f"selos_continuous gains a={p.a:g}, c={p.c:g}, r_min_m={p.r_min_m:g} "
                f"give R < |y_e| beyond R_min: need a >= 1 + c/(2 R_min) = {a_min:.6g} "
                "(MODEL.md §3)"
            )
    if p.law is Law.ELOS_EXPONENTIAL and p.d > 0 and p.r_min_m > 0 and p.d * p.r_min_m > 100.0:
        problems.append(
            f"elos_exponential gains d={p.d:g}, r_min_m={p.r_min_m:g}: d * R_min must be <= 100"
        )
    for name, bound in (
        ("water_speed_max_m_s", p.water_speed_max_m_s),
        ("yaw_time_s", p.yaw_time_s),
        ("yaw_rate_max_rad_s", p.yaw_rate_max_rad_s),
        ("yaw_accel_max_rad_s2", p.yaw_accel_max_rad_s2),
        ("corner_speed_m_s", p.corner_speed_m_s),
        ("sideslip_turn_rate_rad_s", p.sideslip_turn_rate_rad_s),
    ):
        if bound is not None and not (math.isfinite(bound) and bound > 0.0):
            problems.append(f"{name} must be a finite number > 0 or null, got {bound!r}")
    for name, gain in (("kappa_m_s", p.kappa_m_s), ("gamma_per_m_s", p.gamma_per_m_s)):
        if gain is not None and not (math.isfinite(gain) and gain >= 0.0):
            problems.append(f"{name} must be a finite number >= 0, got {gain!r}")
    if not (math.isfinite(p.alos_beta_max_rad) and 0.0 < p.alos_beta_max_rad <= 0.5 * math.pi):
        problems.append(f"alos_beta_max_rad must be in (0, pi/2], got {p.alos_beta_max_rad!r}")
    return problems
