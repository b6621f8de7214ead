"""One interface for every guidance law: waypoints -> legs -> course -> heading and surge.

References
----------
- The paper: ELOS geometry (22)–(24), SELOS (29)–(30), sideslip compensation (32)–(33),
  speed assignment (16)–(18); §6 for the zeroth waypoint.
- MODEL.md §3 for the formulation implemented (and §6 for the errata).
- Børhaug, Pavlov, Pettersen (2008): integral LOS (ILOS).
- Fossen (2023), "An adaptive line-of-sight (ALOS) guidance law for path following of
  aircraft and marine craft": ALOS.

The step is a pure function of (parameters, path, state, sample): time comes in the
sample, the new state goes out with the output. `Guidance` wraps it for callers that
prefer an object. Nothing here touches a socket, clock or file.

Inputs (`NavSample`):

| field | unit | frame | note |
|---|---|---|---|
| t_s | s | vehicle clock | only differences are used |
| north_m, east_m | m | local NED | position |
| yaw_rad | rad | from north, clockwise | heading psi |
| vel_north_m_s, vel_east_m_s | m/s | NED, over ground | ground velocity (DVL / EKF) |
| water_speed_m_s | m/s | - | through the water (VFR_HUD airspeed), or None: the estimator's |

Outputs (`GuidanceOutput`): course command chi_d, heading command psi_cmd = chi_d - beta
(beta from the estimated current the caller passes, docs/MODEL.md §8 (C2), or
measured, (32)),
surge command u_d (ground surge, paper (18)), and the setpoint ground velocity in NED
(`VelocitySetpoint`: by default the one whose body-x component at psi_cmd is u_d).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

from companion.core.angles import ssa
from companion.core.geometry import MIN_LEG_LENGTH_M, Leg
from companion.core.pathtarget import path_target
from companion.core.radius import (
    course_offset_rad,
    lookahead_from_radius,
    radius_constant,
    radius_exponential,
    radius_linear,
    radius_selos,
    radius_selos_continuous,
    selos_continuous_min_a,
)

#: Longest time step the ILOS / ALOS integrators integrate over at once. A longer gap
#: (telemetry pause) is treated as this long, so their states cannot jump.
MAX_GUIDANCE_DT_S = 0.5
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

    The defaults of `water_speed_max_m_s` and `yaw_time_s` are the paper's Girona 500
    (350 N, 350 N m: 1.43 m/s, sqrt(65 / 350) = 0.431 s), for which (A1) gives the paper's
    R_min = 0.8 m; a scenario derives both from its vehicle file, a companion on another
    vehicle sets them in its configuration.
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
    steerage_speed_m_s: float = 0.2
    first_leg_from: FirstLeg = FirstLeg.VEHICLE
    velocity_setpoint: VelocitySetpoint = VelocitySetpoint.SURGE
    crab_source: CrabSource = CrabSource.CURRENT
    water_speed_max_m_s: float | None = 1.4308
    yaw_time_s: float | None = 0.43095
    radius_yaw_gain: float = 1.856
    path_accel_m_s2: float = 0.5
    path_corner_speed_m_s: float = 0.2
    path_cross_gain_1_s: float = 1.5
    path_corner_lead_m: float = 0.8

    def __post_init__(self) -> None:
        problems = admissibility_problems(self)
        if problems:
            raise ValueError("; ".join(problems))

    def actuator_radius_m(self, speed_m_s: float) -> float:
        """(A1): the radius the yaw authority needs at this speed (0 without a yaw time)."""
        if self.yaw_time_s is None:
            return 0.0
        return self.radius_yaw_gain * speed_m_s * self.yaw_time_s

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
    ):
        if bound is not None and not (math.isfinite(bound) and bound > 0.0):
            problems.append(f"{name} must be a finite number > 0 or null, got {bound!r}")
    for name, gain in (("kappa_m_s", p.kappa_m_s), ("gamma_per_m_s", p.gamma_per_m_s)):
        if gain is not None and not (math.isfinite(gain) and gain >= 0.0):
            problems.append(f"{name} must be a finite number >= 0, got {gain!r}")
    if not (math.isfinite(p.alos_beta_max_rad) and 0.0 < p.alos_beta_max_rad <= 0.5 * math.pi):
        problems.append(f"alos_beta_max_rad must be in (0, pi/2], got {p.alos_beta_max_rad!r}")
    return problems


@dataclass(frozen=True, slots=True)
class Path:
    """The polyline the guidance follows, zeroth waypoint first.

    `acceptance_radii_m[i]` is the circle of acceptance of waypoint i (None: the default of
    `GuidanceParams`); `speeds_m_s[i]` the speed on the leg that ends at waypoint i (None:
    the default). Index 0 (the start) has no radius or speed of its own.
    """

    waypoints_ne_m: tuple[tuple[float, float], ...]
    acceptance_radii_m: tuple[float | None, ...] = ()
    speeds_m_s: tuple[float | None, ...] = ()
    legs: tuple[Leg, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = tuple((float(n), float(e)) for n, e in self.waypoints_ne_m)
        if not pts:
            raise ValueError("a path needs at least one waypoint")
        for n, e in pts:
            if not (math.isfinite(n) and math.isfinite(e)):
                raise ValueError(f"waypoint ({n!r}, {e!r}) is not finite")
        count = len(pts)
        radii = self.acceptance_radii_m or (None,) * count
        speeds = self.speeds_m_s or (None,) * count
        if len(radii) != count or len(speeds) != count:
            raise ValueError("acceptance_radii_m and speeds_m_s need one entry per waypoint")
        for r in radii:
            if r is not None and not (math.isfinite(r) and r > 0.0):
                raise ValueError(f"acceptance radius {r!r} must be > 0")
        for s in speeds:
            if s is not None and not (math.isfinite(s) and s > 0.0):
                raise ValueError(f"leg speed {s!r} must be > 0")
        object.__setattr__(self, "waypoints_ne_m", pts)
        object.__setattr__(self, "acceptance_radii_m", tuple(radii))
        object.__setattr__(self, "speeds_m_s", tuple(speeds))
        object.__setattr__(
            self, "legs", tuple(Leg.between(pts[i], pts[i + 1]) for i in range(count - 1))
        )


def build_path(
    waypoints_ne_m: list[tuple[float, float]] | tuple[tuple[float, float], ...],
    *,
    first_leg_from: FirstLeg,
    vehicle_ne_m: tuple[float, float],
    acceptance_radii_m: tuple[float | None, ...] = (),
    speeds_m_s: tuple[float | None, ...] = (),
) -> Path:
    """The path to follow from the mission's waypoints (MODEL.md §3, ARCHITECTURE.md).

    `VEHICLE`: the engagement position becomes waypoint 0 (the paper's convention);
    `FIRST_WAYPOINT`: the path starts at the first waypoint and needs at least two.
    """
    wps = tuple((float(n), float(e)) for n, e in waypoints_ne_m)
    if not wps:
        raise ValueError("the mission has no waypoints")
    radii = acceptance_radii_m or (None,) * len(wps)
    speeds = speeds_m_s or (None,) * len(wps)
    if first_leg_from is FirstLeg.VEHICLE:
        return Path(
            ((float(vehicle_ne_m[0]), float(vehicle_ne_m[1])), *wps),
            (None, *radii),
            (None, *speeds),
        )
    if len(wps) < 2:
        raise ValueError("first_leg_from: first_waypoint needs at least two waypoints")
    return Path(wps, (None, *radii[1:]), (None, *speeds[1:]))


# PERFORMANCE_NOTE: the per-step records (sample, state and output) are plain (not frozen)
# slots dataclasses, as in current_estimate.py: a frozen one costs about a microsecond more
# to build, and three are built at every guidance step. No function changes a record it is
# given; treat them as values.


@dataclass(slots=True)  # not frozen (PERFORMANCE_NOTE)
class NavSample:
    """One navigation measurement (see the module's table)."""

    t_s: float
    north_m: float
    east_m: float
    yaw_rad: float
    vel_north_m_s: float
    vel_east_m_s: float
    water_speed_m_s: float | None = None


@dataclass(slots=True)  # not frozen (PERFORMANCE_NOTE)
class GuidanceState:
    """Everything the guidance remembers between steps.

    | field | unit | meaning |
    |---|---|---|
    | leg | 1 | active leg index (== number of legs when finished) |
    | t_prev_s | s | time of the previous sample (None before the first) |
    | beta_f_rad | rad | low-pass filtered crab angle |
    | sway_f_m_s | m/s | low-pass filtered ground sway |
    | y_int_s | s | ILOS integral state |
    | beta_hat_rad | rad | ALOS crab-angle estimate |
    | hold_yaw_rad | rad | heading held after the end of the mission |
    """

    leg: int = 0
    t_prev_s: float | None = None
    beta_f_rad: float = 0.0
    sway_f_m_s: float = 0.0
    y_int_s: float = 0.0
    beta_hat_rad: float = 0.0
    hold_yaw_rad: float = 0.0

    def finished(self, path: Path) -> bool:
        return self.leg >= len(path.legs)


@dataclass(slots=True)  # not frozen (PERFORMANCE_NOTE)
class GuidanceOutput:
    """The guidance's answer to one sample (the fields of `/guidance/state`)."""

    t_s: float
    leg: int
    finished: bool
    cross_track_m: float
    along_track_m: float
    radius_m: float
    lookahead_m: float
    course_cmd_rad: float
    sideslip_rad: float
    heading_cmd_rad: float
    surge_cmd_m_s: float
    vel_north_cmd_m_s: float
    vel_east_cmd_m_s: float
    #: Position target in local NED (`velocity_setpoint: path`); NaN: velocity only.
    target_north_m: float = math.nan
    target_east_m: float = math.nan


def skip_leg(state: GuidanceState) -> GuidanceState:
    """Hook of the current-feasibility policy `skip` (companion/core/feasibility.py): give up
    the active leg. The next step follows the next leg (or finishes) with the integrators
    reset, as at any leg change."""
    return replace(state, leg=state.leg + 1, y_int_s=0.0, beta_hat_rad=0.0)


# The enum members the step compares against, bound once (PERFORMANCE_NOTE: in CPython 3.11
# reading a member through its class, `Law.ILOS`, costs about 70 ns, a third of what the
# rest of a comparison costs, and a step made about ten such reads).
_SELOS_CONTINUOUS = Law.SELOS_CONTINUOUS
_LLOS = Law.LLOS
_ILOS = Law.ILOS
_ALOS = Law.ALOS
_CRAB_FROM_CURRENT = CrabSource.CURRENT
_SETPOINT_PATH = VelocitySetpoint.PATH
_SETPOINT_COURSE = VelocitySetpoint.COURSE


def _radius(p: GuidanceParams, abs_y_m: float, actuator_radius_m: float = 0.0) -> float:
    """The ELOS radius for |y_e|, with R_min at least the actuators' radius (A1)."""
    law = p.law
    r_min = max(p.r_min_m, actuator_radius_m)
    if law is _SELOS_CONTINUOUS:
        # (A1) keeps a >= 1 + c/(2 R_min) true: R_min only grows.
        return radius_selos_continuous(abs_y_m, r_min, p.a, p.c)
    if law is Law.SELOS:
        return radius_selos(abs_y_m, r_min, p.a)
    if law is Law.ELOS_LINEAR:
        return radius_linear(abs_y_m, r_min)
    if law is Law.ELOS_EXPONENTIAL:
        return radius_exponential(abs_y_m, r_min, p.d)
    return radius_constant(r_min)


def crab_for_course(
    p: GuidanceParams, course_rad: float, speed_m_s: float, cur_n: float, cur_e: float
) -> float:
    """The crab angle of `current_triangle` (rad)."""
    return current_triangle(p, course_rad, speed_m_s, cur_n, cur_e)[0]


def current_triangle(
    p: GuidanceParams, course_rad: float, speed_m_s: float, cur_n: float, cur_e: float
) -> tuple[float, float]:
    """(C2)-(C3): the crab angle beta = chi - psi that makes good the course chi_d at the
    desired ground speed in the estimated current (the current triangle).

    With c_par, c_perp the current along and across the course, the water velocity needed
    is (U_d - c_par, -c_perp) in course axes, so beta = atan2(c_perp, U_d - c_par). Its
    along-course part is floored at the steerage speed (a current along the course stronger
    than U_d), and when the vehicle's top speed through the water W cannot give it, the
    along-course part is what W leaves after cancelling c_perp: the crab that still holds
    the course, at a lower ground speed.

    Returns (beta rad, the ground speed along the course this gives, a + c_par, m/s).
    """
    cos_c = math.cos(course_rad)
    sin_c = math.sin(course_rad)
    c_par = cur_n * cos_c + cur_e * sin_c
    c_perp = -cur_n * sin_c + cur_e * cos_c
    floor = min(p.steerage_speed_m_s, speed_m_s)
    along = max(speed_m_s - c_par, floor)
    w_max = p.water_speed_max_m_s
    if w_max is not None and along * along + c_perp * c_perp > w_max * w_max:
        along = max(math.sqrt(max(w_max * w_max - c_perp * c_perp, 0.0)), floor)
    return math.atan2(c_perp, along), along + c_par


def _advance_leg(
    path: Path, p: GuidanceParams, leg: int, north_m: float, east_m: float
) -> tuple[int, float, float]:
    """The waypoint manager (MODEL.md §3): skip zero-length legs; end leg k inside the
    circle of acceptance of p_{k+1} (at least the actuators' radius (A1): a slow yaw must
    start its turn earlier), or once past the perpendicular through p_{k+1}
    (a 0.8 m circle is missed in a 1 m/s crossflow).

    Returns (active leg, along-track, cross-track on it); the errors are 0 when finished.
    """
    legs = path.legs
    radii = path.acceptance_radii_m
    while leg < len(legs):
        current = legs[leg]
        if current.length_m < MIN_LEG_LENGTH_M:
            leg += 1
            continue
        radius = radii[leg + 1]
        r_k = p.acceptance_radius_m if radius is None else radius
        if p.velocity_setpoint is _SETPOINT_PATH:
            r_k = 0.0  # the target passes through the waypoint (pathtarget)
        else:
            speed = path.speeds_m_s[leg + 1]
            r_k = max(r_k, p.actuator_radius_m(p.speed_m_s if speed is None else speed))  # (A1)
        dn = north_m - current.end_north_m
        de = east_m - current.end_east_m
        along, cross = current.track_errors(north_m, east_m)
        if dn * dn + de * de <= r_k * r_k or along >= current.length_m:
            leg += 1
            continue
        return leg, along, cross
    return leg, 0.0, 0.0


def guidance_step(
    p: GuidanceParams,
    path: Path,
    state: GuidanceState,
    sample: NavSample,
    current_ned_m_s: tuple[float, float] | None = None,
) -> tuple[GuidanceState, GuidanceOutput]:
    """Advance the guidance by one sample. Pure: same inputs, same outputs.

    `current_ned_m_s` is the estimated current (north, east, flowing towards) at this sample,
    None while there is no valid estimate: `crab_source: current` then uses the measured
    crab angle.

    Raises ValueError for a non-finite sample (the shell must not pass one on).
    """
    t = sample.t_s
    north = sample.north_m
    east = sample.east_m
    yaw = sample.yaw_rad
    vn = sample.vel_north_m_s
    ve = sample.vel_east_m_s
    if not math.isfinite(t + north + east + yaw + vn + ve):
        raise ValueError(f"non-finite navigation sample: {sample!r}")

    first = state.t_prev_s is None
    # Time since the previous sample, never negative (an autopilot restart). The low-pass
    # filters take it whole (exact for any dt: after a long gap they forget stale data);
    # the ILOS / ALOS integrators take at most MAX_GUIDANCE_DT_S of it.
    elapsed = 0.0 if first else max(t - state.t_prev_s, 0.0)  # type: ignore[operator]
    dt = min(elapsed, MAX_GUIDANCE_DT_S)

    # Ground velocity in body axes (MODEL.md §1): u, v over ground.
    cos_yaw = math.cos(yaw)
    sin_yaw = math.sin(yaw)
    u_ground = vn * cos_yaw + ve * sin_yaw
    v_ground = -vn * sin_yaw + ve * cos_yaw

    # Crab angle, paper (32); 0 below the minimum ground speed (beta undefined at rest),
    # ramped in linearly up to twice that speed so that the command has no step there.
    # With the vehicle pushed backwards over ground (a current from ahead stronger than
    # it), atan2(v, u) would approach +-pi and turn the bow around; atan2(v, |u|) keeps
    # the crab in [-pi/2, pi/2] and continuous through u = 0.
    ground_speed = math.hypot(u_ground, v_ground)
    v_min = p.sideslip_min_speed_m_s
    if ground_speed <= v_min:
        beta = 0.0
    else:
        beta = math.atan2(v_ground, abs(u_ground))
        if ground_speed < 2.0 * v_min:
            beta *= (ground_speed - v_min) / v_min
    # First-order low-pass, updated on the circle with ssa (MODEL.md §3); exact for ZOH
    # input, stable for any dt. The first sample initialises the filter.
    if first:
        beta_f = beta
        sway_f = v_ground
    else:
        gain = 1.0 - math.exp(-elapsed / p.sideslip_tau_s)
        beta_f = ssa(state.beta_f_rad + gain * ssa(beta - state.beta_f_rad))
        sway_f = state.sway_f_m_s + gain * (v_ground - state.sway_f_m_s)

    leg_index, along, cross = _advance_leg(path, p, state.leg, north, east)
    legs = path.legs
    if leg_index >= len(legs):
        return _finished(p, path, state, sample, leg_index, beta_f, sway_f, first)

    leg = legs[leg_index]
    if leg_index != state.leg:
        # A new leg starts from a clean integrator: its crab and offset differ.
        y_int = 0.0
        beta_hat = 0.0
    else:
        y_int = state.y_int_s
        beta_hat = state.beta_hat_rad
    alpha = leg.alpha_rad
    law = p.law
    speed = path.speeds_m_s[leg_index + 1]
    speed_cmd = p.speed_m_s if speed is None else speed

    if law is _LLOS:
        lookahead = p.lookahead_m
        radius = math.hypot(lookahead, cross)
        course = ssa(alpha + course_offset_rad(cross, lookahead))
    elif law is _ILOS:
        # Børhaug et al. (2008): chi_d = alpha - atan((y + kappa y_int)/Delta).
        lookahead = p.lookahead_m
        kappa = p.kappa_m_s if p.kappa_m_s is not None else speed_cmd / 4.0
        shifted = cross + kappa * y_int
        course = ssa(alpha - math.atan(shifted / lookahead))
        y_int += dt * lookahead * cross / (lookahead * lookahead + shifted * shifted)
        radius = math.hypot(lookahead, cross)
    elif law is _ALOS:
        # Fossen (2023): psi_d = alpha - beta_hat - atan(y/Delta), beta_hat with projection.
        lookahead = p.lookahead_m
        if p.gamma_per_m_s is not None:
            gamma = p.gamma_per_m_s
        else:
            gamma = speed_cmd / (4.0 * lookahead * lookahead)
        course = ssa(alpha - math.atan(cross / lookahead))
        beta_hat += dt * gamma * lookahead * cross / math.hypot(lookahead, cross)
        bound = p.alos_beta_max_rad
        beta_hat = min(max(beta_hat, -bound), bound)
        radius = math.hypot(lookahead, cross)
    else:
        radius = _radius(p, abs(cross), p.actuator_radius_m(speed_cmd))
        lookahead = lookahead_from_radius(radius, cross)
        course = ssa(alpha + course_offset_rad(cross, lookahead))  # paper (24)

    crab = beta_f
    if law is _ALOS:
        heading = ssa(course - beta_hat)
        surge = speed_cmd
        sway_cmd = 0.0
        sideslip = beta_hat
    elif law is _ILOS:
        heading = course
        surge = speed_cmd
        sway_cmd = 0.0
        sideslip = beta_hat  # position only (Law.uses_ground_velocity)
    else:
        if (
            p.sideslip
            and p.crab_source is _CRAB_FROM_CURRENT
            and current_ned_m_s is not None
            and math.isfinite(current_ned_m_s[0] + current_ned_m_s[1])
        ):
            # (C2)-(C4): the triangle's crab, and its ground velocity (along chi_d) in the
            # commanded heading's axes as the surge and sway commands.
            crab, along_m_s = current_triangle(p, course, speed_cmd, *current_ned_m_s)
            heading = ssa(course - crab)
            surge = along_m_s * math.cos(crab)
            sway_cmd = along_m_s * math.sin(crab)
        else:
            heading = ssa(course - crab) if p.sideslip else course  # paper (33)
            # Paper (16)-(18): u_d = sqrt(U_d^2 - v^2) with the measured ground sway for
            # v_c, floored at steerage speed (MODEL.md §3: spurious drift equilibrium
            # otherwise).
            surge = math.sqrt(max(speed_cmd * speed_cmd - sway_f * sway_f, 0.0))
            sway_cmd = sway_f
        sideslip = crab
    surge = max(surge, min(p.steerage_speed_m_s, speed_cmd))
    target_north = target_east = math.nan
    velocity_setpoint = p.velocity_setpoint
    if velocity_setpoint is _SETPOINT_PATH:
        target = path_target(
            legs,
            leg_index,
            along,
            speed_m_s=speed_cmd,
            accel_m_s2=p.path_accel_m_s2,
            corner_speed_m_s=p.path_corner_speed_m_s,
            cross_m=cross,
            cross_gain_1_s=p.path_cross_gain_1_s,
            corner_lead_m=p.path_corner_lead_m,
        )
        target_north, target_east = target.north_m, target.east_m
        vel_north, vel_east = target.vel_north_m_s, target.vel_east_m_s
        heading = target.yaw_rad
        surge = target.speed_m_s
    elif velocity_setpoint is _SETPOINT_COURSE:
        vel_north = speed_cmd * math.cos(course)
        vel_east = speed_cmd * math.sin(course)
    else:
        # Ground velocity (u_d, v) in the commanded heading's body axes, rotated to NED.
        cos_h = math.cos(heading)
        sin_h = math.sin(heading)
        vel_north = surge * cos_h - sway_cmd * sin_h
        vel_east = surge * sin_h + sway_cmd * cos_h
    # Both records positionally, in field order (PERFORMANCE_NOTE: fifteen keywords cost 0.6
    # µs here, an eighth of the step); each argument is the field named beside it.
    new_state = GuidanceState(
        leg_index,  # leg
        t,  # t_prev_s
        beta_f,  # beta_f_rad
        sway_f,  # sway_f_m_s
        y_int,  # y_int_s
        beta_hat,  # beta_hat_rad
        ssa(yaw),  # hold_yaw_rad
    )
    return new_state, GuidanceOutput(
        t,  # t_s
        leg_index,  # leg
        False,  # finished
        cross,  # cross_track_m
        along,  # along_track_m
        radius,  # radius_m
        lookahead,  # lookahead_m
        course,  # course_cmd_rad
        sideslip,  # sideslip_rad
        heading,  # heading_cmd_rad
        surge,  # surge_cmd_m_s
        vel_north,  # vel_north_cmd_m_s
        vel_east,  # vel_east_cmd_m_s
        target_north,  # target_north_m
        target_east,  # target_east_m
    )


def _finished(
    p: GuidanceParams,
    path: Path,
    state: GuidanceState,
    sample: NavSample,
    leg_index: int,
    beta_f: float,
    sway_f: float,
    first: bool,
) -> tuple[GuidanceState, GuidanceOutput]:
    """End of mission: stop and hold the heading the vehicle had on arrival (`path`: and
    hold the final waypoint's position, which a velocity of zero does not in a current)."""
    just_finished = first or state.leg < leg_index
    hold = ssa(sample.yaw_rad) if just_finished else state.hold_yaw_rad
    if path.legs:
        along, cross = path.legs[-1].track_errors(sample.north_m, sample.east_m)
    else:
        along, cross = 0.0, 0.0
    hold_ne = (math.nan, math.nan)
    if p.velocity_setpoint is VelocitySetpoint.PATH:
        hold_ne = path.waypoints_ne_m[-1]
    new_state = GuidanceState(
        leg=leg_index,
        t_prev_s=sample.t_s,
        beta_f_rad=beta_f,
        sway_f_m_s=sway_f,
        y_int_s=state.y_int_s,
        beta_hat_rad=state.beta_hat_rad,
        hold_yaw_rad=hold,
    )
    return new_state, GuidanceOutput(
        t_s=sample.t_s,
        leg=leg_index,
        finished=True,
        cross_track_m=cross,
        along_track_m=along,
        radius_m=0.0,
        lookahead_m=0.0,
        course_cmd_rad=hold,
        sideslip_rad=beta_f,
        heading_cmd_rad=hold,
        surge_cmd_m_s=0.0,
        vel_north_cmd_m_s=0.0,
        vel_east_cmd_m_s=0.0,
        target_north_m=hold_ne[0],
        target_east_m=hold_ne[1],
    )


class Guidance:
    """Convenience holder of (params, path, state) around `guidance_step`."""

    def __init__(self, params: GuidanceParams, path: Path) -> None:
        self.params = params
        self.path = path
        self.state = GuidanceState()

    def update(
        self, sample: NavSample, current_ned_m_s: tuple[float, float] | None = None
    ) -> GuidanceOutput:
        self.state, out = guidance_step(
            self.params, self.path, self.state, sample, current_ned_m_s
        )
        return out

    @property
    def finished(self) -> bool:
        return self.state.finished(self.path)

    def skip_leg(self) -> None:
        """Give up the active leg (`skip_leg`)."""
        self.state = skip_leg(self.state)
