"""Mission files: QGC WPL 110 and QGroundControl `.plan` (MAVLINK.md "Files").

| format | reads | writes |
|---|---|---|
| QGC WPL 110 | fields separated by TABs or spaces | TABs; lat/lon 8 decimals, params 8, alt 6 |
| `.plan` JSON | `SimpleItem`s, not `ComplexItem`s | ArduPilot (3) submarine (12), no fence |

QGC WPL 110 is the header line `QGC WPL 110`, then one line per item, home (index 0) first.
Mission Planner also accepts space-separated files, so the reader does; MAVSDK's importer
only takes TABs, so the writer uses them. Eight decimals of a degree are exact for 1e-7
degree integers (pymavlink writes 6, about 0.1 m). In `.plan` files `plannedHomePosition`
becomes seq 0.

WPL fields: ``index current frame command p1 p2 p3 p4 lat lon alt autocontinue`` (lat/lon in
degrees). Latitude and longitude become MISSION_ITEM_INT x/y by rounding to the nearest
1e-7 degree (`companion.mission.deg_to_e7`), for every command whose x/y are positions.

Neither format stores `mission_type`: files hold missions (type 0).

`read_mission` chooses the format from the content, `write_mission` from the file name
(`.plan` -> JSON, anything else -> WPL). Every malformed input raises `MissionError` with a
one-line message that names the file, the line (WPL) or item index (`.plan`) and the fault.

`mission_from_waypoints_ned` / `waypoints_ned_from_mission` translate between a mission and
the local NED waypoints the guidance follows (flat earth about an origin,
`companion.geodesy`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final, NamedTuple, TypeGuard

from companion.errors import MissionError
from companion.geodesy import geodetic_from_ned, ned_from_geodetic
from companion.mavenums import MAV_FRAME_ENUM_END
from companion.mission import (
    GLOBAL_FRAMES,
    LOCAL_FRAMES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    Mission,
    MissionItem,
    deg_to_e7,
    describe_command,
    describe_frame,
    e7_to_deg,
    is_nav_command,
    item_depth_m,
    xy_is_position,
)

WPL_HEADER: Final = "QGC WPL 110"
WPL_FIELDS: Final = (
    "index",
    "current",
    "frame",
    "command",
    "param1",
    "param2",
    "param3",
    "param4",
    "lat",
    "lon",
    "alt",
    "autocontinue",
)

PLAN_FILE_TYPE: Final = "Plan"
PLAN_VERSION: Final = 1
PLAN_MISSION_VERSION: Final = 2
PLAN_GEOFENCE_VERSION: Final = 2
PLAN_RALLY_VERSION: Final = 2
PLAN_GROUND_STATION: Final = "selos"
MAV_AUTOPILOT_ARDUPILOTMEGA: Final = 3
MAV_TYPE_SUBMARINE: Final = 12
#: Number of entries in a SimpleItem's `params` (param1..4, lat, lon, alt).
PLAN_PARAM_COUNT: Final = 7
#: `cruiseSpeed` / `hoverSpeed` written into a `.plan` (QGC uses them for time estimates).
DEFAULT_PLAN_SPEED_M_S: Final = 1.0

#: DO_CHANGE_SPEED param1 (speed type) values that do not set the horizontal speed.
_CLIMB_DESCENT_SPEED_TYPES: Final = frozenset({2, 3})


# --- files ------------------------------------------------------------------------------------


def read_mission(path: str | os.PathLike[str]) -> Mission:
    """The mission in a QGC WPL 110 or `.plan` file, recognised by its content."""
    source = os.fspath(path)
    try:
        raw = Path(source).read_bytes()
    except OSError as exc:
        raise MissionError(f"{source}: cannot read mission file: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise MissionError(
            f"{source}: not a mission file: not UTF-8 text (byte {exc.start})"
        ) from None
    stripped = text.lstrip()
    if stripped.startswith("{"):
        return parse_plan(text, source=source)
    if stripped.startswith("QGC WPL"):
        return parse_wpl(text, source=source)
    if not stripped:
        raise MissionError(f"{source}: empty file, expected a mission")
    raise MissionError(
        f"{source}: not a mission file: expected a '{WPL_HEADER}' header or a "
        "QGroundControl .plan JSON object"
    )


def write_mission(path: str | os.PathLike[str], mission: Mission) -> None:
    """Write `mission` as `.plan` JSON if the name ends in `.plan`, as QGC WPL 110 otherwise."""
    target = Path(path)
    text = format_plan(mission) if target.suffix.lower() == ".plan" else format_wpl(mission)
    try:
        target.write_text(text, encoding="utf-8", newline="\n")
    except OSError as exc:
        raise MissionError(f"{target}: cannot write mission file: {exc.strerror or exc}") from None


# --- QGC WPL 110 ------------------------------------------------------------------------------


def _wpl_int(source: str, line_no: int, name: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise MissionError(
            f"{source}:{line_no}: field '{name}' is not an integer: {text!r}"
        ) from None


def _wpl_float(source: str, line_no: int, name: str, text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MissionError(
            f"{source}:{line_no}: field '{name}' is not a number: {text!r}"
        ) from None


def _xy_from_deg(command: int, value: float, axis: str) -> int:
    """MISSION_ITEM_INT x or y from a file's lat/lon column (ValueError if not finite)."""
    if not math.isfinite(value):
        raise ValueError(f"{axis} is not finite ({value!r})")
    if xy_is_position(command):
        return deg_to_e7(value)
    return round(value)


