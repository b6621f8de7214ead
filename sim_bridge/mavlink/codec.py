"""The bridge's MAVLink translation module: wire frames <-> the domain types of `types`.

The only bridge module that imports pymavlink, and the only one where centidegrees, mm,
cm/s and `time_boot_ms` exist (1e-7 degrees also live in `companion.missions.model.MissionItem`,
which mirrors MISSION_ITEM_INT). MAVLink 2, dialect
`ardupilotmega` (pymavlink's generated v2.0 module is imported directly, so the protocol
version does not depend on the `MAVLINK20` environment variable; it is set anyway for any
`mavutil` imported later in the same process).

Inbound: `FrameDecoder.decode_datagram` splits a UDP datagram into frames and decodes each
on its own, so one bad frame (truncated, wrong CRC, bad signature, unknown id, junk between
frames) is counted and skipped without losing its neighbours; `to_event` turns a decoded
message into an `Event` (None for messages the vehicle does not handle).

Outbound: `encode_reply` / `encode_telemetry` build `Outgoing` messages; `Outgoing.pack`
frames one for a link (its sequence numbers and signing). pymavlink 2.4.50's dialect
predates some extension fields ArduPilot and MAVSDK use; they are appended to the payload
here (wire order: extensions follow the base fields in definition order):

| message | extension fields appended |
|---|---|
| MISSION_CURRENT | mission_id, fence_id, rally_points_id (uint32 each) |
| MISSION_COUNT, MISSION_ACK | opaque_id (uint32) |

Readers with that older dialect ignore the extra bytes; `mission_current_ids` reads them.

Signing: `companion.mavlink.signing.SignatureChecker` verifies MAVLink 2 signatures on receive
(after the CRC), the outgoing side is pymavlink's own signing on each link's codec object.

What the telemetry says where the wire leaves a choice:

| message | field | value |
|---|---|---|
| HEARTBEAT | base_mode | 81, +8 in AUTO/GUIDED/POSHOLD/CIRCLE, +128 armed (ArduSub) |
| GLOBAL_POSITION_INT | alt, relative_alt | origin altitude (0) - depth, -depth (mm) |
| VFR_HUD | alt, climb | -depth (ArduSub: the depth sensor's altitude), -vz |
| SCALED_PRESSURE2 | press_abs, temperature | 1013.25 hPa + rho g depth / 100, 15 degrees C |
| VFR_HUD | airspeed / groundspeed | speed through the water / over ground |
| VFR_HUD | throttle | surge force in % of its limit |
| ATTITUDE | roll, pitch | 0 (3 DOF) |
| SYS_STATUS | sensors | ArduSub's default set; battery 16 V, current and remaining unknown |
| EXTENDED_SYS_STATE | landed_state | ON_GROUND disarmed, IN_AIR armed |
| SYSTEM_TIME | time_unix_usec | 0 (no GPS time) |
| AUTOPILOT_VERSION | flight_sw_version | 4.1.0 official; MISSION_INT, MAVLINK2, ... capabilities |
"""

from __future__ import annotations

import math
import os
import struct
from collections import Counter
from dataclasses import dataclass
from typing import Any, Final

