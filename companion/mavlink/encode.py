"""MAVLink messages the companion sends, built from its own records (MAVLINK.md).

Setpoint (MAVLINK.md "Setpoints", measured on ArduSub SITL): SET_POSITION_TARGET_LOCAL_NED,
frame LOCAL_NED (1), type_mask 2503 = position, acceleration and yaw_rate ignored: velocity
(vx, vy over ground, vz: the depth law's, NED, down positive) plus yaw (absolute heading,
rad). With a position (`velocity_setpoint: path`): type_mask 2496 = acceleration and yaw_rate
ignored: position (x, y, z local NED) + velocity + yaw, which ArduSub GUIDED takes as a
position target moving with the velocity (`guided_set_destination_posvel`; any other
combination with the acceleration used is dropped by ArduSub). Parameters:
`param_request_read_message` (the autopilot's WPNAV_SPEED_UP / _DN) and
`param_value_message` (the companion's own, docs/MAVLINK.md "Parameters"). STATUSTEXT is chunked
(`statustext_messages`); the mission protocol's messages are built here for the client.
"""

from __future__ import annotations

import math
import struct
from typing import Any, Final

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.mavlink.enums import MissionResult, Severity
from companion.mavlink.messages import (
    MAV_AUTOPILOT_INVALID,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    MAV_TYPE_ONBOARD_CONTROLLER,
    NAMED_VALUE_NAME_MAX,
    PARAM_NAME_MAX,
    POSITION_VELOCITY_YAW_TYPE_MASK,
    STATUSTEXT_MAX_BYTES,
    VELOCITY_YAW_TYPE_MASK,
)
from companion.missions.model import MAV_FRAME_LOCAL_NED, MissionItem

# --- encoders ---------------------------------------------------------------------------------


def heartbeat_message(*, active: bool) -> Any:
    """The companion's HEARTBEAT (onboard controller, no autopilot)."""
    return mavlink.MAVLink_heartbeat_message(
        type=MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot=MAV_AUTOPILOT_INVALID,
        base_mode=0,
        custom_mode=0,
        system_status=MAV_STATE_ACTIVE if active else MAV_STATE_STANDBY,
        mavlink_version=3,
    )


def timesync_request(ts1_ns: int) -> Any:
    """A TIMESYNC request: tc1 = 0, ts1 = the sender's clock (ns), echoed in the answer."""
    return mavlink.MAVLink_timesync_message(tc1=0, ts1=ts1_ns)


def setpoint_message(
    *,
    target_system: int,
    target_component: int,
    time_boot_ms: int,
    vel_north_m_s: float,
    vel_east_m_s: float,
    yaw_rad: float,
    vel_down_m_s: float = 0.0,
    position_ned_m: tuple[float, float, float] | None = None,
) -> Any:
    """Velocity + yaw in LOCAL_NED, type_mask 2503; with `position_ned_m` (north, east,
    down from the EKF origin) position + velocity + yaw, type_mask 2496 (module docstring).

    Raises ValueError for a non-finite value: a NaN setpoint is never sent.
    """
    position = position_ned_m or (0.0, 0.0, 0.0)
    values = (vel_north_m_s, vel_east_m_s, yaw_rad, vel_down_m_s, *position)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(
            f"refusing a non-finite setpoint ({vel_north_m_s!r}, {vel_east_m_s!r}, {yaw_rad!r}"
            f"{', ' + repr(position_ned_m) if position_ned_m is not None else ''})"
        )
    return mavlink.MAVLink_set_position_target_local_ned_message(
        time_boot_ms=time_boot_ms & 0xFFFFFFFF,
        target_system=target_system,
        target_component=target_component,
        coordinate_frame=MAV_FRAME_LOCAL_NED,
        type_mask=(
            VELOCITY_YAW_TYPE_MASK if position_ned_m is None else POSITION_VELOCITY_YAW_TYPE_MASK
        ),
        x=position[0],
        y=position[1],
        z=position[2],
        vx=vel_north_m_s,
        vy=vel_east_m_s,
        vz=vel_down_m_s,
        afx=0.0,
        afy=0.0,
        afz=0.0,
        yaw=math.remainder(yaw_rad, math.tau),
        yaw_rate=0.0,
    )


def param_request_read_message(target_system: int, target_component: int, name: str) -> Any:
    """PARAM_REQUEST_READ of parameter `name` (by name: param_index -1)."""
    return mavlink.MAVLink_param_request_read_message(
        target_system, target_component, name.encode("ascii"), -1
    )