def _deg_from_xy(command: int, value: int) -> float:
    return e7_to_deg(value) if xy_is_position(command) else float(value)


def _check_frame(where: str, frame: int) -> None:
    if not 0 <= frame < MAV_FRAME_ENUM_END:
        raise MissionError(
            f"{where}: unknown frame {frame}: MAV_FRAME is 0..{MAV_FRAME_ENUM_END - 1} "
            "(3: GLOBAL_RELATIVE_ALT for a waypoint)"
        )


def parse_wpl(text: str, *, source: str = "<string>") -> Mission:
    """The mission in QGC WPL 110 text; `source` names the file in error messages."""
    lines = text.removeprefix("\ufeff").splitlines()
    if not lines or not lines[0].strip():
        raise MissionError(f"{source}:1: bad header: expected '{WPL_HEADER}', got an empty line")
    header = " ".join(lines[0].split())
    if header != WPL_HEADER:
        raise MissionError(f"{source}:1: bad header: expected '{WPL_HEADER}', got {header!r}")
    items: list[MissionItem] = []
    for line_no, line in enumerate(lines[1:], start=2):
        fields = line.split()
        if not fields:
            continue  # blank lines (a trailing one is common) carry nothing
        if len(fields) != len(WPL_FIELDS):
            raise MissionError(
                f"{source}:{line_no}: wrong field count: expected {len(WPL_FIELDS)} "
                f"({' '.join(WPL_FIELDS)}), got {len(fields)}"
            )
        index, current, frame, command = (
            _wpl_int(source, line_no, name, value)
            for name, value in zip(WPL_FIELDS[:4], fields[:4], strict=True)
        )
        param1, param2, param3, param4, lat, lon, alt = (
            _wpl_float(source, line_no, name, value)
            for name, value in zip(WPL_FIELDS[4:11], fields[4:11], strict=True)
        )
        autocontinue = _wpl_int(source, line_no, WPL_FIELDS[11], fields[11])
        _check_frame(f"{source}:{line_no}", frame)
        if index != len(items):
            raise MissionError(
                f"{source}:{line_no}: non-monotonic index {index}, expected {len(items)} "
                "(indices count up from 0, home first)"
            )
        try:
            items.append(
                MissionItem(
                    seq=index,
                    frame=frame,
                    command=command,
                    current=current,
                    autocontinue=autocontinue,
                    param1=param1,
                    param2=param2,
                    param3=param3,
                    param4=param4,
                    x=_xy_from_deg(command, lat, "lat"),
                    y=_xy_from_deg(command, lon, "lon"),
                    z=alt,
                )
            )
        except ValueError as exc:  # MissionError included
            raise MissionError(f"{source}:{line_no}: {exc}") from None
    if not items:
        raise MissionError(f"{source}: no items: a QGC WPL file needs at least the home line")
    return Mission.from_items(items)


