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
sample, the new state goes out with the output. The parameters (`GuidanceParams`, the law
and its gains) are companion/core/guidance_params.py's; the crab angle, measured or from the
current, companion/core/crab.py's. `Guidance` wraps it for callers that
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

import math
from dataclasses import dataclass, field, replace

from companion.core.angles import ssa
from companion.core.crab import current_triangle, measured_crab
from companion.core.geometry import MIN_LEG_LENGTH_M, Leg
from companion.core.guidance_params import (
    CrabSource,
    FirstLeg,
    GuidanceParams,
    Law,
    VelocitySetpoint,
)
from companion.core.pathtarget import leg_end_speed, path_target, profile_speed
from companion.core.radius import (
    course_offset_rad,
    lookahead_from_radius,
    radius_constant,
    radius_exponential,
    radius_linear,
    radius_selos,
    radius_selos_continuous,
)
from companion.core.turning import corner_lead_m, drift_allowance_m

#: Longest time step the ILOS / ALOS integrators integrate over at once. A longer gap
#: (telemetry pause) is treated as this long, so their states cannot jump.
MAX_GUIDANCE_DT_S = 0.5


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
    | hold_yaw_rad | rad | the previous sample's heading; after the end, the heading held |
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


def _acceptance_radius(path: Path, p: GuidanceParams, leg: int) -> float:
    """The circle of acceptance of leg `leg`'s end: R_k, at least (A1)/(A2)'s radius at the
    leg's speed (with `corner_speed_m_s`: at the corner's speed); 0 for `path`."""
    if p.velocity_setpoint is _SETPOINT_PATH:
        return 0.0  # the target passes through the waypoint (pathtarget)
    radius = path.acceptance_radii_m[leg + 1]
    r_k = p.acceptance_radius_m if radius is None else radius
    speed = path.speeds_m_s[leg + 1]
    speed_m_s = p.speed_m_s if speed is None else speed
    if p.corner_speed_m_s is not None:
        speed_m_s = leg_end_speed(
            path.legs, leg, speed_m_s=speed_m_s, corner_speed_m_s=p.corner_speed_m_s
        )
    return max(r_k, p.actuator_radius_m(speed_m_s))  # (A1), (A2)


def _corner_lead(
    path: Path, p: GuidanceParams, leg: int, current_ned_m_s: tuple[float, float] | None
) -> float:
    """How far before its end leg `leg` ends so that the turn, carried by the current,
    ends on the next leg (`corner_lead_m`, docs/MODEL.md §13.8); 0 without a yaw rate limit,
    a current estimate, a next leg, or for `path`."""
    if (
        current_ned_m_s is None
        or p.yaw_rate_max_rad_s is None
        or p.velocity_setpoint is _SETPOINT_PATH
        or not math.isfinite(current_ned_m_s[0] + current_ned_m_s[1])
    ):
        return 0.0
    legs = path.legs
    after = next((g for g in legs[leg + 1 :] if g.length_m >= MIN_LEG_LENGTH_M), None)
    if after is None:
        return 0.0
    speed = path.speeds_m_s[leg + 1]
    speed_m_s = p.speed_m_s if speed is None else speed
    if p.corner_speed_m_s is not None:
        speed_m_s = leg_end_speed(
            legs, leg, speed_m_s=speed_m_s, corner_speed_m_s=p.corner_speed_m_s
        )
    return corner_lead_m(p, legs[leg], after, speed_m_s, speed_m_s, current_ned_m_s)


def _steered_cross(
    p: GuidanceParams,
    alpha_rad: float,
    speed_m_s: float,
    cross_m: float,
    yaw_rad: float,
    current_ned_m_s: tuple[float, float] | None,
) -> float:
    """The cross-track error the course law steers by: what the current takes away while
    the vehicle turns to the leg's crab heading is not steered for (`drift_allowance_m`,
    docs/MODEL.md §13.8); all of it without a yaw rate limit or a current, or for `path`."""
    if (
        current_ned_m_s is None
        or p.yaw_rate_max_rad_s is None
        or p.velocity_setpoint is _SETPOINT_PATH
        or not math.isfinite(current_ned_m_s[0] + current_ned_m_s[1])
    ):
        return cross_m
    allowance = drift_allowance_m(p, alpha_rad, speed_m_s, cross_m, yaw_rad, current_ned_m_s)
    return cross_m - math.copysign(allowance, cross_m)


