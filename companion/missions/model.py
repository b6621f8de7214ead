"""The wire-neutral mission: MISSION_ITEM_INT as a typed record (MAVLINK.md "Missions").

A `MissionItem` holds exactly what MISSION_ITEM_INT carries, so that the link, the bridge's
mission store and the file readers (`companion.missions.files`) translate to and from it without
losing anything. It is plumbing: no pymavlink, no I/O.

| field | type | unit / meaning |
|---|---|---|
| `seq` | int, 0..65535 | position in the mission; ArduPilot: seq 0 is home and is counted |
| `frame` | int, MAV_FRAME | `MAV_FRAME_GLOBAL_RELATIVE_ALT` (3) for a sub's waypoints |
| `command` | int, MAV_CMD | `MAV_CMD_NAV_WAYPOINT` (16), `MAV_CMD_DO_CHANGE_SPEED` (178), ... |
| `current` | int, 0/1 | 1 on the item being executed |
| `autocontinue` | int, 0/1 | continue to the next item when this one completes |
| `param1..param4` | float | command-specific; NaN means "unset" on the wire |
| `x`, `y` | int32 | latitude, longitude in 1e-7 degrees (see below) |
| `z` | float | m; altitude in `frame` (for a sub: z = -depth, <= 0) |
| `mission_type` | int | 0 mission, 1 fence, 2 rally |

`x`/`y` are latitude/longitude in 1e-7 degrees for every command except the few that
ArduPilot passes through as plain integers (`XY_NOT_POSITION_COMMANDS`), which is the rule
`AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT` applies whatever the frame. Degrees
exist only here and in the file/wire translation: `deg_to_e7` rounds to the nearest 1e-7
degree (about 1.1 cm of latitude), it never truncates as MAVProxy does.

Navigation vs "do" commands follow `AP_Mission::is_nav_cmd`: ids up to `MAV_CMD_NAV_LAST`
(95) plus three exceptions are navigation commands (they define where the vehicle goes);
everything else (DO_*, CONDITION_*) acts on the navigation around it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import Final

from companion.errors import MissionError

# --- MAV_FRAME (common.xml) --------------------------------------------------------------------

MAV_FRAME_GLOBAL: Final = 0
MAV_FRAME_LOCAL_NED: Final = 1
MAV_FRAME_MISSION: Final = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT: Final = 3
MAV_FRAME_LOCAL_ENU: Final = 4
MAV_FRAME_GLOBAL_INT: Final = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: Final = 6
MAV_FRAME_LOCAL_OFFSET_NED: Final = 7
MAV_FRAME_BODY_NED: Final = 8
MAV_FRAME_BODY_OFFSET_NED: Final = 9
MAV_FRAME_GLOBAL_TERRAIN_ALT: Final = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: Final = 11
MAV_FRAME_BODY_FRD: Final = 12
MAV_FRAME_LOCAL_FRD: Final = 20
MAV_FRAME_LOCAL_FLU: Final = 21
#: One past the largest MAV_FRAME value: a mission item's frame is below it.
MAV_FRAME_ENUM_END: Final = 22

#: Frames whose x/y are latitude/longitude (the `_INT` variants are the same frames; the suffix
#: only said "x/y are integers" in the days of MISSION_ITEM).
GLOBAL_FRAMES: Final = frozenset(
    {
        MAV_FRAME_GLOBAL,
        MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MAV_FRAME_GLOBAL_INT,
        MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        MAV_FRAME_GLOBAL_TERRAIN_ALT,
        MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    }
)
#: Frames relative to the EKF origin or the body; ArduSub answers UNSUPPORTED_FRAME for these
#: in a mission (MAVLINK.md "Missions").
LOCAL_FRAMES: Final = frozenset(
    {
        MAV_FRAME_LOCAL_NED,
        MAV_FRAME_LOCAL_ENU,
        MAV_FRAME_LOCAL_OFFSET_NED,
        MAV_FRAME_BODY_NED,
        MAV_FRAME_BODY_OFFSET_NED,
        MAV_FRAME_BODY_FRD,
        MAV_FRAME_LOCAL_FRD,
        MAV_FRAME_LOCAL_FLU,
    }
)

# --- MAV_CMD (common.xml / ardupilotmega.xml) -------------------------------------------------

MAV_CMD_NAV_WAYPOINT: Final = 16
MAV_CMD_NAV_LOITER_UNLIM: Final = 17
MAV_CMD_NAV_LOITER_TURNS: Final = 18
MAV_CMD_NAV_LOITER_TIME: Final = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH: Final = 20
MAV_CMD_NAV_LAND: Final = 21
MAV_CMD_NAV_TAKEOFF: Final = 22
MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT: Final = 30
MAV_CMD_NAV_LOITER_TO_ALT: Final = 31
MAV_CMD_NAV_SPLINE_WAYPOINT: Final = 82
MAV_CMD_NAV_GUIDED_ENABLE: Final = 92
MAV_CMD_NAV_DELAY: Final = 93
#: The highest id of the contiguous navigation-command block.
MAV_CMD_NAV_LAST: Final = 95
MAV_CMD_CONDITION_DELAY: Final = 112
MAV_CMD_CONDITION_DISTANCE: Final = 114
MAV_CMD_CONDITION_YAW: Final = 115
MAV_CMD_DO_JUMP: Final = 177
MAV_CMD_DO_CHANGE_SPEED: Final = 178
MAV_CMD_DO_SET_HOME: Final = 179
MAV_CMD_DO_SET_SERVO: Final = 183
MAV_CMD_DO_DIGICAM_CONFIGURE: Final = 202
MAV_CMD_DO_DIGICAM_CONTROL: Final = 203
MAV_CMD_NAV_SET_YAW_SPEED: Final = 213
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: Final = 1000
MAV_CMD_NAV_SCRIPT_TIME: Final = 42702
MAV_CMD_NAV_ATTITUDE_TIME: Final = 42703

#: Navigation commands above MAV_CMD_NAV_LAST (`AP_Mission::is_nav_cmd`).
NAV_COMMANDS_ABOVE_LAST: Final = frozenset(
    {MAV_CMD_NAV_SET_YAW_SPEED, MAV_CMD_NAV_SCRIPT_TIME, MAV_CMD_NAV_ATTITUDE_TIME}
)
#: Commands whose x/y ArduPilot passes through as integers instead of 1e-7 degrees
#: (`AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT`).
XY_NOT_POSITION_COMMANDS: Final = frozenset(
    {
        MAV_CMD_DO_DIGICAM_CONTROL,
        MAV_CMD_DO_DIGICAM_CONFIGURE,
        MAV_CMD_NAV_ATTITUDE_TIME,
        MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
    }
)

MAV_MISSION_TYPE_MISSION: Final = 0

#: 1e-7 degree units per degree (MISSION_ITEM_INT x/y).
E7_PER_DEG: Final = 10_000_000
#: Latitude / longitude limits in 1e-7 degrees.
MAX_LAT_E7: Final = 90 * E7_PER_DEG
MAX_LON_E7: Final = 180 * E7_PER_DEG

_INT32_MIN: Final = -(2**31)
_INT32_MAX: Final = 2**31 - 1

_COMMAND_NAMES: Final[dict[int, str]] = {
    value: name.removeprefix("MAV_CMD_")
    for name, value in globals().items()
    if name.startswith("MAV_CMD_") and isinstance(value, int) and name != "MAV_CMD_NAV_LAST"
}
_FRAME_NAMES: Final[dict[int, str]] = {
    value: name.removeprefix("MAV_FRAME_")
    for name, value in globals().items()
    if name.startswith("MAV_FRAME_") and isinstance(value, int)
}


def is_nav_command(command: int) -> bool:
    """True for navigation commands, False for DO_* / CONDITION_* (`AP_Mission::is_nav_cmd`)."""
    return command <= MAV_CMD_NAV_LAST or command in NAV_COMMANDS_ABOVE_LAST


def xy_is_position(command: int) -> bool:
    """True when MISSION_ITEM_INT x/y of `command` are latitude/longitude in 1e-7 degrees."""
    return command not in XY_NOT_POSITION_COMMANDS


#: Frames whose z is an altitude relative to home / the EKF origin (for a sub: -depth).
RELATIVE_ALT_FRAMES: Final = frozenset(
    {MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
)
#: Frames whose z is an altitude above mean sea level.
AMSL_FRAMES: Final = frozenset({MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT})


def item_depth_m(item: MissionItem, origin_alt_m: float = 0.0) -> float | None:
    """The depth (m, down) an item's altitude asks for, as ArduSub reads it; negative means
    above the surface (callers clip it). GLOBAL_RELATIVE_ALT: -z (home is at the surface);
    GLOBAL: origin altitude - z (AMSL; ArduSub's origin is the surface, altitude 0);
    LOCAL_NED: z (down). None for frames without a depth (terrain-relative, others)."""
    if item.frame in RELATIVE_ALT_FRAMES:
        return 0.0 - item.z
    if item.frame in AMSL_FRAMES:
        return origin_alt_m - item.z
    if item.frame == MAV_FRAME_LOCAL_NED:
        return item.z
    return None


def describe_command(command: int) -> str:
    """`"16 (NAV_WAYPOINT)"` for the commands this module names, `"183"` style otherwise."""
    name = _COMMAND_NAMES.get(command)
    return f"{command} ({name})" if name else str(command)


def describe_frame(frame: int) -> str:
    """`"3 (GLOBAL_RELATIVE_ALT)"` for known frames, the bare number otherwise."""
    name = _FRAME_NAMES.get(frame)
    return f"{frame} ({name})" if name else str(frame)


def deg_to_e7(deg: float) -> int:
    """Degrees -> 1e-7 degrees, rounded to nearest (never truncated, unlike MAVProxy's `int()`).

    Raises `ValueError` for NaN or infinity. The range is checked by `MissionItem`.
    """
    if not math.isfinite(deg):
        raise ValueError(f"cannot convert a non-finite angle ({deg!r} deg) to 1e-7 degrees")
    return round(deg * E7_PER_DEG)


def e7_to_deg(e7: int) -> float:
    """1e-7 degrees -> degrees. Division (not `* 1e-7`) so that `deg_to_e7` inverts it exactly."""
    return e7 / E7_PER_DEG


_INT_FIELDS: Final = (
    ("seq", 0, 0xFFFF),
    ("frame", 0, 0xFF),
    ("command", 0, 0xFFFF),
    ("current", 0, 0xFF),
    ("autocontinue", 0, 0xFF),
    ("x", _INT32_MIN, _INT32_MAX),
    ("y", _INT32_MIN, _INT32_MAX),
    ("mission_type", 0, 0xFF),
)
_FLOAT_FIELDS: Final = ("param1", "param2", "param3", "param4", "z")


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionItem:
    """One MISSION_ITEM_INT, field for field (see the module table for units)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MAV_MISSION_TYPE_MISSION

    def __post_init__(self) -> None:
        for name, low, high in _INT_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise MissionError(f"{name} must be an integer, got {value!r}")
            if not low <= value <= high:
                raise MissionError(f"{name} = {value} is outside [{low}, {high}]")
        for name in _FLOAT_FIELDS:
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise MissionError(f"{name} must be a number, got {value!r}")
            if math.isinf(value):
                # NaN is MAVLink's "unset"; infinity has no meaning and no JSON form.
                raise MissionError(f"{name} must not be infinite")
            object.__setattr__(self, name, float(value))
        if xy_is_position(self.command):
            if abs(self.x) > MAX_LAT_E7:
                raise MissionError(
                    f"latitude {e7_to_deg(self.x)!r} deg is outside [-90, 90] "
                    f"(item {self.seq}, command {describe_command(self.command)})"
                )
            if abs(self.y) > MAX_LON_E7:
                raise MissionError(
                    f"longitude {e7_to_deg(self.y)!r} deg is outside [-180, 180] "
                    f"(item {self.seq}, command {describe_command(self.command)})"
                )

    @classmethod
    def global_position(
        cls,
        *,
        seq: int,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        command: int = MAV_CMD_NAV_WAYPOINT,
        frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT,
        param1: float = 0.0,
        param2: float = 0.0,
        param3: float = 0.0,
        param4: float = 0.0,
    ) -> MissionItem:
        """A positional item (default NAV_WAYPOINT, frame 3) from degrees and metres."""
        return cls(
            seq=seq,
            frame=frame,
            command=command,
            current=0,
            autocontinue=1,
            param1=param1,
            param2=param2,
            param3=param3,
            param4=param4,
            x=deg_to_e7(lat_deg),
            y=deg_to_e7(lon_deg),
            z=alt_m,
        )

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (meaningful when `xy_is_position(command)`)."""
        return e7_to_deg(self.x)

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (meaningful when `xy_is_position(command)`)."""
        return e7_to_deg(self.y)

    @property
    def is_nav(self) -> bool:
        """A navigation command (`is_nav_command`)."""
        return is_nav_command(self.command)

    @property
    def is_global_frame(self) -> bool:
        """x/y/z are geodetic (one of `GLOBAL_FRAMES`)."""
        return self.frame in GLOBAL_FRAMES


@dataclass(frozen=True, slots=True)
class Mission:
    """A mission as ArduPilot stores it: home at seq 0, then the items at seq 1..n.

    `seq` is positional, so the constructor renumbers (home -> 0, `items[i]` -> i + 1): a
    mission can be built by slicing or inserting items. Items received over the wire or read
    from a file go through `from_items`, which checks their numbering instead.
    """

    home: MissionItem
    items: tuple[MissionItem, ...] = field(default=())

    def __post_init__(self) -> None:
        items = tuple(self.items)
        if self.home.seq != 0:
            object.__setattr__(self, "home", replace(self.home, seq=0))
        object.__setattr__(
            self,
            "items",
            tuple(
                item if item.seq == i else replace(item, seq=i) for i, item in enumerate(items, 1)
            ),
        )
        for item in self.items:
            if item.mission_type != self.home.mission_type:
                raise MissionError(
                    f"item {item.seq} has mission_type {item.mission_type}, but home has "
                    f"{self.home.mission_type}: one mission holds one mission_type"
                )

    @classmethod
    def from_items(cls, items: Iterable[MissionItem]) -> Mission:
        """The mission whose items (home first) are numbered 0..n-1 in order.

        Raises `MissionError` for an empty sequence (no home) or the first item whose `seq`
        is not its position.
        """
        listed = list(items)
        if not listed:
            raise MissionError("a mission needs at least its home item (seq 0)")
        for position, item in enumerate(listed):
            if item.seq != position:
                raise MissionError(
                    f"item at position {position} has seq {item.seq}, expected {position} "
                    "(items must be numbered 0..n-1 in order, home first)"
                )
        return cls(home=listed[0], items=tuple(listed[1:]))

    def all_items(self) -> tuple[MissionItem, ...]:
        """Home then the items, numbered 0..n-1: what MISSION_COUNT / MISSION_ITEM_INT carry."""
        return (self.home, *self.items)

    @property
    def count(self) -> int:
        """MISSION_COUNT.count: the items plus home (ArduPilot counts home)."""
        return len(self.items) + 1
