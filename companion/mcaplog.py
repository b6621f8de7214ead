"""MCAP run logs: the writer and reader of ARCHITECTURE.md's "MCAP log contract".

JSON messages on channels with JSON Schemas (schema encoding `jsonschema`, message encoding
`json`), so that Foxglove opens the files without plugins; raw MAVLink frames on schemaless
channels (message encoding `mavlink`).

| topic | schema | content |
|---|---|---|
| `/sim/state` | `selos.SimState` | ground truth; u, v over ground, u_r, v_r through water |
| `/guidance/state` | `selos.GuidanceState` | guidance output and current estimate, each step |
| `/guidance/event` | `selos.GuidanceEvent` | a leg the current makes infeasible, or feasible |
| `/mission/path` | `selos.Path` | `waypoints_ned_m` [[north, east], ...], zeroth waypoint first |
| `/run/info` | `selos.RunInfo` | what was run (scenario, law, limits); open-ended |
| `/vehicle/pose` | `foxglove.PoseInFrame` | ENU (x east, y north, z up), see `pose_message` |
| `/vehicle/location` | `foxglove.LocationFix` | lat/lon in degrees, altitude in m |
| `/mavlink/raw` | none (`mavlink`) | every frame, whole; channel metadata `direction`, `link` |

Other topics need `LogWriter.register` first. JSON has no NaN: NaN and infinities (MAVLink's
"unknown") are written as `null`, so number fields may be null.

Foxglove compatibility: Foxglove's JSON-Schema reader (`parseJsonSchema` in
`@foxglove/mcap-support`, also in Lichtblick) accepts a property only with a single `type`
out of object/array/number/integer/string/boolean, and an array only of scalars or objects;
anything else makes the whole topic unreadable. So nullable numbers are declared `number`,
the covariance type is an `integer` enum (the official schema uses a `oneOf` without a
type), and the `[north, east]` pairs of `selos.Path` are declared under
`patternProperties`, which JSON-Schema validators check and Foxglove does not read.

Crash safety: messages are collected into chunks of at most `DEFAULT_CHUNK_SIZE_BYTES`
(256 KiB) and a chunk is also closed and flushed to the OS whenever the log time has moved
by `DEFAULT_FLUSH_INTERVAL_NS` (1 s) since the last flush. `close()` (also on leaving the
`with` block, so on KeyboardInterrupt from SIGINT) writes the summary and footer. A process
killed without unwinding (default SIGTERM action, SIGKILL) leaves the header and every
flushed chunk; `read_log` reads such a file back with `complete=False`, losing at most the
last second of log time. A shell that wants SIGTERM to close the log cleanly turns it into an
exception (``signal.signal(SIGTERM, handler raising SystemExit)``). Nothing is fsync'ed: a
power cut may lose what the OS had not written yet.
"""

from __future__ import annotations

import enum
import io
import json
import math
import os
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Final, Literal

import zstandard
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from companion import __version__
from companion.core.feasibility import CurrentEvent, Supervision
from companion.core.guidance import GuidanceOutput
from companion.errors import SelosError

SIM_STATE_TOPIC: Final = "/sim/state"
GUIDANCE_STATE_TOPIC: Final = "/guidance/state"
GUIDANCE_EVENT_TOPIC: Final = "/guidance/event"
MISSION_PATH_TOPIC: Final = "/mission/path"
RUN_INFO_TOPIC: Final = "/run/info"
VEHICLE_POSE_TOPIC: Final = "/vehicle/pose"
VEHICLE_LOCATION_TOPIC: Final = "/vehicle/location"
MAVLINK_RAW_TOPIC: Final = "/mavlink/raw"

#: MCAP header profile of selos logs.
PROFILE: Final = "selos"
#: Name of the metadata record holding the run's `metadata`.
METADATA_NAME: Final = "selos"
SCHEMA_ENCODING: Final = "jsonschema"
MESSAGE_ENCODING: Final = "json"
MAVLINK_ENCODING: Final = "mavlink"
MAVLINK_DIRECTIONS: Final = ("in", "out")

#: Largest uncompressed chunk; bounds memory and, with the flush interval, the crash loss.
DEFAULT_CHUNK_SIZE_BYTES: Final = 256 * 1024
#: Log time between forced chunk flushes (1 s), so a killed writer loses at most that much.
DEFAULT_FLUSH_INTERVAL_NS: Final = 1_000_000_000

#: Foxglove frame ids of the pose and the location fix.
POSE_FRAME_ID: Final = "map"
LOCATION_FRAME_ID: Final = "base_link"