os.environ["MAVLINK20"] = "1"

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.errors import MissionError
from companion.mavlink.enums import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED as MODE_FLAG_CUSTOM_MODE_ENABLED,
)
from companion.mavlink.enums import MAV_MODE_FLAG_GUIDED_ENABLED as MODE_FLAG_GUIDED_ENABLED
from companion.mavlink.enums import (
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED as MODE_FLAG_MANUAL_INPUT_ENABLED,
)
from companion.mavlink.enums import MAV_MODE_FLAG_SAFETY_ARMED as MODE_FLAG_SAFETY_ARMED
from companion.mavlink.enums import (
    MAV_MODE_FLAG_STABILIZE_ENABLED as MODE_FLAG_STABILIZE_ENABLED,
)
from companion.mavlink.signing import SignatureChecker
from companion.missions.model import (
    MAX_LAT_E7,
    MAX_LON_E7,
    MissionItem,
    deg_to_e7,
    e7_to_deg,
    xy_is_position,
)
from sim_bridge.mavlink.telemetry import (
    WATER_TEMPERATURE_C,
    Msg,
    Telemetry,
    depth_sensor_pressure_pa,
)
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandAck,
    CommandRequest,
    Event,
    Heartbeat,
    MessageInterval,
    MissionAckIn,
    MissionAckOut,
    MissionClearAll,
    MissionCount,
    MissionCountOut,
    MissionItemIn,
    MissionItemOut,
    MissionItemReached,
    MissionRequest,
    MissionRequestList,
    MissionRequestOut,
    MissionResult,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    Peer,
    PingReply,
    PingRequest,
    PositionTarget,
    Reply,
    RequestDataStream,
    SetModeRequest,
    StatusText,
    TimesyncReply,
    TimesyncRequest,
    UnsupportedTarget,
)

MAVError = mavlink2.MAVError

MAV_TYPE_SUBMARINE: Final = 12
MAV_AUTOPILOT_ARDUPILOTMEGA: Final = 3
MAVLINK_VERSION: Final = 3
#: HEARTBEAT.base_mode of ArduSub in any mode, disarmed (81).
BASE_MODE: Final = (
    MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_STABILIZE_ENABLED | MODE_FLAG_MANUAL_INPUT_ENABLED
)

# MAV_PROTOCOL_CAPABILITY bits in AUTOPILOT_VERSION.capabilities (as ArduPilot sets them).
CAP_MISSION_FLOAT: Final = 1
CAP_PARAM_FLOAT: Final = 2
CAP_MISSION_INT: Final = 4
CAP_COMMAND_INT: Final = 8
CAP_SET_ATTITUDE_TARGET: Final = 128
CAP_SET_POSITION_TARGET_LOCAL_NED: Final = 256
CAP_MAVLINK2: Final = 8192
CAP_MISSION_FENCE: Final = 16384
CAP_MISSION_RALLY: Final = 32768
CAPABILITIES: Final = (
    CAP_MISSION_FLOAT
    | CAP_PARAM_FLOAT
    | CAP_MISSION_INT
    | CAP_COMMAND_INT
    | CAP_SET_ATTITUDE_TARGET
    | CAP_SET_POSITION_TARGET_LOCAL_NED
    | CAP_MAVLINK2
    | CAP_MISSION_FENCE
    | CAP_MISSION_RALLY
)
#: AUTOPILOT_VERSION.flight_sw_version: 4.1.0, FIRMWARE_VERSION_TYPE_OFFICIAL (ArduSub 4.1).
FLIGHT_SW_VERSION: Final = (4 << 24) | (1 << 16) | (0 << 8) | 255

# MAV_SYS_STATUS_SENSOR bits ArduSub reports present and healthy by default.
_SENSORS_PRESENT: Final = (
    0x01  # 3D gyro
    | 0x02  # 3D accel
    | 0x08  # absolute pressure (depth)
    | 0x20  # GPS (here: the position estimate)
    | 0x400  # angular rate control
    | 0x800  # attitude stabilisation
    | 0x1000  # yaw position
    | 0x2000  # z altitude control
    | 0x4000  # xy position control
    | 0x8000  # motor outputs
    | 0x200000  # AHRS
)
_SENSORS_POSITION_CONTROL: Final = 0x2000 | 0x4000
_SENSORS_MOTORS: Final = 0x8000
_SENSORS_GPS: Final = 0x20
#: SYS_STATUS.voltage_battery (mV): a healthy 4S-class battery, no consumption model.
BATTERY_VOLTAGE_MV: Final = 16000
MAV_LANDED_STATE_ON_GROUND: Final = 1
MAV_LANDED_STATE_IN_AIR: Final = 2

