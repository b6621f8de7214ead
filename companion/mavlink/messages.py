"""MAVLink messages the companion reads: identities, wire numbers, decoded records.

Every decoder turns a pymavlink message into a frozen record in SI units (STYLE.md practice
9); degrees, centi-units, millimetres and 1e-7 degrees exist only here, in `encode`, and in
the mission file readers. MAVLINK.md is the contract.

Identity (MAVLINK.md "Identities"): the companion is (vehicle sysid, compid 191
ONBOARD_COMPUTER), heartbeats as MAV_TYPE_ONBOARD_CONTROLLER / MAV_AUTOPILOT_INVALID at
1 Hz and addresses its commands to the autopilot's compid (1) explicitly.

Decoded telemetry:

| record | from | fields (unit, frame) |
|---|---|---|
| `Heartbeat` | HEARTBEAT | mode (ArduSub number), armed, system_status |
| `LocalPosition` | LOCAL_POSITION_NED | time_boot_ms, north/east/down_m, vel_*_m_s (ground) |
| `Attitude` | ATTITUDE | time_boot_ms, yaw_rad (from north, clockwise), yaw_rate_rad_s |
| (two floats) | VFR_HUD | airspeed (through the water), groundspeed (`decode_vfr_hud_speeds`) |
| `MissionCurrent` | MISSION_CURRENT | seq, total, mission_id (0: none or unsupported) |
| `GeoOrigin` | GPS_GLOBAL_ORIGIN / HOME_POSITION | lat_deg, lon_deg, alt_m |
| `CommandAck` | COMMAND_ACK | command, result |
| (name, value) | PARAM_VALUE | `decode_param_value` (the autopilot's) |
| `ParamSet` | PARAM_SET | name, value (as sent), param_type (to the companion's component) |
| (name, index) | PARAM_REQUEST_READ | `decode_param_request_read` (index -1: by name) |

pymavlink 2.4.50 predates the `mission_id` / `opaque_id` extension fields (MISSION_CURRENT,
MISSION_COUNT, MISSION_ACK); they are read from the frame's payload bytes here
(`_extension_uint32`), with MAVLink 2's trailing-zero truncation (absent == 0).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any, Final

from companion.errors import MissionError, SelosError
from companion.mavlink.enums import (
    EKF_CONST_POS_MODE,
    EKF_POS_HORIZ_ABS,
    MAV_MODE_FLAG_SAFETY_ARMED,
    SubMode,
)
from companion.missions.model import MissionItem, deg_to_e7, e7_to_deg, xy_is_position

# --- identities and numbers (MAVLINK.md) ------------------------------------------------------

#: MAV_COMP_ID_AUTOPILOT1: MAVSDK only treats compid 1 as an autopilot.
AUTOPILOT_COMPONENT_ID: Final = 1
#: MAV_COMP_ID_ONBOARD_COMPUTER.
COMPANION_COMPONENT_ID: Final = 191
#: Ground-station identity of `upload` / `download` (MAV_COMP_ID_MISSIONPLANNER).
GCS_SYSTEM_ID: Final = 255
GCS_COMPONENT_ID: Final = 190

MAV_TYPE_GCS: Final = 6
MAV_TYPE_ONBOARD_CONTROLLER: Final = 18
MAV_AUTOPILOT_INVALID: Final = 8
MAV_STATE_STANDBY: Final = 3
MAV_STATE_ACTIVE: Final = 4


MSG_ID_ATTITUDE: Final = 30
MSG_ID_LOCAL_POSITION_NED: Final = 32
MSG_ID_GPS_GLOBAL_ORIGIN: Final = 49
MSG_ID_HOME_POSITION: Final = 242
MSG_ID_VFR_HUD: Final = 74
#: NAMED_VALUE_FLOAT names are at most this long (MAVLink char[10]).
NAMED_VALUE_NAME_MAX: Final = 10
#: Parameter names are at most this long (PARAM_VALUE.param_id, char[16]).
PARAM_NAME_MAX: Final = 16

#: Position (bits 0-2), acceleration (6-8) and yaw_rate (11) ignored: velocity + yaw
#: (= 2503, MAVLINK.md, measured on ArduSub SITL).
VELOCITY_YAW_TYPE_MASK: Final = 0b1001_1100_0111
#: Acceleration (6-8) and yaw_rate (11) ignored: position + velocity + yaw (= 2496).
POSITION_VELOCITY_YAW_TYPE_MASK: Final = 0b1001_1100_0000

#: STATUSTEXT text field length (bytes).
STATUSTEXT_MAX_BYTES: Final = 50

#: m per mm (LOCAL_POSITION_NED is float m; GPS_GLOBAL_ORIGIN altitude is mm).
_M_PER_MM: Final = 1e-3


MAV_RESULT_NAMES: Final = {
    0: "ACCEPTED",
    1: "TEMPORARILY_REJECTED",
    2: "DENIED",
    3: "UNSUPPORTED",
    4: "FAILED",
    5: "IN_PROGRESS",
    6: "CANCELLED",
}
MAV_RESULT_ACCEPTED: Final = 0
MAV_RESULT_IN_PROGRESS: Final = 5


class PeerMessageError(SelosError, ValueError):
    """A peer sent a message whose content cannot be used (NaN position, bad mission item)."""


# --- decoded records --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat:
    system_id: int
    component_id: int
    mav_type: int
    autopilot: int
    mode: int
    armed: bool
    system_status: int

    @property
    def is_autopilot(self) -> bool:
        """A flight controller (not a GCS, companion or other onboard component)."""
        return (
            self.component_id == AUTOPILOT_COMPONENT_ID
            and self.autopilot != MAV_AUTOPILOT_INVALID
            and self.mav_type != MAV_TYPE_GCS
        )

    @property
    def guided_and_armed(self) -> bool:
        return self.armed and self.mode == SubMode.GUIDED


@dataclass(frozen=True, slots=True)
class LocalPosition:
    time_boot_ms: int
    north_m: float
    east_m: float
    down_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float


@dataclass(frozen=True, slots=True)
class Attitude:
    time_boot_ms: int
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class MissionCurrent:
    seq: int
    total: int
    mission_id: int


@dataclass(frozen=True, slots=True)
class GeoOrigin:
    """Where local NED is anchored: GPS_GLOBAL_ORIGIN (EKF origin) or HOME_POSITION."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    source: str


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: int

    @property
    def result_name(self) -> str:
        return MAV_RESULT_NAMES.get(self.result, f"result {self.result}")