def _advance_leg(
    path: Path,
    p: GuidanceParams,
    leg: int,
    north_m: float,
    east_m: float,
    current_ned_m_s: tuple[float, float] | None = None,
) -> tuple[int, float, float, float]:
    """The waypoint manager (MODEL.md §3): skip zero-length legs; end leg k inside the
    circle of acceptance of p_{k+1} (at least the actuators' radius (A1): a slow yaw must
    start its turn earlier), or once past the perpendicular through p_{k+1}
    (a 0.8 m circle is missed in a 1 m/s crossflow), moved back by the corner's lead in a
    current for an autopilot that limits the yaw rate (`_corner_lead`).

    Returns (active leg, along-track, cross-track on it, its circle of acceptance); the
    errors and the circle are 0 when finished.
    """
    legs = path.legs
    while leg < len(legs):
        current = legs[leg]
        if current.length_m < MIN_LEG_LENGTH_M:
            leg += 1
            continue
        r_k = _acceptance_radius(path, p, leg)
        dn = north_m - current.end_north_m
        de = east_m - current.end_east_m
        along, cross = current.track_errors(north_m, east_m)
        end_m = current.length_m - _corner_lead(path, p, leg, current_ned_m_s)
        if dn * dn + de * de <= r_k * r_k or along >= end_m:
            leg += 1
            continue
        return leg, along, cross, r_k
    return leg, 0.0, 0.0, 0.0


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

    The stages, each a function: the measured crab angle (`measured_crab`), the waypoint
    manager (`_advance_leg`), the course law (`_course`), the heading and surge commands
    (`_heading_and_surge`) and the setpoint's velocity (`_setpoint_velocity`). They take
    and return plain floats, positionally (PERFORMANCE_NOTE: the four calls cost about a
    tenth of the step, measured by `python -m sim_bridge.lab.bench --only compute`).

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
    # filters take it whole; the ILOS / ALOS integrators take at most MAX_GUIDANCE_DT_S.
    elapsed = 0.0 if first else max(t - state.t_prev_s, 0.0)  # type: ignore[operator]
    beta_f, sway_f = measured_crab(
        p, state.beta_f_rad, state.sway_f_m_s, first, elapsed, yaw, vn, ve, state.hold_yaw_rad
    )

    leg_index, along, cross, r_k = _advance_leg(path, p, state.leg, north, east, current_ned_m_s)
    legs = path.legs
    if leg_index >= len(legs):
        return _finished(p, path, state, sample, leg_index, beta_f, sway_f, first)

    if leg_index != state.leg:
        # A new leg starts from a clean integrator: its crab and offset differ.
        y_int = 0.0
        beta_hat = 0.0
    else:
        y_int = state.y_int_s
        beta_hat = state.beta_hat_rad
    speed = path.speeds_m_s[leg_index + 1]
    speed_cmd = p.speed_m_s if speed is None else speed
    corner_speed = p.corner_speed_m_s if p.velocity_setpoint is not _SETPOINT_PATH else None
    if corner_speed is not None:
        # slow into the corner, by its circle of acceptance less the autopilot's lag
        # (path_corner_lead_m), and out of it again
        speed_cmd = profile_speed(
            legs,
            leg_index,
            along,
            speed_m_s=speed_cmd,
            accel_m_s2=p.path_accel_m_s2,
            corner_speed_m_s=corner_speed,
            corner_lead_m=r_k + p.path_corner_lead_m,
        )
    dt = min(elapsed, MAX_GUIDANCE_DT_S)
    steer_cross = _steered_cross(
        p, legs[leg_index].alpha_rad, speed_cmd, cross, yaw, current_ned_m_s
    )
    course, radius, lookahead, y_int, beta_hat = _course(
        p, legs[leg_index].alpha_rad, steer_cross, speed_cmd, dt, y_int, beta_hat
    )
    heading, surge, sway_cmd, sideslip = _heading_and_surge(
        p, course, speed_cmd, beta_f, sway_f, beta_hat, current_ned_m_s
    )
    if corner_speed is not None:
        # and turn before speeding up: above the corner speed only as far as the bow points
        # where it is told, v_c + (U - v_c) max(cos(psi_cmd - psi), 0)
        v_c = min(corner_speed, speed_cmd)
        capped = v_c + (speed_cmd - v_c) * max(math.cos(heading - yaw), 0.0)
        if capped < speed_cmd:
            speed_cmd = capped
            heading, surge, sway_cmd, sideslip = _heading_and_surge(
                p, course, speed_cmd, beta_f, sway_f, beta_hat, current_ned_m_s
            )
    heading, surge, vel_north, vel_east, target_north, target_east = _setpoint_velocity(
        p, legs, leg_index, along, cross, speed_cmd, course, heading, surge, sway_cmd
    )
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