_MM_PER_M: Final = 1000.0
_CM_PER_M: Final = 100.0
_CDEG_PER_DEG: Final = 100.0
_PA_PER_HPA: Final = 100.0
_CDEGC_PER_DEGC: Final = 100.0
_MS_PER_S: Final = 1000.0
_US_PER_S: Final = 1_000_000.0
_UINT32: Final = 1 << 32
_INT16_MAX: Final = 32767

#: Exceptions pymavlink raises on malformed input (it wraps most in MAVError, not all).
DECODE_ERRORS: Final = (MAVError, struct.error, ValueError, TypeError, IndexError, OverflowError)

_V2_MAGIC: Final = 0xFD
_V1_MAGIC: Final = 0xFE
_V2_HEADER_LEN: Final = 10
_V1_HEADER_LEN: Final = 6
_CRC_LEN: Final = 2
_SIGNATURE_LEN: Final = 13
_IFLAG_SIGNED: Final = 0x01


def time_boot_ms(t_s: float) -> int:
    """Vehicle seconds -> `time_boot_ms` (uint32, wraps after 49.7 days)."""
    return round(t_s * _MS_PER_S) % _UINT32


def new_mavlink(sysid: int, compid: int) -> Any:
    """A pymavlink codec object (sequence numbers, signing) for one link."""
    return mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=compid)


@dataclass(frozen=True, slots=True)
class Outgoing:
    """A message to send, with extension bytes pymavlink's dialect does not know."""

    msg: Any
    extension: bytes = b""

    def pack(self, mav: Any) -> bytes:
        """The frame for the link whose codec is `mav` (advances its sequence number)."""
        if self.extension:
            msg = self.msg
            base = msg.unpacker.pack(*(getattr(msg, f) for f in msg.ordered_fieldnames))
            frame: bytes = msg._pack(mav, msg.crc_extra, base + self.extension)
        else:
            frame = self.msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return frame


# --- inbound ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Decoded:
    """One decoded frame: the pymavlink message and the frame's bytes."""

    msg: Any
    raw: bytes

    @property
    def sysid(self) -> int:
        return int(self.msg.get_srcSystem())

    @property
    def compid(self) -> int:
        return int(self.msg.get_srcComponent())

    @property
    def msg_id(self) -> int:
        return int(self.msg.get_msgId())


class FrameDecoder:
    """Decodes datagrams for one link; `counters` says what was thrown away and why.

    | counter | meaning |
    |---|---|
    | frames | decoded frames |
    | junk_bytes | bytes outside any frame |
    | truncated | a frame header whose frame does not fit in the datagram |
    | bad_frames | frames that failed to decode (CRC, length, field values) |
    | unknown_ids | frames of messages the dialect does not know |
    | unsigned, bad_signature, replayed | refused by `signing` (when given) |
    """

    def __init__(self, mav: Any, signing: SignatureChecker | None = None) -> None:
        self._mav = mav
        self._signing = signing
        self.counters: Counter[str] = Counter()

    def decode_datagram(self, data: bytes) -> list[Decoded]:
        out: list[Decoded] = []
        n = len(data)
        i = 0
        counters = self.counters
        while i < n:
            magic = data[i]
            if magic == _V2_MAGIC and i + 3 <= n:
                length = _V2_HEADER_LEN + data[i + 1] + _CRC_LEN
                if data[i + 2] & _IFLAG_SIGNED:
                    length += _SIGNATURE_LEN
            elif magic == _V1_MAGIC and i + 2 <= n:
                length = _V1_HEADER_LEN + data[i + 1] + _CRC_LEN
            elif magic in (_V1_MAGIC, _V2_MAGIC):
                counters["truncated"] += 1
                break
            else:
                counters["junk_bytes"] += 1
                i += 1
                continue
            if i + length > n:
                counters["truncated"] += 1
                # Resynchronise inside: a stray magic byte must not hide a real frame after it.
                i += 1
                continue
            frame = data[i : i + length]
            try:
                msg = self._mav.decode(bytearray(frame))
            except DECODE_ERRORS:
                counters["bad_frames"] += 1
                i += 1
                continue
            if isinstance(msg, mavlink2.MAVLink_unknown):
                # An unknown id has no CRC extra, so nothing vouches for its length: it may
                # be a stray header swallowing the start of a real frame. Resynchronise.
                counters["unknown_ids"] += 1
                i += 1
                continue
            i += length
            if self._signing is not None:
                refused = self._signing.accept(frame)
                if refused is not None:
                    counters[refused] += 1
                    continue
            counters["frames"] += 1
            out.append(Decoded(msg, frame))
        return out


