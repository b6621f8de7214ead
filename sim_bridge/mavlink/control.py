"""GUIDED setpoints and AUTO missions, mapped onto the underactuated vehicle. Pure.

The vehicle has a surge controller and a heading controller (MODEL.md §4), so every target
ends as a `plant.Setpoint`: a ground velocity whose body-x component at the current heading
is the surge target, and a heading target (MAVLINK.md "Setpoints").

GUIDED, SET_POSITION_TARGET_LOCAL_NED (ArduSub `handle_set_position_target_local_ned`):

| type_mask groups used | target | after GUID_TIMEOUT |
|---|---|---|
| velocity | velocity | velocity 0, heading held |
| position | position: P-control towards it at up to WPNAV_SPEED, 0 inside WPNAV_RADIUS | (none) |
| position + velocity | moving position (no dead zone) plus the velocity | position hold |
| neither | dropped | |
| acceleration not ignored | dropped (ArduSub's three branches each need `acc_ignore`) | |

Any bit of a group set ignores the whole group (x/y/z are one group, likewise vx/vy/vz);
accelerations are never used. Frames: LOCAL_NED (absolute from the EKF origin),
LOCAL_OFFSET_NED (offset from the vehicle, not rotated), BODY_NED and BODY_OFFSET_NED
(offset and velocity rotated by the heading at arrival); others are dropped. Yaw is
absolute except in BODY_OFFSET_NED (relative to the heading at arrival, ArduCopter's
reading). Yaw semantics: yaw only = turn to it; yaw + yaw_rate = turn to it at most at that
rate; yaw_rate only = spin (ArduSub's velocity timeout zeroes only the velocity, so the spin
goes on; `guided_vel_control_run`); neither = hold the heading at arrival for
velocity targets, and point at the target for position targets (an underactuated vehicle
cannot reach a position it does not point at; ArduCopter's default yaw for waypoints).

Depth (docs/MODEL.md §10), z and vz in every accepted mask, down positive: a position target's
z is the depth to reach (LOCAL_NED: absolute, the other frames: an offset from the vehicle's
depth; never above the surface), at up to WPNAV_SPEED_UP / WPNAV_SPEED_DN; a velocity
target's vz moves a depth target (`sim_bridge.sim.heave.DepthTarget`, ArduSub's
`input_vel_accel_z`), so vz = 0 holds the depth; position + velocity moves the depth with vz
like the horizontal target. After GUID_TIMEOUT vz is zeroed: the depth is held.

SET_ATTITUDE_TARGET: accepted only with the attitude and throttle ignore bits clear; the
quaternion's yaw is the heading target, surge 0, and `thrust` is a climb rate as ArduSub
reads it: 0.5 none, 1 climb at WPNAV_SPEED_UP, 0 descend at WPNAV_SPEED_DN. After
GUID_ATT_TIMEOUT roll, pitch and climb rate are zeroed and the target yaw is kept, as
ArduSub's `guided_angle_control_run` does.

AUTO: the mission's NAV_WAYPOINTs (global frames; lat/lon 0 = "here", resolved to the
previous waypoint) are followed with constant-lookahead LOS and no current compensation
(`companion.core.guidance`, law LLOS, sideslip off: "the autopilot alone"), WPNAV_RADIUS as
acceptance radius and WPNAV_SPEED (or DO_CHANGE_SPEED) as speed. Other navigation commands
are skipped with a warning. The depth target moves along each leg from the previous
waypoint's depth to the next one's, linearly in the along-track distance (ArduSub's wpnav
target moves along the 3-D segment), with its rate as feed-forward; waypoint depths come from
the item's altitude and frame (`companion.missions.model.item_depth_m`), clipped at the surface.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Final

from companion.core.angles import ssa
from companion.core.depth import (
    DEFAULT_SPEED_DOWN_M_S,
    DEFAULT_SPEED_UP_M_S,
    DepthProfile,
    along_speed,
)
from companion.core.guidance import Guidance, GuidanceOutput, NavSample, build_path
from companion.core.guidance_params import FirstLeg, GuidanceParams, Law
from companion.missions.geodesy import ned_from_geodetic
from companion.missions.model import (
    GLOBAL_FRAMES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_BODY_NED,
    MAV_FRAME_BODY_OFFSET_NED,
    MAV_FRAME_LOCAL_NED,
    MAV_FRAME_LOCAL_OFFSET_NED,
    Mission,
    describe_command,
    item_depth_m,
)
from sim_bridge.mavlink.types import AttitudeTarget, PositionTarget
from sim_bridge.sim.heave import DepthTarget
from sim_bridge.sim.plant import NO_THRUST, Setpoint

SETPOINT_FRAMES: Final = frozenset(
    {MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_OFFSET_NED, MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED}
)

#: POSITION_TARGET_TYPEMASK bits (common.xml).
MASK_POSITION: Final = 0b000_000_111
MASK_VELOCITY: Final = 0b000_111_000
MASK_ACCELERATION: Final = 0b111_000_000
MASK_YAW_IGNORE: Final = 1 << 10
MASK_YAW_RATE_IGNORE: Final = 1 << 11
#: ATTITUDE_TARGET_TYPEMASK bits.
ATT_MASK_THROTTLE_IGNORE: Final = 1 << 6
ATT_MASK_ATTITUDE_IGNORE: Final = 1 << 7

#: Position-hold P gain (1/s): 1 m off -> 0.5 m/s towards the target, capped at WPNAV_SPEED.
POSITION_GAIN_1_S: Final = 0.5
#: Smallest quaternion norm taken as a rotation.
MIN_QUATERNION_NORM: Final = 1e-6
#: DO_CHANGE_SPEED speed types (param1) for climb / descent, not horizontal speed.
CLIMB_DESCENT_SPEED_TYPES: Final = frozenset({2.0, 3.0})
#: Fastest speed AUTO takes from DO_CHANGE_SPEED (m/s), as WPNAV_SPEED's upper limit.
MAX_AUTO_SPEED_M_S: Final = 5.0


class DropReason(enum.Enum):
    """Why a setpoint was not used (counted and reported by the vehicle; short for STATUSTEXT)."""

    NOT_GUIDED = "not in GUIDED"
    BAD_FRAME = "bad frame"
    BAD_MASK = "no pos/vel in mask"
    ACCELERATION = "accel not ignored"
    BAD_ATTITUDE_MASK = "att/thrust ignored"
    NON_FINITE = "non-finite"
    BAD_QUATERNION = "zero quaternion"
    UNSUPPORTED = "unsupported message"


class TargetKind(enum.Enum):
    VELOCITY = "velocity"
    POSITION = "position"
    POSITION_VELOCITY = "position+velocity"
    ATTITUDE = "attitude"


class YawMode(enum.Enum):
    HOLD = "hold"  # the heading at arrival
    ABSOLUTE = "absolute"  # turn to yaw_rad
    RATE_LIMITED = "rate_limited"  # turn to yaw_rad at |yaw_rate| at most
    RATE = "rate"  # spin at yaw_rate
    TOWARDS_TARGET = "towards_target"  # point at the position target


@dataclass(frozen=True, slots=True)
class GuidedTarget:
    """An accepted GUIDED target, resolved to local NED at its arrival.

    | field | unit | frame |
    |---|---|---|
    | received_s | s | vehicle time |
    | north_m, east_m, down_m | m | local NED (position kinds; down_m >= 0) |
    | vel_north_m_s, vel_east_m_s, vel_down_m_s | m/s | NED (velocity kinds) |
    | yaw_rad | rad | absolute heading target |
    | yaw_rate_rad_s | rad/s | turn rate (RATE, RATE_LIMITED) |
    """

    kind: TargetKind
    received_s: float
    yaw_mode: YawMode
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0
    north_m: float = 0.0
    east_m: float = 0.0
    vel_north_m_s: float = 0.0
    vel_east_m_s: float = 0.0
    down_m: float = 0.0
    vel_down_m_s: float = 0.0


def _rotate(yaw_rad: float, x: float, y: float) -> tuple[float, float]:
    """Body (forward, right) -> (north, east) at heading yaw."""
    c = math.cos(yaw_rad)
    s = math.sin(yaw_rad)
    return c * x - s * y, s * x + c * y


def resolve_position_target(
    pt: PositionTarget, nav: NavSample, depth_m: float = 0.0
) -> GuidedTarget | DropReason:
    """A SET_POSITION_TARGET_LOCAL_NED read as ArduSub reads it (see the module table);
    `depth_m` is the vehicle's depth (offset frames add z to it)."""
    if pt.frame not in SETPOINT_FRAMES:
        return DropReason.BAD_FRAME
    use_pos = not (pt.type_mask & MASK_POSITION)
    use_vel = not (pt.type_mask & MASK_VELOCITY)
    if not (use_pos or use_vel):
        return DropReason.BAD_MASK
    if not pt.type_mask & MASK_ACCELERATION:
        return DropReason.ACCELERATION
    use_yaw = not (pt.type_mask & MASK_YAW_IGNORE)
    use_rate = not (pt.type_mask & MASK_YAW_RATE_IGNORE)
    used = []
    if use_pos:
        used += [pt.north_m, pt.east_m, pt.down_m]
    if use_vel:
        used += [pt.vel_north_m_s, pt.vel_east_m_s, pt.vel_down_m_s]
    if use_yaw:
        used.append(pt.yaw_rad)
    if use_rate:
        used.append(pt.yaw_rate_rad_s)
    if not all(math.isfinite(v) for v in used):
        return DropReason.NON_FINITE
    body = pt.frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED)
    north = east = vn = ve = down = vd = 0.0
    if use_pos:
        if pt.frame == MAV_FRAME_LOCAL_NED:
            north, east = pt.north_m, pt.east_m
            down = max(pt.down_m, 0.0)
        else:
            down = max(depth_m + pt.down_m, 0.0)
            dn, de = (
                _rotate(nav.yaw_rad, pt.north_m, pt.east_m) if body else (pt.north_m, pt.east_m)
            )
            north, east = nav.north_m + dn, nav.east_m + de
    if use_vel:
        vn, ve = (
            _rotate(nav.yaw_rad, pt.vel_north_m_s, pt.vel_east_m_s)
            if body
            else (pt.vel_north_m_s, pt.vel_east_m_s)
        )
        vd = pt.vel_down_m_s
    yaw = pt.yaw_rad
    if use_yaw and pt.frame == MAV_FRAME_BODY_OFFSET_NED:
        yaw = nav.yaw_rad + yaw
    if use_yaw and use_rate:
        yaw_mode = YawMode.RATE_LIMITED
    elif use_yaw:
        yaw_mode = YawMode.ABSOLUTE
    elif use_rate:
        yaw_mode = YawMode.RATE
    elif use_pos:
        yaw_mode = YawMode.TOWARDS_TARGET
    else:
        yaw_mode = YawMode.HOLD
    if use_pos and use_vel:
        kind = TargetKind.POSITION_VELOCITY
    elif use_pos:
        kind = TargetKind.POSITION
    else:
        kind = TargetKind.VELOCITY
    return GuidedTarget(
        kind=kind,
        received_s=nav.t_s,
        yaw_mode=yaw_mode,
        yaw_rad=ssa(yaw) if use_yaw else nav.yaw_rad,
        yaw_rate_rad_s=pt.yaw_rate_rad_s if use_rate else 0.0,
        north_m=north,
        east_m=east,
        vel_north_m_s=vn,
        vel_east_m_s=ve,
        down_m=down,
        vel_down_m_s=vd,
    )