def format_wpl(mission: Mission) -> str:
    """QGC WPL 110 text of `mission`: TAB-separated, home first, trailing newline."""
    lines = [WPL_HEADER]
    for item in mission.all_items():
        lines.append(
            "\t".join(
                (
                    str(item.seq),
                    str(item.current),
                    str(item.frame),
                    str(item.command),
                    f"{item.param1:.8f}",
                    f"{item.param2:.8f}",
                    f"{item.param3:.8f}",
                    f"{item.param4:.8f}",
                    f"{_deg_from_xy(item.command, item.x):.8f}",
                    f"{_deg_from_xy(item.command, item.y):.8f}",
                    f"{item.z:.6f}",
                    str(item.autocontinue),
                )
            )
        )
    return "\n".join(lines) + "\n"


# --- QGroundControl .plan ---------------------------------------------------------------------


def _is_number(value: object) -> TypeGuard[int | float]:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _plan_key(where: str, obj: dict[str, Any], key: str) -> Any:
    if key not in obj:
        raise MissionError(f"{where}: missing key '{key}'")
    return obj[key]


def _plan_object(where: str, value: object) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise MissionError(f"{where}: expected a JSON object, got {type(value).__name__}")
    return value


def _plan_int(where: str, obj: dict[str, Any], key: str) -> int:
    value = _plan_key(where, obj, key)
    if not isinstance(value, int) or isinstance(value, bool):
        raise MissionError(f"{where}: '{key}' must be an integer, got {value!r}")
    return value


def _plan_number_or_nan(where: str, name: str, value: object) -> float:
    """A number, or NaN for JSON null (QGC writes null for MAVLink's NaN "unset")."""
    if value is None:
        return math.nan
    if not _is_number(value):
        raise MissionError(f"{where}: {name} must be a number or null, got {value!r}")
    return float(value)


def parse_plan(text: str, *, source: str = "<string>") -> Mission:
    """The mission in QGroundControl `.plan` JSON; `source` names the file in errors.

    Only the `mission` section is read: geofence and rally points are not part of a
    `Mission`. Complex items (surveys, corridor scans, ...) are refused because expanding
    them into waypoints needs QGroundControl's own pattern generators.
    """
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionError(f"{source}:{exc.lineno}: not valid JSON: {exc.msg}") from None
    top = _plan_object(source, doc)
    file_type = _plan_key(source, top, "fileType")
    if file_type != PLAN_FILE_TYPE:
        raise MissionError(f"{source}: fileType is {file_type!r}, expected '{PLAN_FILE_TYPE}'")
    mission = _plan_object(f"{source}: mission", _plan_key(source, top, "mission"))
    where = f"{source}: mission"
    version = _plan_key(where, mission, "version")
    if version != PLAN_MISSION_VERSION:
        raise MissionError(
            f"{where}: version is {version!r}, only version {PLAN_MISSION_VERSION} is supported"
        )
    home_position = _plan_key(where, mission, "plannedHomePosition")
    if (
        not isinstance(home_position, list)
        or len(home_position) != 3
        or not all(_is_number(v) for v in home_position[:2])
    ):
        raise MissionError(
            f"{where}: plannedHomePosition must be [lat, lon, alt], got {home_position!r}"
        )
    try:
        home = MissionItem(
            seq=0,
            frame=MAV_FRAME_GLOBAL,
            command=MAV_CMD_NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            param1=0.0,
            param2=0.0,
            param3=0.0,
            param4=0.0,
            x=deg_to_e7(home_position[0]),
            y=deg_to_e7(home_position[1]),
            z=_plan_number_or_nan(f"{where}: plannedHomePosition", "alt", home_position[2]),
        )
    except ValueError as exc:
        raise MissionError(f"{where}: plannedHomePosition: {exc}") from None
    raw_items = _plan_key(where, mission, "items")
    if not isinstance(raw_items, list):
        raise MissionError(f"{where}: items must be a list, got {type(raw_items).__name__}")
    items = [home]
    for index, raw in enumerate(raw_items):
        items.append(_plan_item(f"{where}.items[{index}]", raw, seq=index + 1))
    return Mission.from_items(items)