def targets(msg: Any) -> tuple[int, int]:
    """(target_system, target_component); -1 where the message has no such field."""
    return int(getattr(msg, "target_system", -1)), int(getattr(msg, "target_component", -1))


def mission_item_from_wire(msg: Any, *, int_form: bool) -> MissionItemIn:
    """MISSION_ITEM_INT / MISSION_ITEM -> `MissionItemIn`; invalid values name their field."""
    seq = int(msg.seq)
    mission_type = int(msg.mission_type)
    command = int(msg.command)
    params = (msg.param1, msg.param2, msg.param3, msg.param4)
    if any(math.isinf(p) for p in params):
        bad = next(i for i, p in enumerate(params) if math.isinf(p))
        return MissionItemIn(seq, mission_type, None, int_form, MissionResult(6 + bad))
    if int_form:
        x, y = int(msg.x), int(msg.y)
    elif xy_is_position(command):
        if not (math.isfinite(msg.x) and abs(msg.x) <= 90.0):
            return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM5_X)
        if not (math.isfinite(msg.y) and abs(msg.y) <= 180.0):
            return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM6_Y)
        x, y = deg_to_e7(msg.x), deg_to_e7(msg.y)
    else:
        if not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM5_X)
        x, y = round(msg.x), round(msg.y)
    if xy_is_position(command):
        if abs(x) > MAX_LAT_E7:
            return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM5_X)
        if abs(y) > MAX_LON_E7:
            return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM6_Y)
    if math.isinf(msg.z):
        return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID_PARAM7)
    try:
        item = MissionItem(
            seq=seq,
            frame=int(msg.frame),
            command=command,
            current=int(msg.current),
            autocontinue=int(msg.autocontinue),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            x=x,
            y=y,
            z=float(msg.z),
            mission_type=mission_type,
        )
    except MissionError:
        return MissionItemIn(seq, mission_type, None, int_form, MissionResult.INVALID)
    return MissionItemIn(seq, mission_type, item, int_form)


