"""The bridge's outbound MAVLink: the domain's replies and telemetry -> wire messages.

With `sim_bridge.mavlink.codec` (inbound frames, and what both directions share) the only
bridge modules that import pymavlink, and where centidegrees, mm, cm/s and `time_boot_ms`
exist. `encode_reply` / `encode_telemetry` build `Outgoing` messages; `Outgoing.pack`
frames one for a link (its sequence numbers and signing). pymavlink 2.4.50's dialect
predates some extension fields ArduPilot and MAVSDK use; they are appended to the payload
here (wire order: extensions follow the base fields in definition order):

| message | extension fields appended |
|---|---|
| MISSION_CURRENT | mission_id, fence_id, rally_points_id (uint32 each) |
| MISSION_COUNT, MISSION_ACK | opaque_id (uint32) |

Readers with that older dialect ignore the extra bytes; `mission_current_ids` reads them.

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
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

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
from companion.missions.model import (
    MissionItem,
    deg_to_e7,
    e7_to_deg,
    xy_is_position,
)
from sim_bridge.mavlink.codec import time_boot_ms
from sim_bridge.mavlink.telemetry import (
    WATER_TEMPERATURE_C,
    Msg,
    Telemetry,
    depth_sensor_pressure_pa,
)
from sim_bridge.mavlink.types import (
    CommandAck,
    MessageInterval,
    MissionAckOut,
    MissionCountOut,
    MissionItemOut,
    MissionItemReached,
    MissionRequestOut,
    ParamValue,
    Peer,
    PingReply,
    Reply,
    StatusText,
    TimesyncReply,
)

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
_US_PER_S: Final = 1_000_000.0
_INT16_MAX: Final = 32767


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
    return _TELEMETRY_ENCODERS[msg](tel)


def _heartbeat(tel: Telemetry) -> Outgoing:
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


def _local_position_ned(tel: Telemetry) -> Outgoing:
    return Outgoing(
        mavlink2.MAVLink_local_position_ned_message(
            time_boot_ms(tel.t_s),
            tel.north_m,
            tel.east_m,
            tel.down_m,
            tel.vel_north_m_s,
            tel.vel_east_m_s,
            tel.vel_down_m_s,
        )
    )


def _global_position_int(tel: Telemetry) -> Outgoing:
    heading_cdeg = round(math.degrees(tel.yaw_rad) * _CDEG_PER_DEG) % 36000
    return Outgoing(
        mavlink2.MAVLink_global_position_int_message(
            time_boot_ms(tel.t_s),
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


def _attitude(tel: Telemetry) -> Outgoing:
    return Outgoing(
        mavlink2.MAVLink_attitude_message(
            time_boot_ms(tel.t_s), 0.0, 0.0, tel.yaw_rad, 0.0, 0.0, tel.yaw_rate_rad_s
        )
    )


def _vfr_hud(tel: Telemetry) -> Outgoing:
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


def _scaled_pressure2(tel: Telemetry) -> Outgoing:
    return Outgoing(
        mavlink2.MAVLink_scaled_pressure2_message(
            time_boot_ms(tel.t_s),
            depth_sensor_pressure_pa(tel.down_m) / _PA_PER_HPA,
            0.0,
            round(WATER_TEMPERATURE_C * _CDEGC_PER_DEGC),
        )
    )


def _sys_status(tel: Telemetry) -> Outgoing:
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


def _mission_current(tel: Telemetry) -> Outgoing:
    return Outgoing(
        mavlink2.MAVLink_mission_current_message(
            tel.mission_seq, tel.mission_total, tel.mission_state, tel.mission_mode
        ),
        struct.pack("<III", tel.mission_id, tel.fence_id, tel.rally_id),
    )


def _system_time(tel: Telemetry) -> Outgoing:
    return Outgoing(mavlink2.MAVLink_system_time_message(0, time_boot_ms(tel.t_s)))


def _gps_global_origin(tel: Telemetry) -> Outgoing:
    return Outgoing(
        mavlink2.MAVLink_gps_global_origin_message(
            deg_to_e7(tel.origin_lat_deg),
            deg_to_e7(tel.origin_lon_deg),
            round(tel.origin_alt_m * _MM_PER_M),
            round(tel.t_s * _US_PER_S),
        )
    )


def _home_position(tel: Telemetry) -> Outgoing:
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
            round(tel.t_s * _US_PER_S),
        )
    )


def _extended_sys_state(tel: Telemetry) -> Outgoing:
    landed = MAV_LANDED_STATE_IN_AIR if tel.armed else MAV_LANDED_STATE_ON_GROUND
    return Outgoing(mavlink2.MAVLink_extended_sys_state_message(0, landed))


def _autopilot_version(tel: Telemetry) -> Outgoing:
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


#: The encoder of each telemetry message (every `Msg` has one: tests/test_bridge_codec.py).
_TELEMETRY_ENCODERS: Final[dict[Msg, Callable[[Telemetry], Outgoing]]] = {
    Msg.HEARTBEAT: _heartbeat,
    Msg.LOCAL_POSITION_NED: _local_position_ned,
    Msg.GLOBAL_POSITION_INT: _global_position_int,
    Msg.ATTITUDE: _attitude,
    Msg.VFR_HUD: _vfr_hud,
    Msg.SCALED_PRESSURE2: _scaled_pressure2,
    Msg.SYS_STATUS: _sys_status,
    Msg.MISSION_CURRENT: _mission_current,
    Msg.SYSTEM_TIME: _system_time,
    Msg.GPS_GLOBAL_ORIGIN: _gps_global_origin,
    Msg.HOME_POSITION: _home_position,
    Msg.EXTENDED_SYS_STATE: _extended_sys_state,
    Msg.AUTOPILOT_VERSION: _autopilot_version,
}