def source_of(msg: Any) -> tuple[int, int]:
    """(sysid, compid) of a received message."""
    return int(msg.get_srcSystem()), int(msg.get_srcComponent())


def addressed_to(msg: Any, system_id: int, component_id: int) -> bool:
    """Whether a message with target fields is for (system_id, component_id) or broadcast."""
    target_system = getattr(msg, "target_system", 0)
    target_component = getattr(msg, "target_component", 0)
    return target_system in (0, system_id) and target_component in (0, component_id)


def decode_heartbeat(msg: Any) -> Heartbeat:
    sysid, compid = source_of(msg)
    return Heartbeat(
        system_id=sysid,
        component_id=compid,
        mav_type=int(msg.type),
        autopilot=int(msg.autopilot),
        mode=int(msg.custom_mode),
        armed=bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED),
        system_status=int(msg.system_status),
    )


def _finite_fields(msg: Any, names: tuple[str, ...]) -> None:
    for name in names:
        if not math.isfinite(getattr(msg, name)):
            raise PeerMessageError(f"{msg.get_type()}: {name} is not finite")


def decode_local_position(msg: Any) -> LocalPosition:
    """LOCAL_POSITION_NED -> `LocalPosition`; PeerMessageError if a field is NaN/inf."""
    _finite_fields(msg, ("x", "y", "z", "vx", "vy", "vz"))
    return LocalPosition(
        time_boot_ms=int(msg.time_boot_ms),
        north_m=float(msg.x),
        east_m=float(msg.y),
        down_m=float(msg.z),
        vel_north_m_s=float(msg.vx),
        vel_east_m_s=float(msg.vy),
        vel_down_m_s=float(msg.vz),
    )


def decode_attitude(msg: Any) -> Attitude:
    """ATTITUDE -> `Attitude` (yaw wrapped to (-pi, pi]); PeerMessageError if NaN/inf."""
    _finite_fields(msg, ("yaw", "yawspeed"))
    return Attitude(
        time_boot_ms=int(msg.time_boot_ms),
        yaw_rad=math.remainder(float(msg.yaw), math.tau),
        yaw_rate_rad_s=float(msg.yawspeed),
    )


def decode_timesync(msg: Any) -> tuple[int, int]:
    """TIMESYNC -> (tc1, ts1) in ns; PeerMessageError if either is negative."""
    tc1, ts1 = int(msg.tc1), int(msg.ts1)
    if tc1 < 0 or ts1 < 0:
        raise PeerMessageError(f"TIMESYNC: a negative time (tc1 {tc1}, ts1 {ts1})")
    return tc1, ts1


def decode_vfr_hud_speeds(msg: Any) -> tuple[float, float]:
    """VFR_HUD (airspeed, groundspeed) in m/s; on ArduSub and the SITL bridge the airspeed is
    the speed through the water. PeerMessageError if NaN/inf or negative."""
    _finite_fields(msg, ("airspeed", "groundspeed"))
    air, ground = float(msg.airspeed), float(msg.groundspeed)
    if air < 0.0 or ground < 0.0:
        raise PeerMessageError(f"VFR_HUD airspeed {air!r} or groundspeed {ground!r} < 0")
    return air, ground