def to_event(msg: Any) -> Event | None:
    """The domain event of a decoded message, None for messages the vehicle ignores."""
    kind = msg.get_type()
    if kind == "HEARTBEAT":
        return Heartbeat(msg.type, msg.autopilot, msg.base_mode, msg.custom_mode, msg.system_status)
    if kind == "SET_POSITION_TARGET_LOCAL_NED":
        return PositionTarget(
            frame=msg.coordinate_frame,
            type_mask=msg.type_mask,
            north_m=msg.x,
            east_m=msg.y,
            down_m=msg.z,
            vel_north_m_s=msg.vx,
            vel_east_m_s=msg.vy,
            vel_down_m_s=msg.vz,
            yaw_rad=msg.yaw,
            yaw_rate_rad_s=msg.yaw_rate,
        )
    if kind == "SET_POSITION_TARGET_GLOBAL_INT":
        return UnsupportedTarget(kind)
    if kind == "SET_ATTITUDE_TARGET":
        q = tuple(float(v) for v in msg.q)
        return AttitudeTarget(msg.type_mask, (q[0], q[1], q[2], q[3]), msg.thrust)
    if kind == "COMMAND_LONG":
        return CommandRequest(
            msg.command,
            (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7),
            confirmation=msg.confirmation,
        )
    if kind == "COMMAND_INT":
        return CommandRequest(
            msg.command,
            (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z),
            int_form=True,
        )
    if kind == "SET_MODE":
        return SetModeRequest(msg.base_mode, msg.custom_mode)
    if kind == "PING":
        return PingRequest(msg.time_usec, msg.seq) if msg.target_system == 0 else None
    if kind == "TIMESYNC":
        return TimesyncRequest(msg.ts1) if msg.tc1 == 0 else None
    if kind == "PARAM_REQUEST_LIST":
        return ParamRequestList()
    if kind == "PARAM_REQUEST_READ":
        return ParamRequestRead(str(msg.param_id), int(msg.param_index))
    if kind == "PARAM_SET":
        return ParamSet(str(msg.param_id), float(msg.param_value), int(msg.param_type))
    if kind == "REQUEST_DATA_STREAM":
        return RequestDataStream(msg.req_stream_id, msg.req_message_rate, msg.start_stop != 0)
    if kind == "MISSION_COUNT":
        return MissionCount(msg.count, msg.mission_type)
    if kind == "MISSION_ITEM_INT":
        return mission_item_from_wire(msg, int_form=True)
    if kind == "MISSION_ITEM":
        return mission_item_from_wire(msg, int_form=False)
    if kind == "MISSION_REQUEST_INT":
        return MissionRequest(msg.seq, msg.mission_type, int_form=True)
    if kind == "MISSION_REQUEST":
        return MissionRequest(msg.seq, msg.mission_type, int_form=False)
    if kind == "MISSION_REQUEST_LIST":
        return MissionRequestList(msg.mission_type)
    if kind == "MISSION_ACK":
        return MissionAckIn(msg.type, msg.mission_type)
    if kind == "MISSION_CLEAR_ALL":
        return MissionClearAll(msg.mission_type)
    if kind == "MISSION_SET_CURRENT":
        return MissionSetCurrent(msg.seq)
    return None


def mission_current_ids(msg: Any) -> tuple[int, int, int]:
    """(mission_id, fence_id, rally_points_id) of a received MISSION_CURRENT (0 if absent)."""
    buf = bytes(msg.get_msgbuf())
    header = _V2_HEADER_LEN if buf and buf[0] == _V2_MAGIC else _V1_HEADER_LEN
    length = buf[1] if len(buf) > 1 else 0
    payload = buf[header : header + length].ljust(18, b"\0")
    ids: tuple[int, int, int] = struct.unpack_from("<III", payload, 6)
    return ids


# --- outbound -----------------------------------------------------------------------------------


def _int16(value: float) -> int:
    return max(-_INT16_MAX, min(_INT16_MAX, round(value)))


def _text_bytes(text: str, size: int) -> bytes:
    return text.encode("ascii", "replace")[:size]


def mission_item_to_wire(item: MissionItem, target: Peer | None, *, int_form: bool) -> Any:
    """`MissionItem` -> MISSION_ITEM_INT, or legacy MISSION_ITEM (x/y in degrees, float32)."""
    ts, tc = (target.sysid, target.compid) if target is not None else (0, 0)
    if int_form:
        return mavlink2.MAVLink_mission_item_int_message(
            ts, tc, item.seq, item.frame, item.command, item.current, item.autocontinue,
            item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
            item.mission_type,
        )  # fmt: skip
    if xy_is_position(item.command):
        x, y = e7_to_deg(item.x), e7_to_deg(item.y)
    else:
        x, y = float(item.x), float(item.y)
    return mavlink2.MAVLink_mission_item_message(
        ts, tc, item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, x, y, item.z, item.mission_type,
    )  # fmt: skip


