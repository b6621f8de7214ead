"""The bridge's inbound MAVLink: wire frames -> the domain types of `types`.

With `sim_bridge.mavlink.encode` (outbound) the only bridge modules that import pymavlink,
and the only ones where centidegrees, mm, cm/s and `time_boot_ms` exist (1e-7 degrees also
live in `companion.missions.model.MissionItem`, which mirrors MISSION_ITEM_INT). MAVLink 2, dialect
`ardupilotmega` (pymavlink's generated v2.0 module is imported directly, so the protocol
version does not depend on the `MAVLINK20` environment variable; it is set anyway for any
`mavutil` imported later in the same process).

Inbound: `FrameDecoder.decode_datagram` splits a UDP datagram into frames and decodes each
on its own, so one bad frame (truncated, wrong CRC, bad signature, unknown id, junk between
frames) is counted and skipped without losing its neighbours; `to_event` turns a decoded
message into an `Event` (None for messages the vehicle does not handle).

Outbound: `sim_bridge.mavlink.encode` builds the messages (the other module that imports
pymavlink); this module is what they share: `new_mavlink`, `time_boot_ms`.

Signing: `companion.mavlink.signing.SignatureChecker` verifies MAVLink 2 signatures on receive
(after the CRC), the outgoing side is pymavlink's own signing on each link's codec object.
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
from companion.mavlink.signing import SignatureChecker
from companion.missions.model import (
    MAX_LAT_E7,
    MAX_LON_E7,
    MissionItem,
    deg_to_e7,
    xy_is_position,
)
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandRequest,
    Event,
    Heartbeat,
    MissionAckIn,
    MissionClearAll,
    MissionCount,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    PingRequest,
    PositionTarget,
    RequestDataStream,
    SetModeRequest,
    TimesyncRequest,
    UnsupportedTarget,
)

MAVError = mavlink2.MAVError

_MS_PER_S: Final = 1000.0
_UINT32: Final = 1 << 32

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