_NS_PER_S: Final = 1_000_000_000
#: The 8 bytes that open and close every MCAP file.
MCAP_MAGIC: Final = b"\x89MCAP0\r\n"
#: Every MCAP record starts with its opcode (uint8) and body length (uint64, little-endian).
_RECORD_PREFIX: Final = struct.Struct("<BQ")
_UINT64_MAX: Final = 2**64 - 1

JsonDict = dict[str, Any]


class LogError(SelosError, ValueError):
    """A log cannot be written as asked, or a file is not a readable selos MCAP log."""


# --- schemas ----------------------------------------------------------------------------------


def _field(json_type: str, description: str) -> JsonDict:
    return {"type": json_type, "description": description}


def _selos_schema(title: str, description: str, fields: Mapping[str, tuple[str, str]]) -> JsonDict:
    """A closed object schema (every field required, no others) from name -> (type, text)."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {name: _field(t, text) for name, (t, text) in fields.items()},
        "required": list(fields),
        "additionalProperties": False,
    }


_NULL_NOTE: Final = "; null when unknown"

SIM_STATE_SCHEMA: Final[JsonDict] = _selos_schema(
    "selos.SimState",
    "Simulator ground truth (4 DOF: surge, sway, heave, yaw; NED). u, v: velocity over "
    "ground in body axes; u_r, v_r: velocity through the water",
    {
        "t_s": ("number", "simulated time [s]"),
        "north_m": ("number", "position north of the origin [m]"),
        "east_m": ("number", "position east of the origin [m]"),
        "yaw_rad": ("number", "heading psi, clockwise from north [rad]"),
        "u_m_s": ("number", "surge velocity over ground [m/s]"),
        "v_m_s": ("number", "sway velocity over ground [m/s]"),
        "r_rad_s": ("number", "yaw rate [rad/s]"),
        "u_r_m_s": ("number", "surge velocity through the water [m/s]"),
        "v_r_m_s": ("number", "sway velocity through the water [m/s]"),
        "tau_x_n": ("number", "surge force applied [N]"),
        "tau_n_nm": ("number", "yaw moment applied [N m]"),
        "current_north_m_s": ("number", "ocean current towards north [m/s]"),
        "current_east_m_s": ("number", "ocean current towards east [m/s]"),
        "down_m": ("number", "depth below the surface, >= 0 [m]"),
        "w_m_s": ("number", "heave velocity, down positive [m/s]"),
    },
)

GUIDANCE_STATE_SCHEMA: Final[JsonDict] = _selos_schema(
    "selos.GuidanceState",
    "Guidance output at one step (path-following errors and commands)",
    {
        "t_s": ("number", "vehicle time [s]"),
        "leg": ("integer", "index of the active leg, as numbered by the guidance"),
        "finished": ("boolean", "the final waypoint has been reached"),
        "cross_track_m": (
            "number",
            "cross-track error y_e, positive to starboard [m]" + _NULL_NOTE,
        ),
        "along_track_m": ("number", "along-track distance s from the leg start [m]" + _NULL_NOTE),
        "radius_m": ("number", "LOS circle radius R [m]" + _NULL_NOTE),
        "lookahead_m": ("number", "lookahead distance Delta along the leg [m]" + _NULL_NOTE),
        "course_cmd_rad": ("number", "desired course over ground chi_d [rad]" + _NULL_NOTE),
        "sideslip_rad": ("number", "sideslip (crab) angle beta compensated [rad]" + _NULL_NOTE),
        "heading_cmd_rad": ("number", "heading command psi_cmd [rad]" + _NULL_NOTE),
        "surge_cmd_m_s": ("number", "surge speed command [m/s]" + _NULL_NOTE),
        "law": ("string", "guidance law name (selos, selos_continuous, elos, ...)"),
        "depth_m": ("number", "measured depth [m]" + _NULL_NOTE),
        "depth_cmd_m": (
            "number",
            "depth the profile commands here [m]; null when the mission has no depths",
        ),
        "depth_error_m": ("number", "depth - depth_cmd, positive too deep [m]" + _NULL_NOTE),
    },
)
#: The depth fields (docs/MODEL.md §10) and /sim/state's heave are optional: logs written before
#: them, and hand-built messages, stay valid.
_OPTIONAL_FIELDS: Final = {
    "selos.SimState": ("down_m", "w_m_s"),
    "selos.GuidanceState": ("depth_m", "depth_cmd_m", "depth_error_m"),
}
for _schema_ in (SIM_STATE_SCHEMA, GUIDANCE_STATE_SCHEMA):
    _schema_["required"] = [
        k for k in _schema_["required"] if k not in _OPTIONAL_FIELDS[_schema_["title"]]
    ]

#: Optional `/guidance/state` fields: the current supervisor (docs/MODEL.md §9), present in
#: companion and offline runs, absent from the bridge's AUTO guidance.
CURRENT_STATE_FIELDS: Final[dict[str, tuple[str, str]]] = {
    "current_north_m_s": ("number", "estimated current towards north [m/s]"),
    "current_east_m_s": ("number", "estimated current towards east [m/s]"),
    "current_speed_m_s": ("number", "estimated current speed [m/s]"),
    "current_direction_rad": (
        "number",
        "estimated current direction, towards, clockwise from north, [0, 2 pi) [rad]",
    ),
    "current_valid": ("boolean", "both components of the estimate are observed"),
    "current_source": ("string", "water_track, sway_rls or none"),
    "leg_infeasible": ("boolean", "the active leg cannot be made good in this current"),
    "holding": ("boolean", "the hold policy steers (heading and surge commands are its)"),
    "speed_made_good_m_s": ("number", "ground speed made good along the leg, low-passed [m/s]"),
    "speed_made_good_max_m_s": (
        "number",
        "best speed made good the estimate allows on the line [m/s]" + _NULL_NOTE,
    ),
}
GUIDANCE_STATE_SCHEMA["properties"].update(
    {name: _field(t, text) for name, (t, text) in CURRENT_STATE_FIELDS.items()}
)

GUIDANCE_EVENT_SCHEMA: Final[JsonDict] = _selos_schema(
    "selos.GuidanceEvent",
    "A change of a leg's feasibility in the current (docs/MODEL.md §9)",
    {
        "t_s": ("number", "vehicle time [s]"),
        "kind": ("string", "infeasible or feasible"),
        "leg": ("integer", "index of the leg, as numbered by the guidance"),
        "leg_label": ("string", "the leg named by the mission waypoint it heads for"),
        "policy": ("string", "hold, skip or warn"),
        "speed_made_good_m_s": ("number", "ground speed made good along the leg [m/s]"),
        "speed_made_good_max_m_s": (
            "number",
            "best speed made good the estimate allows [m/s]" + _NULL_NOTE,
        ),
        "current_speed_m_s": ("number", "estimated current speed [m/s]"),
        "current_direction_deg": ("number", "estimated current direction, towards [deg]"),
        "text": ("string", "what the operator was told"),
    },
)

_WAYPOINTS_NED_M_SCHEMA: Final[JsonDict] = {
    "type": "array",
    "description": "the polyline followed, zeroth waypoint first: [north_m, east_m] pairs",
    "items": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
}

PATH_SCHEMA: Final[JsonDict] = {
    "title": "selos.Path",
    "description": "The path followed, in local NED about the origin",
    "type": "object",
    "properties": {
        "origin_lat_deg": _field("number", "latitude of the NED origin [deg]"),
        "origin_lon_deg": _field("number", "longitude of the NED origin [deg]"),
    },
    # Declared here rather than under "properties": Foxglove's reader rejects arrays of
    # arrays (module docstring) and only reads "properties"; validators check both.
    "patternProperties": {"^waypoints_ned_m$": _WAYPOINTS_NED_M_SCHEMA},
    "required": ["waypoints_ned_m"],
    "additionalProperties": False,
}

RUN_INFO_SCHEMA: Final[JsonDict] = {
    "title": "selos.RunInfo",
    "description": "What was run: scenario, guidance law and the limits the metrics need",
    "type": "object",
    "properties": {
        "scenario": _field("string", "scenario name"),
        "vehicle": _field("string", "vehicle name"),
        "law": _field("string", "guidance law name"),
        "sideslip": _field("boolean", "sideslip compensation on"),
        "tau_x_max_n": _field("number", "surge force limit [N]"),
        "tau_n_max_nm": _field("number", "yaw moment limit [N m]"),
        "origin_lat_deg": _field("number", "latitude of the NED origin [deg]"),
        "origin_lon_deg": _field("number", "longitude of the NED origin [deg]"),
        "duration_s": _field("number", "run duration [s]"),
        "step_s": _field("number", "simulation step [s]"),
        "guidance_rate_hz": _field("number", "guidance rate [Hz]"),
        "currents_policy": _field("string", "infeasible-current policy (docs/MODEL.md §9)"),
        "max_speed_m_s": _field("number", "top speed through the water assumed [m/s]"),
    },
}

_TIME_SCHEMA: Final[JsonDict] = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}


def _vector3(description: str) -> JsonDict:
    return {
        "title": "foxglove.Vector3",
        "description": description,
        "type": "object",
        "properties": {
            "x": _field("number", "x coordinate length"),
            "y": _field("number", "y coordinate length"),
            "z": _field("number", "z coordinate length"),
        },
        "required": ["x", "y", "z"],
    }


#: The official `foxglove.PoseInFrame` JSON Schema (its required fields).
POSE_IN_FRAME_SCHEMA: Final[JsonDict] = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of pose"},
        "frame_id": _field("string", "Frame of reference for pose position and orientation"),
        "pose": {
            "title": "foxglove.Pose",
            "description": "Pose in 3D space",
            "type": "object",
            "properties": {
                "position": _vector3("Point denoting position in 3D space"),
                "orientation": {
                    "title": "foxglove.Quaternion",
                    "description": "Quaternion denoting orientation in 3D space",
                    "type": "object",
                    "properties": {
                        "x": _field("number", "x value"),
                        "y": _field("number", "y value"),
                        "z": _field("number", "z value"),
                        "w": _field("number", "w value"),
                    },
                    "required": ["x", "y", "z", "w"],
                },
            },
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}

#: The official `foxglove.LocationFix` JSON Schema (its required fields); the covariance type
#: is an integer enum instead of a typeless `oneOf` (module docstring).
LOCATION_FIX_SCHEMA: Final[JsonDict] = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of the message"},
        "frame_id": _field(
            "string",
            "Frame for the sensor. Latitude and longitude readings are at the origin of the frame.",
        ),
        "latitude": _field("number", "Latitude in degrees"),
        "longitude": _field("number", "Longitude in degrees"),
        "altitude": _field("number", "Altitude in meters"),
        "position_covariance": {
            "type": "array",
            "items": {"type": "number"},
            "minItems": 9,
            "maxItems": 9,
            "description": "Position covariance (m^2) defined relative to a tangential plane "
            "through the reported position. The components are East, North, and Up (ENU), in "
            "row-major order.",
        },
        "position_covariance_type": {
            "title": "foxglove.PositionCovarianceType",
            "type": "integer",
            "enum": [0, 1, 2, 3],
            "description": "Type of position covariance: 0 UNKNOWN, 1 APPROXIMATED, "
            "2 DIAGONAL_KNOWN, 3 KNOWN",
        },
    },
    "required": [
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    ],
}

#: Topics registered on first use: topic -> (schema name, JSON Schema).
PREDEFINED_TOPICS: Final[Mapping[str, tuple[str, JsonDict]]] = {
    SIM_STATE_TOPIC: ("selos.SimState", SIM_STATE_SCHEMA),
    GUIDANCE_STATE_TOPIC: ("selos.GuidanceState", GUIDANCE_STATE_SCHEMA),
    GUIDANCE_EVENT_TOPIC: ("selos.GuidanceEvent", GUIDANCE_EVENT_SCHEMA),
    MISSION_PATH_TOPIC: ("selos.Path", PATH_SCHEMA),
    RUN_INFO_TOPIC: ("selos.RunInfo", RUN_INFO_SCHEMA),
    VEHICLE_POSE_TOPIC: ("foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA),
    VEHICLE_LOCATION_TOPIC: ("foxglove.LocationFix", LOCATION_FIX_SCHEMA),
}


# --- message helpers --------------------------------------------------------------------------


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise LogError(f"{name} must be finite, got {value!r}")
    return float(value)


def foxglove_time(t_s: float) -> JsonDict:
    """Foxglove `time` {sec, nsec} of t_s >= 0 seconds, rounded to the nanosecond."""
    if _finite("t_s", t_s) < 0.0:
        raise LogError(f"t_s must be >= 0 for a Foxglove timestamp, got {t_s!r}")
    sec, nsec = divmod(round(t_s * _NS_PER_S), _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def enu_yaw_from_ned_heading(yaw_rad: float) -> float:
    """ENU yaw (from east, counter-clockwise) of NED heading psi: pi/2 - psi, in [-pi, pi]."""
    return math.remainder(math.pi / 2.0 - yaw_rad, math.tau)


def pose_message(
    t_s: float,
    north_m: float,
    east_m: float,
    down_m: float,
    yaw_rad: float,
    *,
    frame_id: str = POSE_FRAME_ID,
) -> JsonDict:
    """A `foxglove.PoseInFrame` in ENU of a NED position and heading (yaw only, 3 DOF).

    x = east, y = north, z = -down; orientation = rotation about z by the ENU yaw
    pi/2 - psi: (0, 0, sin(yaw/2), cos(yaw/2)). Heading north (psi = 0) faces +y.
    """
    yaw_enu = enu_yaw_from_ned_heading(_finite("yaw_rad", yaw_rad))
    return {
        "timestamp": foxglove_time(t_s),
        "frame_id": frame_id,
        "pose": {
            "position": {"x": east_m, "y": north_m, "z": 0.0 - down_m},
            "orientation": {
                "x": 0.0,
                "y": 0.0,
                "z": math.sin(0.5 * yaw_enu),
                "w": math.cos(0.5 * yaw_enu),
            },
        },
    }


def location_message(
    t_s: float,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    *,
    frame_id: str = LOCATION_FRAME_ID,
) -> JsonDict:
    """A `foxglove.LocationFix` (covariance unknown: 9 zeros, type 0).

    `alt_m` is the altitude of the caller's datum (for a sub, -depth about the origin).
    """
    return {
        "timestamp": foxglove_time(t_s),
        "frame_id": frame_id,
        "latitude": lat_deg,
        "longitude": lon_deg,
        "altitude": alt_m,
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,
    }


def path_message(
    waypoints_ned_m: Sequence[Sequence[float]],
    *,
    origin_lat_deg: float | None = None,
    origin_lon_deg: float | None = None,
) -> JsonDict:
    """A `selos.Path` message; the origin keys are left out when None."""
    message: JsonDict = {"waypoints_ned_m": [[float(n), float(e)] for n, e in waypoints_ned_m]}
    if origin_lat_deg is not None:
        message["origin_lat_deg"] = origin_lat_deg
    if origin_lon_deg is not None:
        message["origin_lon_deg"] = origin_lon_deg
    return message


def _jsonable(value: Any) -> Any:
    """`value` with every non-finite float replaced by None (JSON null)."""
    if isinstance(value, float):  # numpy.float64 included
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    return value


def _json_default(value: Any) -> Any:
    """json.dumps fallback: numpy scalars and arrays, enums."""
    if isinstance(value, enum.Enum):
        return _jsonable(value.value)
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return _jsonable(tolist())
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


def _encode(topic: str, message: Mapping[str, Any]) -> bytes:
    try:
        text = json.dumps(
            _jsonable(message), allow_nan=False, separators=(",", ":"), default=_json_default
        )
    except (TypeError, ValueError) as exc:
        raise LogError(f"{topic}: message cannot be written as JSON: {exc}") from None
    return text.encode("utf-8")


# --- writer -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class _Topic:
    channel_id: int
    schema_name: str
    schema: JsonDict
    required: frozenset[str]
    #: Allowed field names and patterns; None when the schema allows additional properties.
    allowed: frozenset[str] | None
    patterns: tuple[re.Pattern[str], ...]

    def check(self, topic: str, message: Mapping[str, Any]) -> None:
        missing = self.required.difference(message)
        if missing:
            raise LogError(
                f"{topic}: message lacks required field(s) {', '.join(sorted(missing))} "
                f"of {self.schema_name}"
            )
        if self.allowed is not None:
            unknown = [
                key
                for key in message
                if key not in self.allowed and not any(p.search(key) for p in self.patterns)
            ]
            if unknown:
                raise LogError(
                    f"{topic}: unknown field(s) {', '.join(sorted(unknown))} for {self.schema_name}"
                )


class LogWriter:
    """Writes a selos MCAP log; a context manager, `close()` is idempotent. Not thread-safe:
    a process writing from several threads serialises the calls itself.

    `metadata` (str -> str, e.g. the command line and scenario) goes into a metadata record
    named `METADATA_NAME`. `chunk_size_bytes` and `flush_interval_ns` bound what a killed
    process loses (module docstring); `flush_interval_ns=None` flushes by size only.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        profile: str = PROFILE,
        metadata: Mapping[str, str] | None = None,
        chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
        flush_interval_ns: int | None = DEFAULT_FLUSH_INTERVAL_NS,
    ) -> None:
        self._path = os.fspath(path)
        metadata = dict(metadata or {})
        for key, value in metadata.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise LogError(f"metadata must map str to str, got {key!r}: {value!r}")
        if chunk_size_bytes <= 0:
            raise LogError(f"chunk_size_bytes must be > 0, got {chunk_size_bytes}")
        if flush_interval_ns is not None and flush_interval_ns <= 0:
            raise LogError(f"flush_interval_ns must be None or > 0, got {flush_interval_ns}")
        try:
            self._file: IO[bytes] = open(self._path, "wb")  # noqa: SIM115  (closed in close())
        except OSError as exc:
            raise LogError(f"{self._path}: cannot create log: {exc.strerror or exc}") from None
        try:
            self._writer = Writer(
                self._file, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD
            )
            self._writer.start(profile=profile, library=f"selos {__version__} (mcap-python)")
            if metadata:
                self._writer.add_metadata(METADATA_NAME, metadata)
            self._file.flush()  # the header is on disk before the first message
        except BaseException:
            self._file.close()
            raise
        self._flush_interval_ns = flush_interval_ns
        self._last_flush_ns: int | None = None
        self._topics: dict[str, _Topic] = {}
        self._mavlink_channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False

    @property
    def path(self) -> str:
        return self._path

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()

    def _check_open(self) -> None:
        if self._closed:
            raise LogError(f"{self._path}: the log is closed")

    def register(self, topic: str, schema_name: str, json_schema: Mapping[str, Any]) -> None:
        """Declare a JSON topic with its JSON Schema (an object schema with `properties`).

        Registering a topic again with the same schema does nothing; with another, or a
        predefined topic with a schema other than its own, raises `LogError`.
        """
        self._check_open()
        if topic == MAVLINK_RAW_TOPIC:
            raise LogError(f"{topic} is written with write_mavlink(), not registered")
        schema = dict(json_schema)
        if schema.get("type") != "object" or not isinstance(schema.get("properties"), Mapping):
            raise LogError(f"{topic}: the JSON Schema must be an object schema with 'properties'")
        existing = self._topics.get(topic)
        if existing is not None:
            if (existing.schema_name, existing.schema) == (schema_name, schema):
                return
            raise LogError(f"{topic} is already registered with schema {existing.schema_name}")
        predefined = PREDEFINED_TOPICS.get(topic)
        if predefined is not None and predefined != (schema_name, schema):
            raise LogError(f"{topic} is predefined with schema {predefined[0]}")
        schema_id = self._writer.register_schema(
            name=schema_name,
            encoding=SCHEMA_ENCODING,
            data=json.dumps(schema, allow_nan=False).encode("utf-8"),
        )
        channel_id = self._writer.register_channel(
            topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id
        )
        closed = schema.get("additionalProperties") is False
        self._topics[topic] = _Topic(
            channel_id=channel_id,
            schema_name=schema_name,
            schema=schema,
            required=frozenset(schema.get("required", ())),
            allowed=frozenset(schema["properties"]) if closed else None,
            patterns=tuple(re.compile(p) for p in schema.get("patternProperties", {})),
        )

    def write(self, topic: str, log_time_ns: int, message: Mapping[str, Any]) -> None:
        """Write one JSON message; predefined topics are registered on first use.

        The message must have the schema's required fields (and no others if the schema is
        closed); NaN and infinities become null.
        """
        self._check_open()
        entry = self._topics.get(topic)
        if entry is None:
            if topic not in PREDEFINED_TOPICS:
                raise LogError(
                    f"topic {topic!r} is not registered: call register(topic, schema_name, "
                    "json_schema) first"
                )
            self.register(topic, *PREDEFINED_TOPICS[topic])
            entry = self._topics[topic]
        if not isinstance(message, Mapping):
            raise LogError(f"{topic}: a message must be a mapping, got {type(message).__name__}")
        entry.check(topic, message)
        self._add(entry.channel_id, log_time_ns, _encode(topic, message))

    def write_mavlink(
        self,
        log_time_ns: int,
        raw_bytes: bytes | bytearray | memoryview,
        direction: Literal["in", "out"],
        link: str,
    ) -> None:
        """Write one whole MAVLink frame on `/mavlink/raw` (one channel per direction, link)."""
        self._check_open()
        if direction not in MAVLINK_DIRECTIONS:
            raise LogError(f"direction must be 'in' or 'out', got {direction!r}")
        if not isinstance(link, str) or not link:
            raise LogError(f"link must be a non-empty string, got {link!r}")
        data = bytes(raw_bytes)
        if not data:
            raise LogError("an empty MAVLink frame cannot be logged")
        channel_id = self._mavlink_channels.get((direction, link))
        if channel_id is None:
            channel_id = self._writer.register_channel(
                topic=MAVLINK_RAW_TOPIC,
                message_encoding=MAVLINK_ENCODING,
                schema_id=0,
                metadata={"direction": direction, "link": link},
            )
            self._mavlink_channels[(direction, link)] = channel_id
        self._add(channel_id, log_time_ns, data)

    def _add(self, channel_id: int, log_time_ns: int, data: bytes) -> None:
        if (
            not isinstance(log_time_ns, int)
            or isinstance(log_time_ns, bool)
            or not 0 <= log_time_ns <= _UINT64_MAX
        ):
            raise LogError(f"log_time_ns must be an integer in [0, 2**64), got {log_time_ns!r}")
        sequence = self._sequence.get(channel_id, 0) + 1
        self._sequence[channel_id] = sequence
        self._writer.add_message(
            channel_id=channel_id,
            log_time=log_time_ns,
            data=data,
            publish_time=log_time_ns,
            sequence=sequence & 0xFFFFFFFF,
        )
        if self._flush_interval_ns is None:
            return
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif abs(log_time_ns - self._last_flush_ns) >= self._flush_interval_ns:
            # abs(): a clock that jumps back (a second pass over the run, a reboot) flushes too
            self.flush()
            self._last_flush_ns = log_time_ns

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written to the OS (no fsync)."""
        self._check_open()
        self._writer.flush()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated

    def close(self) -> None:
        """Write the summary and footer and close the file; later calls do nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it unannotated
        finally:
            self._file.close()


