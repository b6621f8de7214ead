"""The messages of the log contract's topics, built from the project's records.

Poses in ENU (Foxglove's convention) from NED, Foxglove times, `/mission/path`,
`/guidance/state` and `/guidance/event` from the guidance core's outputs, and the JSON
encoding every topic shares (non-finite floats as null, numpy values and enums unwrapped).
"""

from __future__ import annotations

import enum
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from companion.core.feasibility import CurrentEvent, Supervision
from companion.core.guidance import GuidanceOutput
from companion.core.progress import Progress
from companion.errors import LogError
from companion.logs.schemas import LOCATION_FRAME_ID, NS_PER_S, POSE_FRAME_ID, JsonDict

# --- message helpers --------------------------------------------------------------------------


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise LogError(f"{name} must be finite, got {value!r}")
    return float(value)


def foxglove_time(t_s: float) -> JsonDict:
    """Foxglove `time` {sec, nsec} of t_s >= 0 seconds, rounded to the nanosecond."""
    if _finite("t_s", t_s) < 0.0:
        raise LogError(f"t_s must be >= 0 for a Foxglove timestamp, got {t_s!r}")
    sec, nsec = divmod(round(t_s * NS_PER_S), NS_PER_S)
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


def encode_message(topic: str, message: Mapping[str, Any]) -> bytes:
    """`message` as compact JSON bytes (non-finite floats as null); LogError otherwise."""
    try:
        text = json.dumps(
            _jsonable(message), allow_nan=False, separators=(",", ":"), default=_json_default
        )
    except (TypeError, ValueError) as exc:
        raise LogError(f"{topic}: message cannot be written as JSON: {exc}") from None
    return text.encode("utf-8")



def guidance_message(
    out: GuidanceOutput,
    law: str,
    supervision: Supervision | None = None,
    *,
    depth_m: float = math.nan,
    depth_cmd_m: float = math.nan,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """A `/guidance/state` message (ARCHITECTURE.md) from one guidance output; the same
    fields for offline, bridge (AUTO) and companion runs, plus `CURRENT_STATE_FIELDS` when
    the current supervisor ran (`supervision`) and `PROGRESS_STATE_FIELDS` with the
    mission's `progress`. The depth fields (docs/MODEL.md §10) are NaN (null in the log)
    when unknown or, for `depth_cmd_m`, without a depth profile."""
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
    if progress is not None:
        message.update(
            {
                "dtg_leg_m": progress.dtg_leg_m,
                "dtg_mission_m": progress.dtg_mission_m,
                "eta_leg_s": _or_none(progress.eta_leg_s),
                "eta_mission_s": _or_none(progress.eta_mission_s),
                "eta_blocked_leg": -1 if progress.blocked_leg is None else progress.blocked_leg,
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