def encode_reply(reply: Reply, telemetry: Telemetry | None) -> Outgoing | None:
    """The wire message of a reply; `telemetry` is needed for `SendMessage` bodies."""
    body = reply.body
    to = reply.to
    ts, tc = (to.sysid, to.compid) if to is not None else (0, 0)
    if isinstance(body, CommandAck):
        return Outgoing(
            mavlink2.MAVLink_command_ack_message(body.command, body.result, 0, 0, ts, tc)
        )
    if isinstance(body, StatusText):
        return Outgoing(
            mavlink2.MAVLink_statustext_message(body.severity, _text_bytes(body.text, 50), 0, 0)
        )
    if isinstance(body, ParamValue):
        return Outgoing(
            mavlink2.MAVLink_param_value_message(
                _text_bytes(body.name, 16), body.value, body.param_type, body.count, body.index
            )
        )
    if isinstance(body, MessageInterval):
        return Outgoing(
            mavlink2.MAVLink_message_interval_message(body.message_id, body.interval_us)
        )
    if isinstance(body, PingReply):
        return Outgoing(mavlink2.MAVLink_ping_message(body.time_usec, body.seq, ts, tc))
    if isinstance(body, TimesyncReply):
        return Outgoing(mavlink2.MAVLink_timesync_message(body.tc1_ns, body.ts1_ns))
    if isinstance(body, MissionItemReached):
        return Outgoing(mavlink2.MAVLink_mission_item_reached_message(body.seq))
    if isinstance(body, MissionCountOut):
        return Outgoing(
            mavlink2.MAVLink_mission_count_message(ts, tc, body.count, body.mission_type),
            struct.pack("<I", body.mission_id),
        )
    if isinstance(body, MissionRequestOut):
        return Outgoing(
            mavlink2.MAVLink_mission_request_int_message(ts, tc, body.seq, body.mission_type)
        )
    if isinstance(body, MissionItemOut):
        return Outgoing(mission_item_to_wire(body.item, to, int_form=body.int_form))
    if isinstance(body, MissionAckOut):
        return Outgoing(
            mavlink2.MAVLink_mission_ack_message(ts, tc, body.result, body.mission_type),
            struct.pack("<I", body.mission_id),
        )
    # SendMessage: telemetry built from the vehicle's state.
    if telemetry is None:
        return None
    return encode_telemetry(Msg(body.message_id), telemetry)


def base_mode(tel: Telemetry) -> int:
    mode = BASE_MODE
    if tel.mode.guided_flag:
        mode |= MODE_FLAG_GUIDED_ENABLED
    if tel.armed:
        mode |= MODE_FLAG_SAFETY_ARMED
    return mode