# --- reader -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class MavlinkFrame:
    """One logged MAVLink frame, whole, with the direction and link of its channel."""

    log_time_ns: int
    direction: str
    link: str
    data: bytes


@dataclass(frozen=True, slots=True)
class LoggedRun:
    """A selos MCAP log read back.

    `messages` maps each JSON topic to its (log_time_ns, message) pairs in the order they
    were written; `schemas` maps it to its schema name. `complete` is False when the file
    ends before its footer (the writer was killed): everything up to the last flushed chunk
    is there.
    """

    path: str
    profile: str
    library: str
    metadata: Mapping[str, str]
    schemas: Mapping[str, str]
    messages: Mapping[str, list[tuple[int, JsonDict]]]
    mavlink: tuple[MavlinkFrame, ...]
    complete: bool

    @property
    def topics(self) -> tuple[str, ...]:
        """The JSON topics that have messages, sorted."""
        return tuple(sorted(self.messages))

    def topic(self, name: str) -> list[tuple[int, JsonDict]]:
        """The (log_time_ns, message) pairs of topic `name`; empty if it has none."""
        return self.messages.get(name, [])


def read_log(path: str | os.PathLike[str]) -> LoggedRun:
    """Read a selos MCAP log, complete or cut short.

    Reads the records in one linear pass rather than through the summary section: a killed
    writer leaves no summary, and `mcap`'s seeking reader then fails on the missing footer
    instead of falling back (and its linear fallback sorts, so it raises before yielding
    anything when the file ends mid-record). The pass stops at the last whole top-level
    record, so a file that simply ends early (mid-chunk, mid-summary, without its footer or
    closing magic) is returned with `complete=False`. A file that is not MCAP, ends before
    its header, or is inconsistent within its whole records (bad CRC, undecodable chunk or
    JSON, message on an unknown channel) raises `LogError`. The whole file is read into
    memory (the decoded messages are larger anyway).
    """
    source = os.fspath(path)
    try:
        data = Path(source).read_bytes()
    except OSError as exc:
        raise LogError(f"{source}: cannot read log: {exc.strerror or exc}") from None
    if len(data) >= len(MCAP_MAGIC) and not data.startswith(MCAP_MAGIC):
        raise LogError(f"{source}: not an MCAP file (bad magic)")
    return _read_records(data, source)


