"""The companion's MAVLink side: wire <-> domain translation, the link, and its watchdogs.

This is the only companion module that speaks pymavlink (STYLE.md practice 9): everything
else sees the frozen records below, in SI units. Degrees, centi-units, millimetres and
1e-7 degrees exist only here (and in the mission file readers). MAVLINK.md is the contract.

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

Setpoint sent (MAVLINK.md "Setpoints", measured on ArduSub SITL): SET_POSITION_TARGET_LOCAL_NED,
frame LOCAL_NED (1), type_mask 2503 = position, acceleration and yaw_rate ignored: velocity
(vx, vy over ground, vz: the depth law's, NED, down positive) plus yaw (absolute heading,
rad). With a position (`velocity_setpoint: path`): type_mask 2496 = acceleration and yaw_rate
ignored: position (x, y, z local NED) + velocity + yaw, which ArduSub GUIDED takes as a
position target moving with the velocity (`guided_set_destination_posvel`; any other
combination with the acceleration used is dropped by ArduSub). Parameters:
`param_request_read_message` / `decode_param_value` (WPNAV_SPEED_UP / _DN).

pymavlink 2.4.50 predates the `mission_id` / `opaque_id` extension fields (MISSION_CURRENT,
MISSION_COUNT, MISSION_ACK); they are read from the frame's payload bytes here
(`_extension_uint32`), with MAVLink 2's trailing-zero truncation (absent == 0).

Watchdogs (pure: time comes in as arguments): `TelemetryWatchdog` judges staleness in
vehicle time while samples flow and from the wall clock when they stop; `PeerWatch` notices
an autopilot that stopped heart-beating; `CommandTracker` resends commands until acknowledged.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import struct
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, Final

os.environ["MAVLINK20"] = "1"  # MAVLink 2 before pymavlink is imported (MAVLINK.md)

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.errors import ConfigError, LinkError, MissionError, SelosError
from companion.mavenums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_REQUEST_MESSAGE,
    MAV_CMD_SET_MESSAGE_INTERVAL,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
)
from companion.mavenums import MissionResult as MissionResult
from companion.mavenums import Severity as Severity
from companion.mavenums import SubMode as SubMode
from companion.mavenums import mission_result_name as mission_result_name
from companion.mavenums import mode_name as mode_name
from companion.mission import MAV_FRAME_LOCAL_NED as MAV_FRAME_LOCAL_NED
from companion.mission import MissionItem, deg_to_e7, e7_to_deg, xy_is_position
from companion.signing import install_checker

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

#: Position (bits 0-2), acceleration (6-8) and yaw_rate (11) ignored: velocity + yaw
#: (= 2503, MAVLINK.md, measured on ArduSub SITL).
VELOCITY_YAW_TYPE_MASK: Final = 0b1001_1100_0111
#: Acceleration (6-8) and yaw_rate (11) ignored: position + velocity + yaw (= 2496).
POSITION_VELOCITY_YAW_TYPE_MASK: Final = 0b1001_1100_0000

#: MAVLink 2 start byte and the incompatibility flag of a signed frame.
_V2_MAGIC: Final = 0xFD
_IFLAG_SIGNED: Final = 0x01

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


def named_value_float_message(name: str, value: float, time_boot_ms: int) -> Any:
    """NAMED_VALUE_FLOAT `name` (ASCII, <= 10 characters) = `value`."""
    raw = name.encode("ascii")
    if not 0 < len(raw) <= NAMED_VALUE_NAME_MAX:
        raise ValueError(f"NAMED_VALUE_FLOAT name {name!r} must be 1-10 ASCII characters")
    return mavlink.MAVLink_named_value_float_message(time_boot_ms & 0xFFFFFFFF, raw, value)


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


def decode_param_value(msg: Any) -> tuple[str, float]:
    """PARAM_VALUE -> (name, value as a float)."""
    name = msg.param_id
    if isinstance(name, bytes):
        name = name.decode("ascii", errors="replace")
    value = float(msg.param_value)
    if not math.isfinite(value):
        raise PeerMessageError(f"PARAM_VALUE {name}: non-finite value")
    return str(name).rstrip("\x00"), value


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG before addressing: id and its seven parameters."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    label: str

    def message(self, target_system: int, target_component: int, confirmation: int) -> Any:
        return mavlink.MAVLink_command_long_message(
            target_system, target_component, self.command, confirmation & 0xFF, *self.params
        )


def _params(*values: float) -> tuple[float, float, float, float, float, float, float]:
    padded = (*values, *(0.0,) * (7 - len(values)))
    return (
        padded[0],
        padded[1],
        padded[2],
        padded[3],
        padded[4],
        padded[5],
        padded[6],
    )


def set_message_interval(message_id: int, rate_hz: float, label: str) -> Command:
    """MAV_CMD_SET_MESSAGE_INTERVAL: p1 = message id, p2 = interval in microseconds."""
    return Command(
        MAV_CMD_SET_MESSAGE_INTERVAL,
        _params(message_id, round(1e6 / rate_hz)),
        f"{label} at {rate_hz:g} Hz",
    )


def request_message(message_id: int, label: str) -> Command:
    """MAV_CMD_REQUEST_MESSAGE: p1 = message id."""
    return Command(MAV_CMD_REQUEST_MESSAGE, _params(message_id), f"request {label}")


def set_mode(mode: int) -> Command:
    """MAV_CMD_DO_SET_MODE, p1 = 1 (custom mode enabled), p2 = ArduSub mode number."""
    return Command(
        MAV_CMD_DO_SET_MODE,
        _params(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode),
        f"mode {mode_name(mode)}",
    )


def arm(armed: bool) -> Command:
    """MAV_CMD_COMPONENT_ARM_DISARM, p1 = 1 arm / 0 disarm (never forced)."""
    return Command(
        MAV_CMD_COMPONENT_ARM_DISARM, _params(1.0 if armed else 0.0), "arm" if armed else "disarm"
    )


#: Longest text sent as chunks (MAVLink 2 STATUSTEXT `id` / `chunk_seq`): 5 chunks.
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


# --- the link ---------------------------------------------------------------------------------

#: URL schemes the companion accepts (pymavlink connection strings, MAVLINK.md).
_NETWORK_SCHEMES: Final = ("udpin", "udpout", "udp", "tcp", "tcpin")

RawSink = Callable[[bytes, str], None]


def check_url(url: str) -> str:
    """Validate a connection string: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcp:HOST:PORT`,
    `tcpin:HOST:PORT`, or a serial device (`/dev/ttyACM0[,BAUD]`). ConfigError otherwise."""
    scheme, _, rest = url.partition(":")
    if scheme in _NETWORK_SCHEMES:
        host, _, port = rest.rpartition(":")
        good_host = bool(host) and all(c.isalnum() or c in ".-" for c in host)
        if not good_host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ConfigError(
                f"--connect: {url!r}: expected {scheme}:HOST:PORT with PORT in 1..65535"
            )
        return url
    if url.startswith("/dev/") or url.upper().startswith("COM"):
        return url
    raise ConfigError(
        f"--connect: {url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
        "tcpin:HOST:PORT or a serial device"
    )


class Link:
    """One MAVLink connection (pymavlink `mavutil`), non-blocking.

    `poll(timeout_s)` waits up to `timeout_s` for data and yields each decoded message with
    the `time.perf_counter()` of its receipt (taken before its datagram is read and parsed),
    as soon as it is parsed, so that a handler can answer a telemetry sample before the next
    datagram is read. `on_raw(frame, direction)`
    sees every whole frame, in ("in") and out ("out"). Frames that fail to parse are
    counted in `bad_frames`; with a `signing_key`, frames refused for their signature in
    `unsigned_frames` (no signature) and `bad_signature_frames` (another key, or a replayed
    timestamp; checked by `companion.signing`, not pymavlink). None of them reaches the
    caller.
    """

    def __init__(
        self,
        url: str,
        *,
        source_system: int,
        source_component: int,
        on_raw: RawSink | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.url = check_url(url)
        try:
            conn = mavutil.mavlink_connection(
                url,
                source_system=source_system,
                source_component=source_component,
                dialect="ardupilotmega",
                autoreconnect=True,
            )
        except OSError as exc:
            raise LinkError(f"{url}: cannot open the link: {exc.strerror or exc}") from None
        except Exception as exc:  # pymavlink raises bare Exception/ValueError for bad strings
            raise ConfigError(f"--connect: {url!r}: {exc}") from None
        self._conn = conn
        if signing_key is not None:
            if len(signing_key) != 32:
                raise ConfigError("--signing-key: the key must be 32 bytes")
            conn.setup_signing(signing_key, sign_outgoing=True)
            # verify before recording a stream's timestamp (pymavlink records first, so a
            # forged frame from the future would lock the autopilot out: companion.signing)
            install_checker(conn.mav, signing_key)
        self._on_raw = on_raw
        self.signed = signing_key is not None
        self.bad_frames = 0
        self.unsigned_frames = 0
        self.bad_signature_frames = 0
        if on_raw is not None:
            conn.mav.set_send_callback(self._sent)
        fd = getattr(conn, "fd", None)
        port = getattr(conn, "port", None)
        if port is not None and hasattr(port, "fileno"):
            fd = port.fileno()
        self._fd: int | None = fd if isinstance(fd, int) and fd >= 0 else None

    def set_raw_sink(self, on_raw: RawSink | None) -> None:
        """Where whole frames go (both directions); None: nowhere."""
        self._on_raw = on_raw
        self._conn.mav.set_send_callback(self._sent)

    def _sent(self, msg: Any) -> None:
        if self._on_raw is not None:
            self._on_raw(bytes(msg.get_msgbuf()), "out")

    @property
    def source_system(self) -> int:
        return int(self._conn.mav.srcSystem)

    def set_source_system(self, system_id: int) -> None:
        """Adopt the vehicle's sysid once it is known (MAVLINK.md: same sysid as the vehicle)."""
        self._conn.mav.srcSystem = system_id

    def send(self, msg: Any) -> None:
        try:
            self._conn.mav.send(msg)
        except OSError as exc:  # pymavlink swallows most UDP errors; TCP/serial may raise
            raise LinkError(f"{self.url}: send failed: {exc.strerror or exc}") from None

    def poll(self, timeout_s: float) -> Iterator[tuple[Any, float]]:
        """Messages received within `timeout_s` (see the class docstring)."""
        if self._fd is not None:
            try:
                ready, _, _ = select.select([self._fd], [], [], max(timeout_s, 0.0))
            except (OSError, ValueError) as exc:
                raise LinkError(f"{self.url}: link closed: {exc}") from None
            if not ready:
                return
        elif timeout_s > 0.0:
            time.sleep(min(timeout_s, 0.005))
        while True:
            t_rx = time.perf_counter()  # before the datagram is read and parsed
            try:
                msg = self._conn.recv_msg()
            except OSError as exc:
                raise LinkError(f"{self.url}: receive failed: {exc.strerror or exc}") from None
            if msg is None:
                return
            if msg.get_type() == "BAD_DATA":
                self._count_bad(msg)
                continue
            yield msg, t_rx
            if self._on_raw is not None:  # after the handler: off the receipt-to-send path
                self._on_raw(bytes(msg.get_msgbuf()), "in")

    def _count_bad(self, msg: Any) -> None:
        """A BAD_DATA from pymavlink: a signature refused (its reason says so), or junk."""
        if "signature" not in str(getattr(msg, "reason", "")):
            self.bad_frames += 1
            return
        data = bytes(getattr(msg, "data", b""))
        if len(data) > 2 and data[0] == _V2_MAGIC and data[2] & _IFLAG_SIGNED:
            self.bad_signature_frames += 1
        else:
            self.unsigned_frames += 1

    @property
    def refused_frames(self) -> int:
        """Frames refused for their signature (none without a signing key)."""
        return self.unsigned_frames + self.bad_signature_frames

    def close(self) -> None:
        with contextlib.suppress(OSError):  # closing a socket that is already gone
            self._conn.close()


def wait_for_autopilot(
    link: Link,
    *,
    timeout_s: float,
    system_id: int | None = None,
    heartbeat: Callable[[], Any] = lambda: heartbeat_message(active=False),
    clock: Callable[[], float] = time.monotonic,
) -> Heartbeat:
    """Heartbeat at 1 Hz (a udpin peer learns our address from it) until an autopilot's
    HEARTBEAT arrives; LinkError after `timeout_s`."""
    deadline = clock() + timeout_s
    next_beat = 0.0
    while True:
        now = clock()
        if now >= next_beat:
            link.send(heartbeat())
            next_beat = now + 1.0
        for msg, _ in link.poll(max(min(0.1, deadline - now), 0.0)):
            if msg.get_type() != "HEARTBEAT":
                continue
            beat = decode_heartbeat(msg)
            if beat.is_autopilot and system_id in (None, beat.system_id):
                return beat
        if clock() >= deadline:
            raise LinkError(
                f"no autopilot heartbeat on {link.url} within {timeout_s:g} s "
                "(is the autopilot running, and is the URL right?)"
            )


# --- watchdogs (pure: times are arguments) ----------------------------------------------------


class TelemetryWatchdog:
    """Staleness of the navigation samples (MAVLINK.md: stream setpoints well inside the
    autopilot's 3 s timeout; stop when telemetry lapses).

    While samples flow, time is the vehicle's: `sample()` reports a vehicle-time gap longer
    than `stale_after_s` between two samples. When they stop, only the wall clock moves:
    `fresh(wall_s)` converts the wall time since the last sample into vehicle time with the
    observed rate of the vehicle clock (`speedup`, e.g. 20 for a bridge at --speedup 20),
    and calls the data stale beyond `stale_after_s`, but never before `min_wall_gap_s` of
    wall time. A simulator that stalls for a moment stalls its vehicle clock too, so a short
    wall-time silence at a high speed-up is no vehicle-time gap; 0.3 s of wall silence is
    more than such stalls (up to ~0.1 s seen on a loaded machine). Staleness only decides
    what is reported: setpoints go out one per sample, so none are sent without telemetry.
    """

    def __init__(self, stale_after_s: float, *, min_wall_gap_s: float = 0.3, window: int = 40):
        self.stale_after_s = stale_after_s
        self.min_wall_gap_s = min_wall_gap_s
        self._history: deque[tuple[float, float]] = deque(maxlen=window)

    def reset(self) -> None:
        """Forget the history (after an autopilot restart the vehicle clock starts again)."""
        self._history.clear()

    def sample(self, t_vehicle_s: float, wall_s: float) -> float | None:
        """Record a sample; return the vehicle-time gap since the previous one if stale."""
        gap = None
        if self._history:
            dt = t_vehicle_s - self._history[-1][0]
            if dt > self.stale_after_s:
                gap = dt
                self._history.clear()  # the rate estimate spans no pause
        self._history.append((t_vehicle_s, wall_s))
        return gap

    @property
    def speedup(self) -> float:
        """Vehicle seconds per wall second over the recent samples (1 until measurable)."""
        if len(self._history) < 2:
            return 1.0
        (tv0, tw0), (tv1, tw1) = self._history[0], self._history[-1]
        if tw1 - tw0 < 0.02 or tv1 <= tv0:
            return 1.0
        return min(max((tv1 - tv0) / (tw1 - tw0), 0.01), 1000.0)

    def fresh(self, wall_s: float) -> bool:
        if not self._history:
            return False
        wall_age = wall_s - self._history[-1][1]
        if wall_age <= self.min_wall_gap_s:
            return True
        return wall_age * self.speedup <= self.stale_after_s

    def last_wall_s(self) -> float | None:
        return self._history[-1][1] if self._history else None


class PeerWatch:
    """Whether a peer's heartbeats still arrive (wall clock: heartbeats are 1 Hz of it)."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._last_wall_s: float | None = None

    def beat(self, wall_s: float) -> None:
        self._last_wall_s = wall_s

    def alive(self, wall_s: float) -> bool:
        return self._last_wall_s is not None and wall_s - self._last_wall_s <= self.timeout_s


@dataclass(slots=True)
class _Pending:
    command: Command
    first_s: float
    last_s: float
    tries: int
    sent: bool = True  # False: queued behind another command with its id


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    """A command's end: acknowledged with `result`, or unanswered (`result` None)."""

    command: Command
    result: int | None

    @property
    def accepted(self) -> bool:
        return self.result == MAV_RESULT_ACCEPTED

    def describe(self) -> str:
        if self.result is None:
            return f"{self.command.label}: no COMMAND_ACK"
        return f"{self.command.label}: {MAV_RESULT_NAMES.get(self.result, self.result)}"


class CommandTracker:
    """Sends COMMAND_LONGs and resends them until a COMMAND_ACK (MAVLINK.md: clients resend
    every 0.5 s; duplicates are harmless). An ack carries only the command id, so one
    command per id is in flight at a time: another with the same id (the four
    SET_MESSAGE_INTERVALs of a connection) waits until the first is answered or given up,
    and an ack resolves the command in flight. (With several in flight, a lost ack of one
    was taken by another's, and the one whose ack was lost was never resent: over a lossy
    radio a stream could stay at its default rate.) Pure: returns messages, takes times."""

    def __init__(
        self, target_system: int, target_component: int, *, timeout_s: float, retries: int
    ) -> None:
        self.target_system = target_system
        self.target_component = target_component
        self.timeout_s = timeout_s
        self.retries = retries
        self._pending: list[_Pending] = []

    def submit(self, command: Command, now_s: float) -> Any | None:
        """Track `command`, replacing a pending identical one; return its first message, or
        None while another command with its id is in flight (`poll` sends it after)."""
        self._pending = [p for p in self._pending if p.command != command]
        queued = self._in_flight(command.command) is not None
        self._pending.append(_Pending(command, now_s, now_s, 0, sent=not queued))
        if queued:
            return None
        return command.message(self.target_system, self.target_component, 0)

    def _in_flight(self, command_id: int) -> _Pending | None:
        return next((p for p in self._pending if p.sent and p.command.command == command_id), None)

    def pending(self, command: Command) -> bool:
        return any(p.command == command for p in self._pending)

    def on_ack(self, ack: CommandAck) -> CommandOutcome | None:
        if ack.result == MAV_RESULT_IN_PROGRESS:
            return None
        p = self._in_flight(ack.command)
        if p is None:
            return None
        self._pending.remove(p)
        return CommandOutcome(p.command, ack.result)

    def poll(self, now_s: float) -> tuple[list[Any], list[CommandOutcome]]:
        """(messages to resend, commands that ran out of tries)."""
        resend: list[Any] = []
        failed: list[CommandOutcome] = []
        for p in list(self._pending):
            if not p.sent:
                if self._in_flight(p.command.command) is None:  # its turn
                    p.sent, p.first_s, p.last_s = True, now_s, now_s
                    resend.append(p.command.message(self.target_system, self.target_component, 0))
                continue
            if now_s - p.last_s < self.timeout_s:
                continue
            if p.tries >= self.retries:
                self._pending.remove(p)
                failed.append(CommandOutcome(p.command, None))
                continue
            p.tries += 1
            p.last_s = now_s
            resend.append(p.command.message(self.target_system, self.target_component, p.tries))
        return resend, failed

    def clear(self) -> None:
        self._pending.clear()
