"""The log contract's topics and JSON Schemas (ARCHITECTURE.md "MCAP logs").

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
| `/vehicle/pose` | `foxglove.PoseInFrame` | ENU (x east, y north, z up), `messages.pose_message` |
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
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Final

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

NS_PER_S: Final = 1_000_000_000

JsonDict = dict[str, Any]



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
#: Optional `/guidance/state` fields: the mission's progress (companion runs;
#: companion/core/progress.py, docs/MAVLINK.md "Mission progress").
PROGRESS_STATE_FIELDS: Final[dict[str, tuple[str, str]]] = {
    "dtg_leg_m": ("number", "along-track distance to the end of the active leg [m]"),
    "dtg_mission_m": ("number", "distance to go to the end of the mission [m]"),
    "eta_leg_s": (
        "number",
        "time to the end of the active leg at the speed it can be made good [s]; null when "
        "it cannot be made good",
    ),
    "eta_mission_s": (
        "number",
        "time to the end of the mission [s]; null when a remaining leg cannot be made good",
    ),
    "eta_blocked_leg": (
        "integer",
        "the first remaining leg that cannot be made good in the estimate; -1: none",
    ),
}
GUIDANCE_STATE_SCHEMA["properties"].update(
    {name: _field(t, text) for name, (t, text) in PROGRESS_STATE_FIELDS.items()}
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