def _whole_records_end(data: bytes) -> int:
    """Offset just past the last whole top-level record (at most up to the footer)."""
    position = len(MCAP_MAGIC)
    while position + _RECORD_PREFIX.size <= len(data):
        opcode, length = _RECORD_PREFIX.unpack_from(data, position)
        end = position + _RECORD_PREFIX.size + length
        if end > len(data):
            break  # the record the writer was writing when it stopped
        position = end
        if opcode == Opcode.FOOTER:
            break
    return position


def _read_records(data: bytes, source: str) -> LoggedRun:
    header: Header | None = None
    channels: dict[int, Channel] = {}
    schema_names: dict[int, str] = {}
    schemas: dict[str, str] = {}
    messages: dict[str, list[tuple[int, JsonDict]]] = {}
    mavlink: list[MavlinkFrame] = []
    metadata: dict[str, str] = {}
    footer = False
    end = _whole_records_end(data)
    stream = io.BytesIO(data[:end])
    records = StreamReader(stream, validate_crcs=True).records
    while not footer:
        try:
            record = next(records)
        except EndOfFile:
            if header is None:
                raise LogError(f"{source}: not an MCAP log: it ends before its header") from None
            if stream.tell() != end:  # a record's content overran its own length
                raise LogError(
                    f"{source}: corrupt MCAP log: a record overruns its length"
                ) from None
            break  # cut short (writer killed): keep the whole records
        # lz4 reports a corrupt frame as RuntimeError; the rest come as McapError / ValueError
        # (CRCValidationError, bad UTF-8) / struct.error / zstandard.ZstdError.
        except (McapError, ValueError, struct.error, zstandard.ZstdError, RuntimeError) as exc:
            raise LogError(f"{source}: corrupt MCAP log: {exc}") from None
        if isinstance(record, Header):
            header = record
        elif isinstance(record, Schema):
            schema_names[record.id] = record.name
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            _read_message(source, record, channels, schema_names, schemas, messages, mavlink)
        elif isinstance(record, Metadata):
            if record.name == METADATA_NAME:
                metadata.update(record.metadata)
        elif isinstance(record, Footer):
            footer = True  # stop before StreamReader checks the closing magic: we do
    if header is None:
        raise LogError(f"{source}: not an MCAP log: no header")
    complete = footer and data[end : end + len(MCAP_MAGIC)] == MCAP_MAGIC
    return LoggedRun(
        path=source,
        profile=header.profile,
        library=header.library,
        metadata=metadata,
        schemas=schemas,
        messages=messages,
        mavlink=tuple(mavlink),
        complete=complete,
    )