def _course(
    p: GuidanceParams,
    alpha: float,
    cross: float,
    speed_cmd: float,
    dt: float,
    y_int: float,
    beta_hat: float,
) -> tuple[float, float, float, float, float]:
    """The course law on a leg of path angle `alpha` at cross-track `cross`: ELOS family
    (paper (24)), LLOS, ILOS or ALOS, whose integrators advance by `dt`.

    Returns (course chi_d, radius R, lookahead Delta, ILOS y_int, ALOS beta_hat)."""
    law = p.law
    if law is _LLOS:
        lookahead = p.lookahead_m
        return (
            ssa(alpha + course_offset_rad(cross, lookahead)),
            math.hypot(lookahead, cross),
            lookahead,
            y_int,
            beta_hat,
        )
    if law is _ILOS:
        # Børhaug et al. (2008): chi_d = alpha - atan((y + kappa y_int)/Delta).
        lookahead = p.lookahead_m
        kappa = p.kappa_m_s if p.kappa_m_s is not None else speed_cmd / 4.0
        shifted = cross + kappa * y_int
        course = ssa(alpha - math.atan(shifted / lookahead))
        y_int += dt * lookahead * cross / (lookahead * lookahead + shifted * shifted)
        return course, math.hypot(lookahead, cross), lookahead, y_int, beta_hat
    if law is _ALOS:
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
        return course, math.hypot(lookahead, cross), lookahead, y_int, beta_hat
    radius = _radius(p, abs(cross), p.actuator_radius_m(speed_cmd))
    lookahead = lookahead_from_radius(radius, cross)
    course = ssa(alpha + course_offset_rad(cross, lookahead))  # paper (24)
    return course, radius, lookahead, y_int, beta_hat


def _heading_and_surge(
    p: GuidanceParams,
    course: float,
    speed_cmd: float,
    beta_f: float,
    sway_f: float,
    beta_hat: float,
    current_ned_m_s: tuple[float, float] | None,
) -> tuple[float, float, float, float]:
    """The heading, surge and sway commands for the course chi_d: the crab angle taken off
    the course (ALOS: its estimate; ILOS: none; the others: from the current (C2)-(C4) or
    measured (33)), the surge by (16)-(18), floored at the steerage speed.

    Returns (heading psi_cmd, surge u_d, sway v, the sideslip the output reports)."""
    law = p.law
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
    elif (
        p.sideslip
        and p.crab_source is _CRAB_FROM_CURRENT
        and current_ned_m_s is not None
        and math.isfinite(current_ned_m_s[0] + current_ned_m_s[1])
    ):
        # (C2)-(C4): the triangle's crab, and its ground velocity (along chi_d) in the
        # commanded heading's axes as the surge and sway commands.
        sideslip, along_m_s = current_triangle(p, course, speed_cmd, *current_ned_m_s)
        heading = ssa(course - sideslip)
        surge = along_m_s * math.cos(sideslip)
        sway_cmd = along_m_s * math.sin(sideslip)
    else:
        sideslip = beta_f
        heading = ssa(course - beta_f) if p.sideslip else course  # paper (33)
        # Paper (16)-(18): u_d = sqrt(U_d^2 - v^2) with the measured ground sway for v_c,
        # floored at steerage speed (MODEL.md §3: spurious drift equilibrium otherwise).
        surge = math.sqrt(max(speed_cmd * speed_cmd - sway_f * sway_f, 0.0))
        sway_cmd = sway_f
    return heading, max(surge, min(p.steerage_speed_m_s, speed_cmd)), sway_cmd, sideslip


def _setpoint_velocity(
    p: GuidanceParams,
    legs: tuple[Leg, ...],
    leg_index: int,
    along: float,
    cross: float,
    speed_cmd: float,
    course: float,
    heading: float,
    surge: float,
    sway_cmd: float,
) -> tuple[float, float, float, float, float, float]:
    """The setpoint's ground velocity in NED (`VelocitySetpoint`); `path` also moves the
    heading, the surge and the position target to the path target's (pathtarget).

    Returns (heading, surge, vel north, vel east, target north, target east: NaN without)."""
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
        return (
            target.yaw_rad,
            target.speed_m_s,
            target.vel_north_m_s,
            target.vel_east_m_s,
            target.north_m,
            target.east_m,
        )
    if velocity_setpoint is _SETPOINT_COURSE:
        vel_north = speed_cmd * math.cos(course)
        vel_east = speed_cmd * math.sin(course)
    else:
        # Ground velocity (u_d, v) in the commanded heading's body axes, rotated to NED.
        cos_h = math.cos(heading)
        sin_h = math.sin(heading)
        vel_north = surge * cos_h - sway_cmd * sin_h
        vel_east = surge * sin_h + sway_cmd * cos_h
    return heading, surge, vel_north, vel_east, math.nan, math.nan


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
        self.state, out = guidance_step(self.params, self.path, self.state, sample, current_ned_m_s)
        return out

    @property
    def finished(self) -> bool:
        return self.state.finished(self.path)

    def skip_leg(self) -> None:
        """Give up the active leg (`skip_leg`)."""
        self.state = skip_leg(self.state)
