"""Missions <-> the local NED waypoints the guidance follows (MAVLINK.md "Missions").

`mission_from_waypoints_ned` / `waypoints_ned_from_mission` translate between a mission and
local NED waypoints (flat earth about an origin, `companion.missions.geodesy`);
`waypoint_depths` reads each waypoint's depth from its item's altitude and frame. Every
mission the guidance cannot follow raises `MissionError` naming the item.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Final, NamedTuple, TypeGuard

from companion.errors import MissionError
from companion.missions.geodesy import geodetic_from_ned, ned_from_geodetic
from companion.missions.model import (
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    Mission,
    MissionItem,
    describe_command,
    describe_frame,
    is_nav_command,
    item_depth_m,
)

#: DO_CHANGE_SPEED param1 (speed type) values that do not set the horizontal speed.
_CLIMB_DESCENT_SPEED_TYPES: Final = frozenset({2, 3})


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool)


class NedWaypoint(NamedTuple):
    """A waypoint for the guidance, in local NED about the origin.

    `acceptance_radius_m` is NAV_WAYPOINT's param2 when > 0 (ArduSub itself ignores it and
    uses WPNAV_RADIUS; the companion may honour it), else None. `speed_m_s` is the speed set
    by the last DO_CHANGE_SPEED before this waypoint, i.e. for the leg that ends here; None
    means the configured default.
    """

    north_m: float
    east_m: float
    acceptance_radius_m: float | None
    speed_m_s: float | None


def mission_from_waypoints_ned(
    waypoints_ned_m: Sequence[Sequence[float]],
    origin_lat_deg: float,
    origin_lon_deg: float,
    *,
    depth_m: float = 0.0,
    acceptance_radius_m: float | None = None,
) -> Mission:
    """The sub mission visiting `waypoints_ned_m` ([north_m, east_m] pairs) in order.

    Home (seq 0) is the origin at altitude 0 (frame GLOBAL). Each waypoint is a NAV_WAYPOINT
    in frame GLOBAL_RELATIVE_ALT (3) with z = -depth_m and param2 = `acceptance_radius_m`
    (0 when None). Coordinates are rounded to 1e-7 degree, so a waypoint moves by at most
    half of 1.11 cm in each axis. A waypoint that rounds to lat/lon 0/0 is refused: ArduPilot
    would read it as "here".
    """
    if not math.isfinite(depth_m) or depth_m < 0.0:
        raise MissionError(f"depth_m must be finite and >= 0, got {depth_m!r}")
    if acceptance_radius_m is not None and not (
        math.isfinite(acceptance_radius_m) and acceptance_radius_m > 0.0
    ):
        raise MissionError(
            f"acceptance_radius_m must be None or finite and > 0, got {acceptance_radius_m!r}"
        )
    if not waypoints_ned_m:
        raise MissionError("a mission needs at least one waypoint")
    home = MissionItem.global_position(
        seq=0,
        lat_deg=origin_lat_deg,
        lon_deg=origin_lon_deg,
        alt_m=0.0,
        frame=MAV_FRAME_GLOBAL,
    )
    items = []
    for index, point in enumerate(waypoints_ned_m):
        if len(point) not in (2, 3) or not all(_is_number(v) and math.isfinite(v) for v in point):
            raise MissionError(
                f"waypoint {index}: expected [north_m, east_m] finite numbers, got {point!r} "
                "(or [north_m, east_m, down_m])"
            )
        point_depth_m = float(point[2]) if len(point) == 3 else depth_m
        if point_depth_m < 0.0:
            raise MissionError(f"waypoint {index}: down_m must be >= 0, got {point_depth_m!r}")
        lat_deg, lon_deg = geodetic_from_ned(
            point[0], point[1], origin_lat_deg=origin_lat_deg, origin_lon_deg=origin_lon_deg
        )
        waypoint = MissionItem.global_position(
            seq=index + 1,
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_m=0.0 - point_depth_m,  # 0.0 - 0.0 is +0.0, so no "-0.0" in files
            frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
            param2=acceptance_radius_m or 0.0,
        )
        if waypoint.x == 0 and waypoint.y == 0:
            raise MissionError(
                f"waypoint {index} rounds to lat/lon 0/0, which ArduPilot reads as 'here'"
            )
        items.append(waypoint)
    return Mission(home=home, items=tuple(items))


def waypoint_depths(
    mission: Mission, *, source: str | None = None
) -> tuple[tuple[float, ...] | None, list[str]]:
    """The depth (m, down) of each NAV_WAYPOINT of `mission`, in order, from its altitude and
    frame (`companion.missions.model.item_depth_m`), and warnings.

    An item above the surface is clipped to depth 0 with a warning naming it; an item whose
    frame carries no depth (terrain-relative) keeps the previous waypoint's depth (warning).
    A mission whose waypoints are all at altitude 0 has no depths (None): it is followed at
    whatever depth the vehicle is, as before depths existed (docs/MODEL.md §10).
    """
    prefix = f"{source}: " if source else ""
    depths: list[float] = []
    warnings: list[str] = []
    given = False
    for item in mission.items:
        if item.command != MAV_CMD_NAV_WAYPOINT:
            continue
        depth = item_depth_m(item)
        if depth is None:
            warnings.append(
                f"{prefix}item {item.seq}: frame {describe_frame(item.frame)} has no depth: "
                "the previous waypoint's depth is kept"
            )
            depths.append(depths[-1] if depths else 0.0)
            continue
        if item.z != 0.0:
            given = True
        if depth < 0.0:
            warnings.append(
                f"{prefix}item {item.seq}: altitude {item.z:g} m is above the surface: "
                "clipped to depth 0"
            )
            depth = 0.0
        depths.append(depth)
    return (tuple(depths) if given else None), warnings


def waypoints_ned_from_mission(
    mission: Mission,
    origin_lat_deg: float,
    origin_lon_deg: float,
    *,
    source: str | None = None,
) -> tuple[list[NedWaypoint], list[str]]:
    """The NED waypoints of `mission` for the guidance, and warnings for skipped items.

    Items after home, in order:

    - NAV_WAYPOINT (16) in a global frame -> a `NedWaypoint` (param2 > 0: acceptance radius).
    - DO_CHANGE_SPEED (178): param2 > 0 sets the speed (m/s) of the following legs; other
      values leave it unchanged, and speed types 2/3 (climb/descent) are ignored (warning).
    - any other non-navigation item (DO_*, CONDITION_*): skipped, with a warning naming it.
    - any other navigation command (loiter, RTL, spline, ...): `MissionError`.
    - a NAV_WAYPOINT in a local frame (ArduSub refuses them) or frame MISSION: `MissionError`.
    - a NAV_WAYPOINT at lat/lon 0/0: on ArduPilot this means "here" (the vehicle's position
      when the item starts), which an offline run cannot know: `MissionError`.

    Home is not a waypoint (the guidance's zeroth waypoint is where it engages). `source`
    prefixes messages (a file name). Raises `MissionError` if no waypoint remains.
    """
    prefix = f"{source}: " if source else ""
    waypoints: list[NedWaypoint] = []
    warnings: list[str] = []
    speed_m_s: float | None = None
    for item in mission.items:
        where = f"{prefix}item {item.seq}"
        if item.command == MAV_CMD_NAV_WAYPOINT:
            if item.frame in LOCAL_FRAMES:
                raise MissionError(
                    f"{where}: NAV_WAYPOINT in local frame {describe_frame(item.frame)}; "
                    "ArduSub refuses local frames, use GLOBAL_RELATIVE_ALT (3)"
                )
            if item.frame not in GLOBAL_FRAMES:
                raise MissionError(
                    f"{where}: NAV_WAYPOINT in frame {describe_frame(item.frame)}, expected a "
                    "global frame such as GLOBAL_RELATIVE_ALT (3)"
                )
            if item.x == 0 and item.y == 0:
                raise MissionError(
                    f"{where}: NAV_WAYPOINT at lat/lon 0/0 means 'here' on ArduPilot, "
                    "which this guidance cannot resolve; give its coordinates"
                )
            north_m, east_m = ned_from_geodetic(
                item.lat_deg,
                item.lon_deg,
                origin_lat_deg=origin_lat_deg,
                origin_lon_deg=origin_lon_deg,
            )
            radius = item.param2 if math.isfinite(item.param2) and item.param2 > 0.0 else None
            waypoints.append(NedWaypoint(north_m, east_m, radius, speed_m_s))
        elif is_nav_command(item.command):
            raise MissionError(
                f"{where}: navigation command {describe_command(item.command)} is not "
                "supported, only NAV_WAYPOINT (16)"
            )
        elif item.command == MAV_CMD_DO_CHANGE_SPEED:
            if item.param1 in _CLIMB_DESCENT_SPEED_TYPES:
                warnings.append(
                    f"{where}: DO_CHANGE_SPEED of speed type {item.param1:g} (climb/descent) "
                    "ignored"
                )
            elif math.isfinite(item.param2) and item.param2 > 0.0:
                speed_m_s = item.param2
            else:
                warnings.append(
                    f"{where}: DO_CHANGE_SPEED with speed {item.param2:g} m/s leaves the "
                    "speed unchanged"
                )
        else:
            warnings.append(
                f"{where}: command {describe_command(item.command)} skipped "
                "(not a navigation command; the guidance ignores it)"
            )
    if not waypoints:
        raise MissionError(f"{prefix}the mission has no NAV_WAYPOINT items")
    return waypoints, warnings