def _read_message(
    source: str,
    record: Message,
    channels: Mapping[int, Channel],
    schema_names: Mapping[int, str],
    schemas: dict[str, str],
    messages: dict[str, list[tuple[int, JsonDict]]],
    mavlink: list[MavlinkFrame],
) -> None:
    channel = channels.get(record.channel_id)
    if channel is None:
        raise LogError(
            f"{source}: corrupt MCAP log: message on unknown channel {record.channel_id}"
        )
    if channel.message_encoding == MAVLINK_ENCODING:
        mavlink.append(
            MavlinkFrame(
                log_time_ns=record.log_time,
                direction=channel.metadata.get("direction", ""),
                link=channel.metadata.get("link", ""),
                data=bytes(record.data),
            )
        )
        return
    if channel.message_encoding != MESSAGE_ENCODING:
        return  # not written by selos; nothing here decodes it
    try:
        message = json.loads(record.data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogError(
            f"{source}: {channel.topic} at log time {record.log_time} ns: not valid JSON: {exc}"
        ) from None
    if not isinstance(message, dict):
        raise LogError(
            f"{source}: {channel.topic} at log time {record.log_time} ns: not a JSON object"
        )
    schemas.setdefault(channel.topic, schema_names.get(channel.schema_id, ""))
    messages.setdefault(channel.topic, []).append((record.log_time, message))


def guidance_message(
    out: GuidanceOutput,
    law: str,
    supervision: Supervision | None = None,
    *,
    depth_m: float = math.nan,
    depth_cmd_m: float = math.nan,
) -> dict[str, Any]:
    """A `/guidance/state` message (ARCHITECTURE.md) from one guidance output; the same
    fields for offline, bridge (AUTO) and companion runs, plus `CURRENT_STATE_FIELDS` when
    the current supervisor ran (`supervision`). The depth fields (docs/MODEL.md §10) are NaN
    (null in the log) when unknown or, for `depth_cmd_m`, without a depth profile."""
    message = {
        "t_s": out.t_s,
        "leg": out.leg,
        "finished": out.finished,
        "cross_track_m": out.cross_track_m,
        "along_track_m": out.along_track_m,
        "radius_m": out.radius_m,
        "lookahead_m": out.lookahead_m,
        "course_cmd_rad": out.course_cmd_rad,
        "sideslip_rad": out.sideslip_rad,
        "heading_cmd_rad": out.heading_cmd_rad,
        "surge_cmd_m_s": out.surge_cmd_m_s,
        "law": law,
        "depth_m": depth_m,
        "depth_cmd_m": depth_cmd_m,
        "depth_error_m": depth_m - depth_cmd_m,
    }
    if supervision is not None:
        est = supervision.estimate
        feas = supervision.feasibility
        message.update(
            {
                "current_north_m_s": est.north_m_s,
                "current_east_m_s": est.east_m_s,
                "current_speed_m_s": est.speed_m_s,
                "current_direction_rad": est.direction_rad,
                "current_valid": est.valid,
                "current_source": est.source.value,
                "leg_infeasible": feas.infeasible,
                "holding": supervision.holding,
                "speed_made_good_m_s": _or_none(feas.measured_smg_m_s),
                "speed_made_good_max_m_s": _or_none(feas.predicted_smg_m_s),
            }
        )
    return message


def _or_none(value: float) -> float | None:
    """None for NaN and infinities (what JSON carries as null)."""
    return value if math.isfinite(value) else None


def guidance_event_message(event: CurrentEvent) -> dict[str, Any]:
    """A `/guidance/event` message from the current supervisor's event."""
    return {
        "t_s": event.t_s,
        "kind": event.kind,
        "leg": event.leg,
        "leg_label": event.leg_label,
        "policy": event.policy.value,
        "speed_made_good_m_s": _or_none(event.measured_smg_m_s),
        "speed_made_good_max_m_s": _or_none(event.predicted_smg_m_s),
        "current_speed_m_s": event.current_speed_m_s,
        "current_direction_deg": event.current_direction_deg,
        "text": event.text,
    }