def decode_ekf_position_ok(msg: Any) -> bool:
    """EKF_STATUS_REPORT: whether the EKF has an absolute horizontal position and is not in
    its constant-position mode (what ArduSub's GUIDED needs to be entered, `Sub::position_ok`)."""
    flags = int(msg.flags)
    return bool(flags & EKF_POS_HORIZ_ABS) and not flags & EKF_CONST_POS_MODE


def _extension_uint32(msg: Any, offset: int) -> int:
    """A uint32 extension field at `offset` in the payload (0 when truncated away)."""
    buf = bytes(msg.get_msgbuf())
    if len(buf) < 10 or buf[0] != 0xFD:  # MAVLink 1 frames carry no extensions
        return 0
    payload = buf[10 : 10 + buf[1]].ljust(offset + 4, b"\0")
    value: int = struct.unpack_from("<I", payload, offset)[0]
    return value


#: Payload offsets of the opaque ids (common.xml: base fields by size, then extensions).
_MISSION_CURRENT_ID_OFFSET: Final = 6  # seq u16, total u16, state u8, mode u8, mission_id
_MISSION_COUNT_ID_OFFSET: Final = 5  # count u16, target sys, comp, mission_type, opaque_id
_MISSION_ACK_ID_OFFSET: Final = 4  # target sys, comp, type, mission_type, opaque_id


def decode_mission_current(msg: Any) -> MissionCurrent:
    return MissionCurrent(
        seq=int(msg.seq),
        total=int(getattr(msg, "total", 0)),
        mission_id=_extension_uint32(msg, _MISSION_CURRENT_ID_OFFSET),
    )


def mission_count_opaque_id(msg: Any) -> int:
    return _extension_uint32(msg, _MISSION_COUNT_ID_OFFSET)


def mission_ack_opaque_id(msg: Any) -> int:
    return _extension_uint32(msg, _MISSION_ACK_ID_OFFSET)


def decode_origin(msg: Any) -> GeoOrigin:
    """GPS_GLOBAL_ORIGIN or HOME_POSITION -> `GeoOrigin`; PeerMessageError if out of range."""
    lat = e7_to_deg(msg.latitude)
    lon = e7_to_deg(msg.longitude)
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0) or (msg.latitude == 0 and msg.longitude == 0):
        raise PeerMessageError(f"{msg.get_type()}: no usable origin (lat {lat}, lon {lon})")
    return GeoOrigin(
        lat_deg=lat, lon_deg=lon, alt_m=msg.altitude * _M_PER_MM, source=msg.get_type()
    )


def decode_command_ack(msg: Any) -> CommandAck:
    return CommandAck(command=int(msg.command), result=int(msg.result))


def decode_statustext(msg: Any) -> tuple[int, str]:
    text = msg.text
    if isinstance(text, bytes | bytearray):
        text = bytes(text).split(b"\0", 1)[0].decode("utf-8", "replace")
    return int(msg.severity), str(text).rstrip("\0")


def mission_item_from_message(msg: Any) -> MissionItem:
    """MISSION_ITEM_INT, or legacy MISSION_ITEM (float degrees), -> `MissionItem`.

    Raises MissionError (a PeerMessageError too) naming the item for out-of-range content.
    """
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        try:
            if xy_is_position(int(msg.command)):
                x, y = deg_to_e7(float(x)), deg_to_e7(float(y))
            else:
                x, y = round(x), round(y)
        except (ValueError, OverflowError) as exc:
            raise MissionError(f"mission item {msg.seq}: {exc}") from None
    try:
        return MissionItem(
            seq=int(msg.seq),
            frame=int(msg.frame),
            command=int(msg.command),
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=int(x),
            y=int(y),
            z=float(msg.z),
            mission_type=int(getattr(msg, "mission_type", 0)),
        )
    except MissionError as exc:
        raise MissionError(f"mission item {msg.seq}: {exc}") from None



def _param_name(raw: Any) -> str:
    """A char[16] param_id as text (pymavlink gives bytes or str, NUL-padded unless 16 long)."""
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\0", 1)[0].decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET: `value` as the float on the wire (MAVLink's C-cast or byte-wise encoding
    of an integer is the receiver's to undo), `param_type` the MAV_PARAM_TYPE named."""

    name: str
    value: float
    param_type: int


def decode_param_set(msg: Any) -> ParamSet:
    return ParamSet(_param_name(msg.param_id), float(msg.param_value), int(msg.param_type))


def decode_param_request_read(msg: Any) -> tuple[str, int]:
    """PARAM_REQUEST_READ -> (name, index); index -1 asks by name."""
    return _param_name(msg.param_id), int(msg.param_index)


def decode_param_value(msg: Any) -> tuple[str, float]:
    """PARAM_VALUE -> (name, value as a float)."""
    name = _param_name(msg.param_id)
    value = float(msg.param_value)
    if not math.isfinite(value):
        raise PeerMessageError(f"PARAM_VALUE {name}: non-finite value")
    return name, value