def yaw_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    """Yaw (rad) of the ZYX Euler angles of the rotation (w, x, y, z)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def resolve_attitude_target(at: AttitudeTarget, nav: NavSample) -> GuidedTarget | DropReason:
    """A SET_ATTITUDE_TARGET as ArduSub GUIDED takes it (see the module docstring)."""
    if at.type_mask & (ATT_MASK_ATTITUDE_IGNORE | ATT_MASK_THROTTLE_IGNORE):
        return DropReason.BAD_ATTITUDE_MASK
    if not all(math.isfinite(v) for v in (*at.q, at.thrust)):
        return DropReason.NON_FINITE
    norm = math.sqrt(sum(v * v for v in at.q))
    if norm < MIN_QUATERNION_NORM:
        return DropReason.BAD_QUATERNION
    w, x, y, z = (v / norm for v in at.q)
    return GuidedTarget(
        kind=TargetKind.ATTITUDE,
        received_s=nav.t_s,
        yaw_mode=YawMode.ABSOLUTE,
        yaw_rad=yaw_from_quaternion(w, x, y, z),
        vel_down_m_s=min(max(at.thrust, 0.0), 1.0),  # the raw thrust; see climb_down_m_s
    )


def climb_down_m_s(thrust: float, speed_up_m_s: float, speed_down_m_s: float) -> float:
    """SET_ATTITUDE_TARGET.thrust as ArduSub reads it, as a vertical velocity (down > 0)."""
    if thrust > 0.5:
        return -(thrust - 0.5) * 2.0 * speed_up_m_s
    if thrust < 0.5:
        return (0.5 - thrust) * 2.0 * speed_down_m_s
    return 0.0


@dataclass(frozen=True, slots=True)
class GuidedLimits:
    """What the GUIDED controller reads from the parameters (SI)."""

    velocity_timeout_s: float
    attitude_timeout_s: float
    speed_m_s: float
    radius_m: float
    speed_up_m_s: float = DEFAULT_SPEED_UP_M_S
    speed_down_m_s: float = DEFAULT_SPEED_DOWN_M_S


class GuidedController:
    """The current GUIDED target and the heading and depth targets it implies over time."""

    def __init__(self) -> None:
        self.target: GuidedTarget | None = None
        self._heading_rad = 0.0
        self._expired = False
        self._depth: DepthTarget | None = None

    def reset(self) -> None:
        self.target = None
        self._expired = False
        self._depth = None

    def accept(self, target: GuidedTarget, nav: NavSample, depth_m: float = 0.0) -> None:
        """Take a new target; rate modes continue from the current heading target, velocity
        targets move the depth target on from where it is (`depth_m`: the vehicle's)."""
        previous = self.target
        rate_before = previous is not None and previous.yaw_mode in (
            YawMode.RATE,
            YawMode.RATE_LIMITED,
        )
        continuing = rate_before and not self._expired
        if target.yaw_mode in (YawMode.RATE, YawMode.RATE_LIMITED):
            if not continuing:
                self._heading_rad = nav.yaw_rad
        elif target.yaw_mode is YawMode.HOLD:
            self._heading_rad = nav.yaw_rad
        else:
            self._heading_rad = target.yaw_rad
        self.target = target
        self._expired = False
        if target.kind in (TargetKind.VELOCITY, TargetKind.ATTITUDE):
            if self._depth is None:
                self._depth = DepthTarget(depth_m, nav.t_s)
        else:
            self._depth = None

    def setpoint(
        self, nav: NavSample, dt_s: float, limits: GuidedLimits, depth_m: float = 0.0
    ) -> Setpoint:
        """The setpoint at `nav.t_s`, advancing the heading target by `dt_s` (`depth_m`:
        the vehicle's depth)."""
        tgt = self.target
        if tgt is None:
            return NO_THRUST
        age = nav.t_s - tgt.received_s
        if tgt.kind is TargetKind.ATTITUDE:
            # The yaw target stays after the timeout (ArduSub keeps guided_angle_state.yaw_cd);
            # the climb rate is zeroed.
            self._expired = age > limits.attitude_timeout_s
            self._heading_rad = tgt.yaw_rad
            climb = 0.0
            if not self._expired:
                climb = climb_down_m_s(tgt.vel_down_m_s, limits.speed_up_m_s, limits.speed_down_m_s)
            target_m = self._move_depth(climb, nav.t_s, depth_m)
            return self._with_depth(0.0, 0.0, target_m, climb, limits)
        expired = tgt.kind is not TargetKind.POSITION and age > limits.velocity_timeout_s
        if expired and not self._expired:
            self._expired = True
        vn, ve = self._velocity(tgt, nav, age, expired, limits)
        self._heading_rad = self._advance_heading(tgt, nav, dt_s, expired, limits, vn, ve)
        vd = 0.0 if expired else tgt.vel_down_m_s
        vd = min(max(vd, -limits.speed_up_m_s), limits.speed_down_m_s)
        if tgt.kind is TargetKind.VELOCITY:
            target_m = self._move_depth(vd, nav.t_s, depth_m)
        elif tgt.kind is TargetKind.POSITION_VELOCITY:
            moving_s = min(max(age, 0.0), limits.velocity_timeout_s)
            target_m = max(tgt.down_m + tgt.vel_down_m_s * moving_s, 0.0)
        else:
            target_m = tgt.down_m
        return self._with_depth(vn, ve, target_m, vd, limits)

    def _move_depth(self, vel_down_m_s: float, t_s: float, depth_m: float) -> float:
        if self._depth is None:
            self._depth = DepthTarget(depth_m, t_s)
        if vel_down_m_s != self._depth.vel_down_m_s:
            self._depth.set_velocity(vel_down_m_s, t_s, depth_m)
        return self._depth.advance(t_s, depth_m)

    def _with_depth(
        self, vn: float, ve: float, depth_m: float, vd: float, limits: GuidedLimits
    ) -> Setpoint:
        return Setpoint(
            vn,
            ve,
            self._heading_rad,
            heave=True,
            depth_m=depth_m,
            vel_down_m_s=vd,
            speed_up_m_s=limits.speed_up_m_s,
            speed_down_m_s=limits.speed_down_m_s,
        )

    @staticmethod
    def _velocity(
        tgt: GuidedTarget, nav: NavSample, age: float, expired: bool, limits: GuidedLimits
    ) -> tuple[float, float]:
        if tgt.kind is TargetKind.VELOCITY:
            return (0.0, 0.0) if expired else (tgt.vel_north_m_s, tgt.vel_east_m_s)
        north, east = tgt.north_m, tgt.east_m
        ff_n = ff_e = 0.0
        if tgt.kind is TargetKind.POSITION_VELOCITY:
            # ArduSub advances the position target with the velocity until the timeout.
            moving_s = min(max(age, 0.0), limits.velocity_timeout_s)
            north += tgt.vel_north_m_s * moving_s
            east += tgt.vel_east_m_s * moving_s
            if not expired:
                ff_n, ff_e = tgt.vel_north_m_s, tgt.vel_east_m_s
        dn = north - nav.north_m
        de = east - nav.east_m
        if tgt.kind is TargetKind.POSITION and math.hypot(dn, de) <= limits.radius_m:
            dn = de = 0.0  # arrived (a moving target is tracked all the way, as ArduSub does)
        vn = ff_n + POSITION_GAIN_1_S * dn
        ve = ff_e + POSITION_GAIN_1_S * de
        cap = max(limits.speed_m_s, math.hypot(ff_n, ff_e))
        speed = math.hypot(vn, ve)
        if speed > cap > 0.0:
            vn *= cap / speed
            ve *= cap / speed
        return vn, ve

    def _advance_heading(
        self,
        tgt: GuidedTarget,
        nav: NavSample,
        dt_s: float,
        expired: bool,
        limits: GuidedLimits,
        vn: float,
        ve: float,
    ) -> float:
        heading = self._heading_rad
        mode = tgt.yaw_mode
        if mode is YawMode.RATE:
            return ssa(heading + tgt.yaw_rate_rad_s * dt_s)
        if mode is YawMode.RATE_LIMITED:
            step = abs(tgt.yaw_rate_rad_s) * dt_s
            error = ssa(tgt.yaw_rad - heading)
            return ssa(heading + max(-step, min(step, error)))
        if mode is YawMode.TOWARDS_TARGET:
            if math.hypot(vn, ve) > 0.0:
                return math.atan2(ve, vn)
            return heading
        return heading


# --- AUTO --------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class AutoWaypoint:
    """One mission waypoint for AUTO: its seq, local NED position (None: "here"), speed and
    depth (m, down; None: the previous waypoint's)."""

    seq: int
    north_m: float | None
    east_m: float | None
    speed_m_s: float | None
    depth_m: float | None = None


def auto_plan(
    mission: Mission, origin_lat_deg: float, origin_lon_deg: float
) -> tuple[tuple[AutoWaypoint, ...], tuple[str, ...]]:
    """The waypoints AUTO follows, and warnings for items it skips."""
    waypoints: list[AutoWaypoint] = []
    warnings: list[str] = []
    speed: float | None = None
    for item in mission.items:
        if item.command == MAV_CMD_NAV_WAYPOINT:
            if item.frame not in GLOBAL_FRAMES:
                warnings.append(f"item {item.seq}: NAV_WAYPOINT frame {item.frame} skipped")
                continue
            depth = item_depth_m(item)
            if depth is not None and depth < 0.0:
                warnings.append(f"item {item.seq}: above the surface, clipped to depth 0")
                depth = 0.0
            if item.x == 0 and item.y == 0:
                waypoints.append(AutoWaypoint(item.seq, None, None, speed, depth))
                continue
            north, east = ned_from_geodetic(
                item.lat_deg,
                item.lon_deg,
                origin_lat_deg=origin_lat_deg,
                origin_lon_deg=origin_lon_deg,
            )
            waypoints.append(AutoWaypoint(item.seq, north, east, speed, depth))
        elif item.command == MAV_CMD_DO_CHANGE_SPEED:
            if item.param1 not in CLIMB_DESCENT_SPEED_TYPES and item.param2 > 0.0:
                speed = min(item.param2, MAX_AUTO_SPEED_M_S)
        elif item.is_nav:
            warnings.append(
                f"item {item.seq}: {describe_command(item.command)} not supported in AUTO, skipped"
            )
    return tuple(waypoints), tuple(warnings)


def auto_guidance_params(
    base: GuidanceParams, *, speed_m_s: float, radius_m: float
) -> GuidanceParams:
    """The bridge's AUTO guidance: LLOS, no sideslip feedback, the scenario's lookahead."""
    return dataclasses.replace(
        base,
        law=Law.LLOS,
        sideslip=False,
        speed_m_s=speed_m_s,
        acceptance_radius_m=radius_m,
        first_leg_from=FirstLeg.VEHICLE,
    )


@dataclass(frozen=True, slots=True)
class AutoStep:
    """One AUTO update: the setpoint, the items reached since the last update, progress."""

    setpoint: Setpoint
    reached: tuple[int, ...]
    current_seq: int
    finished: bool
    output: GuidanceOutput


class AutoRunner:
    """Follows `waypoints` (from `AutoWaypoint.seq == start_seq` on) from where the vehicle is."""

    def __init__(
        self,
        params: GuidanceParams,
        waypoints: tuple[AutoWaypoint, ...],
        start_seq: int,
        vehicle_ne_m: tuple[float, float],
        vehicle_depth_m: float = 0.0,
    ) -> None:
        todo = [wp for wp in waypoints if wp.seq >= start_seq]
        if not todo:
            raise ValueError(f"no waypoint at or after item {start_seq}")
        points: list[tuple[float, float]] = []
        depths: list[float] = [max(vehicle_depth_m, 0.0)]
        previous = vehicle_ne_m
        for wp in todo:
            point = previous if wp.north_m is None or wp.east_m is None else (wp.north_m, wp.east_m)
            points.append(point)
            previous = point
            depths.append(depths[-1] if wp.depth_m is None else wp.depth_m)
        self.seqs = tuple(wp.seq for wp in todo)
        path = build_path(
            points,
            first_leg_from=FirstLeg.VEHICLE,
            vehicle_ne_m=vehicle_ne_m,
            speeds_m_s=tuple(wp.speed_m_s for wp in todo),
        )
        self.path_ne_m = path.waypoints_ne_m
        self.depth_profile = DepthProfile.along(path.waypoints_ne_m, tuple(depths))
        self._guidance = Guidance(params, path)
        self._leg = 0

    @property
    def params(self) -> GuidanceParams:
        return self._guidance.params

    @params.setter
    def params(self, value: GuidanceParams) -> None:
        self._guidance.params = value

    def update(
        self,
        nav: NavSample,
        speed_up_m_s: float = DEFAULT_SPEED_UP_M_S,
        speed_down_m_s: float = DEFAULT_SPEED_DOWN_M_S,
    ) -> AutoStep:
        out = self._guidance.update(nav)
        reached = self.seqs[self._leg : out.leg]
        self._leg = max(self._leg, out.leg)
        finished = out.finished
        current = self.seqs[-1] if finished else self.seqs[out.leg]
        depth_m, slope = self.depth_profile.at(out.leg, out.along_track_m)
        speed = along_speed(self.path_ne_m, out.leg, nav.vel_north_m_s, nav.vel_east_m_s)
        setpoint = Setpoint(
            out.vel_north_cmd_m_s,
            out.vel_east_cmd_m_s,
            out.heading_cmd_rad,
            heave=True,
            depth_m=depth_m,
            vel_down_m_s=slope * speed if speed > 0.0 else 0.0,
            speed_up_m_s=speed_up_m_s,
            speed_down_m_s=speed_down_m_s,
        )
        return AutoStep(setpoint, tuple(reached), current, finished, out)
