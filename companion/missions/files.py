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
1e-7 degree (`companion.missions.model.deg_to_e7`), for every command whose x/y are positions.

Neither format stores `mission_type`: files hold missions (type 0).

`read_mission` chooses the format from the content, `write_mission` from the file name
(`.plan` -> JSON, anything else -> WPL). Every malformed input raises `MissionError` with a
one-line message that names the file, the line (WPL) or item index (`.plan`) and the fault.

`companion.missions.waypoints` turns a mission into the local NED waypoints the guidance
follows.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Final, TypeGuard

from companion.errors import MissionError
from companion.missions.model import (
    GLOBAL_FRAMES,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_ENUM_END,
    MAV_FRAME_GLOBAL,
    Mission,
    MissionItem,
    deg_to_e7,
    e7_to_deg,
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