def param_value_message(
    name: str, value: float, param_type: int, *, count: int, index: int
) -> Any:
    """PARAM_VALUE of one of the companion's parameters: `value` C-cast to the float (as
    ArduPilot sends integers), `index` its place in 0..count-1."""
    raw = name.encode("ascii")
    if not 0 < len(raw) <= PARAM_NAME_MAX:
        raise ValueError(f"parameter name {name!r} must be 1-{PARAM_NAME_MAX} ASCII characters")
    return mavlink.MAVLink_param_value_message(raw, float(value), param_type, count, index)


#: MAVFTP (mavlink.io "File Transfer Protocol"): the NAK opcode, and the error of a server
#: that does not support an operation.
FTP_OP_ACK: Final = 128
FTP_OP_NAK: Final = 129
FTP_ERR_UNKNOWN_COMMAND: Final = 7
#: Bytes of FILE_TRANSFER_PROTOCOL's payload before the data (seq u16, session, opcode,
#: size, req_opcode, burst_complete, padding, offset u32).
FTP_HEADER_BYTES: Final = 12


def ftp_nak_message(target_system: int, target_component: int, request: bytes) -> Any | None:
    """The NAK (UnknownCommand) of a component without files for the MAVFTP request whose
    payload is `request`; None for a reply (an ACK or NAK is not answered)."""
    if len(request) < FTP_HEADER_BYTES:
        return None
    seq, session, opcode = struct.unpack_from("<HBB", request)
    if opcode >= FTP_OP_ACK:
        return None
    header = struct.pack(
        "<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_OP_NAK, 1, opcode, 0, 0, 0
    )
    payload = (header + bytes([FTP_ERR_UNKNOWN_COMMAND])).ljust(251, b"\0")
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, target_system, target_component, list(payload)
    )


def named_value_float_message(name: str, value: float, time_boot_ms: int) -> Any:
    """NAMED_VALUE_FLOAT `name` (ASCII, <= 10 characters) = `value`."""
    raw = name.encode("ascii")
    if not 0 < len(raw) <= NAMED_VALUE_NAME_MAX:
        raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1-10 ASCII characters")
    return mavlink.MAVLink_named_value_float_message(time_boot_ms & 0xFFFFFFFF, raw, value)



STATUSTEXT_MAX_CHUNKS: Final = 5


def statustext_messages(severity: Severity, text: str, text_id: int) -> list[Any]:
    """STATUSTEXT for `text` in ASCII (what ground stations and pymavlink decode).

    Up to 50 bytes: one message with id 0. Longer: MAVLink 2 chunks, all with `text_id`
    (1-65535) and chunk_seq 0, 1, ...; a text that fills its last chunk exactly gets an
    empty terminating chunk (MAVLink's STATUSTEXT). QGroundControl and MAVProxy reassemble
    them; an older client shows the chunks as separate lines, none lost.
    """
    raw = text.encode("ascii", "replace")[: STATUSTEXT_MAX_BYTES * STATUSTEXT_MAX_CHUNKS]
    if len(raw) <= STATUSTEXT_MAX_BYTES:
        return [mavlink.MAVLink_statustext_message(severity=int(severity), text=raw)]
    chunks = [raw[i : i + STATUSTEXT_MAX_BYTES] for i in range(0, len(raw), STATUSTEXT_MAX_BYTES)]
    if len(chunks[-1]) == STATUSTEXT_MAX_BYTES:
        chunks.append(b"")
    ident = (text_id - 1) % 0xFFFF + 1
    return [
        mavlink.MAVLink_statustext_message(
            severity=int(severity), text=chunk, id=ident, chunk_seq=seq
        )
        for seq, chunk in enumerate(chunks)
    ]


def mission_set_current_message(target_system: int, target_component: int, seq: int) -> Any:
    return mavlink.MAVLink_mission_set_current_message(target_system, target_component, seq)


def mission_request_list_message(
    target_system: int, target_component: int, mission_type: int
) -> Any:
    return mavlink.MAVLink_mission_request_list_message(
        target_system, target_component, mission_type
    )


def mission_request_int_message(
    target_system: int, target_component: int, seq: int, mission_type: int
) -> Any:
    return mavlink.MAVLink_mission_request_int_message(
        target_system, target_component, seq, mission_type
    )


def mission_count_message(
    target_system: int, target_component: int, count: int, mission_type: int
) -> Any:
    return mavlink.MAVLink_mission_count_message(
        target_system, target_component, count, mission_type
    )


def mission_ack_message(
    target_system: int, target_component: int, result: MissionResult, mission_type: int
) -> Any:
    return mavlink.MAVLink_mission_ack_message(
        target_system, target_component, int(result), mission_type
    )


def mission_item_int_message(target_system: int, target_component: int, item: MissionItem) -> Any:
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