def encode_telemetry(msg: Msg, tel: Telemetry) -> Outgoing:
    """Telemetry message `msg` from the snapshot `tel`."""
    t_ms = time_boot_ms(tel.t_s)
    t_us = round(tel.t_s * _US_PER_S)
    if msg is Msg.HEARTBEAT:
        return Outgoing(
            mavlink2.MAVLink_heartbeat_message(
                MAV_TYPE_SUBMARINE,
                MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode(tel),
                int(tel.mode),
                int(tel.system_status),
                MAVLINK_VERSION,
            )
        )
    if msg is Msg.LOCAL_POSITION_NED:
        return Outgoing(
            mavlink2.MAVLink_local_position_ned_message(
                t_ms,
                tel.north_m,
                tel.east_m,
                tel.down_m,
                tel.vel_north_m_s,
                tel.vel_east_m_s,
                tel.vel_down_m_s,
            )
        )
    if msg is Msg.GLOBAL_POSITION_INT:
        heading_cdeg = round(math.degrees(tel.yaw_rad) * _CDEG_PER_DEG) % 36000
        return Outgoing(
            mavlink2.MAVLink_global_position_int_message(
                t_ms,
                deg_to_e7(tel.lat_deg),
                deg_to_e7(tel.lon_deg),
                round(tel.alt_m * _MM_PER_M),
                round(-tel.down_m * _MM_PER_M),
                _int16(tel.vel_north_m_s * _CM_PER_M),
                _int16(tel.vel_east_m_s * _CM_PER_M),
                _int16(tel.vel_down_m_s * _CM_PER_M),
                heading_cdeg,
            )
        )
    if msg is Msg.ATTITUDE:
        return Outgoing(
            mavlink2.MAVLink_attitude_message(
                t_ms, 0.0, 0.0, tel.yaw_rad, 0.0, 0.0, tel.yaw_rate_rad_s
            )
        )
    if msg is Msg.VFR_HUD:
        heading_deg = round(math.degrees(tel.yaw_rad)) % 360
        return Outgoing(
            mavlink2.MAVLink_vfr_hud_message(
                tel.water_speed_m_s,
                tel.ground_speed_m_s,
                heading_deg,
                min(100, round(100.0 * abs(tel.throttle_fraction))),  # uint16 percent
                tel.alt_m,
                -tel.vel_down_m_s,
            )
        )
    if msg is Msg.SCALED_PRESSURE2:
        return Outgoing(
            mavlink2.MAVLink_scaled_pressure2_message(
                t_ms,
                depth_sensor_pressure_pa(tel.down_m) / _PA_PER_HPA,
                0.0,
                round(WATER_TEMPERATURE_C * _CDEGC_PER_DEGC),
            )
        )
    if msg is Msg.SYS_STATUS:
        enabled = _SENSORS_PRESENT & ~(_SENSORS_POSITION_CONTROL | _SENSORS_MOTORS)
        if tel.mode.needs_position:
            enabled |= _SENSORS_POSITION_CONTROL
        if tel.armed:
            enabled |= _SENSORS_MOTORS
        health = _SENSORS_PRESENT if tel.position_ok else _SENSORS_PRESENT & ~_SENSORS_GPS
        return Outgoing(
            mavlink2.MAVLink_sys_status_message(
                _SENSORS_PRESENT, enabled, health, 0, BATTERY_VOLTAGE_MV, -1, -1, 0, 0, 0, 0, 0, 0
            )
        )
    if msg is Msg.MISSION_CURRENT:
        return Outgoing(
            mavlink2.MAVLink_mission_current_message(
                tel.mission_seq, tel.mission_total, tel.mission_state, tel.mission_mode
            ),
            struct.pack("<III", tel.mission_id, tel.fence_id, tel.rally_id),
        )
    if msg is Msg.SYSTEM_TIME:
        return Outgoing(mavlink2.MAVLink_system_time_message(0, t_ms))
    if msg is Msg.GPS_GLOBAL_ORIGIN:
        return Outgoing(
            mavlink2.MAVLink_gps_global_origin_message(
                deg_to_e7(tel.origin_lat_deg),
                deg_to_e7(tel.origin_lon_deg),
                round(tel.origin_alt_m * _MM_PER_M),
                t_us,
            )
        )
    if msg is Msg.HOME_POSITION:
        return Outgoing(
            mavlink2.MAVLink_home_position_message(
                deg_to_e7(tel.origin_lat_deg),
                deg_to_e7(tel.origin_lon_deg),
                round(tel.origin_alt_m * _MM_PER_M),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                t_us,
            )
        )
    if msg is Msg.EXTENDED_SYS_STATE:
        landed = MAV_LANDED_STATE_IN_AIR if tel.armed else MAV_LANDED_STATE_ON_GROUND
        return Outgoing(mavlink2.MAVLink_extended_sys_state_message(0, landed))
    # AUTOPILOT_VERSION
    return Outgoing(
        mavlink2.MAVLink_autopilot_version_message(
            CAPABILITIES,
            FLIGHT_SW_VERSION,
            0,
            0,
            0,
            [0] * 8,
            [0] * 8,
            [0] * 8,
            0,
            0,
            0,
            [0] * 18,
        )
    )