def _plan_item(where: str, raw: object, *, seq: int) -> MissionItem:
    obj = _plan_object(where, raw)
    item_type = _plan_key(where, obj, "type")
    if item_type == "ComplexItem":
        kind = obj.get("complexItemType", "unknown kind")
        raise MissionError(
            f"{where}: ComplexItem ({kind}) is not supported: only SimpleItem items can be read"
        )
    if item_type != "SimpleItem":
        raise MissionError(f"{where}: unknown item type {item_type!r}, expected 'SimpleItem'")
    command = _plan_int(where, obj, "command")
    frame = _plan_int(where, obj, "frame")
    _check_frame(where, frame)
    auto_continue = _plan_key(where, obj, "autoContinue")
    if not isinstance(auto_continue, bool) and auto_continue not in (0, 1):
        raise MissionError(f"{where}: autoContinue must be true or false, got {auto_continue!r}")
    if "doJumpId" in obj:
        do_jump_id = _plan_int(where, obj, "doJumpId")
        if do_jump_id != seq:
            # QGC writes doJumpId = the item's sequence number (home is 0); DO_JUMP targets
            # refer to it, so a gap would silently retarget jumps.
            raise MissionError(
                f"{where}: non-monotonic doJumpId {do_jump_id}, expected {seq} "
                "(items are numbered from 1 in order)"
            )
    params = _plan_key(where, obj, "params")
    if not isinstance(params, list) or len(params) != PLAN_PARAM_COUNT:
        raise MissionError(
            f"{where}: params must be a list of {PLAN_PARAM_COUNT} numbers or nulls, got {params!r}"
        )
    p1, p2, p3, p4, lat, lon, alt = (
        _plan_number_or_nan(where, f"params[{i}]", value) for i, value in enumerate(params)
    )
    if not xy_is_position(command) or frame not in GLOBAL_FRAMES:
        # Not a geodetic position (DO_* items in frame MISSION, ...): QGC writes 0 or null
        # for the unused params 5 and 6.
        lat = 0.0 if math.isnan(lat) else lat
        lon = 0.0 if math.isnan(lon) else lon
    try:
        return MissionItem(
            seq=seq,
            frame=frame,
            command=command,
            current=0,
            autocontinue=int(bool(auto_continue)),
            param1=p1,
            param2=p2,
            param3=p3,
            param4=p4,
            x=_xy_from_deg(command, lat, "latitude (params[4])"),
            y=_xy_from_deg(command, lon, "longitude (params[5])"),
            z=alt,
        )
    except ValueError as exc:
        raise MissionError(f"{where}: {exc}") from None


def _json_number(value: float) -> float | None:
    return None if math.isnan(value) else value


def format_plan(
    mission: Mission,
    *,
    cruise_speed_m_s: float = DEFAULT_PLAN_SPEED_M_S,
    hover_speed_m_s: float = DEFAULT_PLAN_SPEED_M_S,
) -> str:
    """QGroundControl `.plan` JSON of `mission` (NaN params written as null)."""
    items = [
        {
            "type": "SimpleItem",
            "command": item.command,
            "frame": item.frame,
            "params": [
                _json_number(item.param1),
                _json_number(item.param2),
                _json_number(item.param3),
                _json_number(item.param4),
                _deg_from_xy(item.command, item.x),
                _deg_from_xy(item.command, item.y),
                _json_number(item.z),
            ],
            "autoContinue": bool(item.autocontinue),
            "doJumpId": item.seq,
        }
        for item in mission.items
    ]
    doc = {
        "fileType": PLAN_FILE_TYPE,
        "version": PLAN_VERSION,
        "groundStation": PLAN_GROUND_STATION,
        "mission": {
            "version": PLAN_MISSION_VERSION,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "vehicleType": MAV_TYPE_SUBMARINE,
            "cruiseSpeed": cruise_speed_m_s,
            "hoverSpeed": hover_speed_m_s,
            "plannedHomePosition": [
                mission.home.lat_deg,
                mission.home.lon_deg,
                _json_number(mission.home.z),
            ],
            "items": items,
        },
        "geoFence": {"version": PLAN_GEOFENCE_VERSION, "circles": [], "polygons": []},
        "rallyPoints": {"version": PLAN_RALLY_VERSION, "points": []},
    }
    return json.dumps(doc, indent=4, allow_nan=False) + "\n"


# --- missions <-> local NED waypoints ---------------------------------------------------------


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
    frame (`companion.mission.item_depth_m`), and warnings.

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
