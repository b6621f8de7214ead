"""Domain types shared by the bridge's MAVLink modules: who spoke, what to answer.

The bridge's pure cores (`mission`, `ardusub`) consume the decoded events of
`codec` and return `Reply` objects; `codec` turns those into wire messages and the
shell (`serve`) sends them. Nothing here imports pymavlink, touches a socket or reads a
clock. The enum values are MAVLink's (common.xml / ardupilotmega.xml), because they are
the identity of the thing (ArduSub mode 4 *is* GUIDED), not a unit.

| type | meaning |
|---|---|
| `Peer` | a MAVLink component on one of the bridge's links: (link index, sysid, compid) |
| `Event` | a decoded incoming message the vehicle handles (`Heartbeat`, `CommandRequest`, ...) |
| `Reply` | a `ReplyBody` for one peer (`to`), or for every link (`to=None`) |
| `SubMode` | ArduSub flight modes (HEARTBEAT custom_mode) |
| `MavResult` | COMMAND_ACK results |
| `MissionResult` | MISSION_ACK results |
| `MissionType` | mission / fence / rally |
| `MissionState` | MISSION_CURRENT.mission_state |
| `Severity` | STATUSTEXT severities |

Events carry SI values as the wire has them (m, m/s, rad); nothing here is in degrees or
1e-7 degrees except inside `MissionItem` (which mirrors MISSION_ITEM_INT).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

from companion.mavlink.enums import MavResult as MavResult
from companion.mavlink.enums import MissionResult as MissionResult
from companion.mavlink.enums import MissionState as MissionState
from companion.mavlink.enums import MissionType as MissionType
from companion.mavlink.enums import Severity as Severity
from companion.mavlink.enums import SubMode as SubMode
from companion.mavlink.enums import SystemStatus as SystemStatus
from companion.missions.model import MissionItem

#: The vehicle's identity (MAVLINK.md "Identities"): MAVSDK only treats compid 1 as an
#: autopilot.
VEHICLE_SYSID: Final = 1
VEHICLE_COMPID: Final = 1


@dataclass(frozen=True, slots=True)
class Peer:
    """A component that spoke to the bridge: the link it used and its MAVLink address."""

    link: int
    sysid: int
    compid: int


# --- incoming events (decoded by codec; SI units, wire enums) -----------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat:
    mav_type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int


@dataclass(frozen=True, slots=True)
class PingRequest:
    """A PING addressed to nobody (target_system 0): a request to answer."""

    time_usec: int
    seq: int


@dataclass(frozen=True, slots=True)
class TimesyncRequest:
    """TIMESYNC with tc1 == 0: a request; ts1 is the sender's time (ns)."""

    ts1_ns: int


@dataclass(frozen=True, slots=True)
class SetModeRequest:
    """The SET_MODE message (acked as command 11)."""

    base_mode: int
    custom_mode: int


@dataclass(frozen=True, slots=True)
class CommandRequest:
    """COMMAND_LONG or COMMAND_INT; for COMMAND_INT, params[4:6] are x, y as floats."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0
    int_form: bool = False


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    pass


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """By `name` when `index` is -1, else by index."""

    name: str
    index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    name: str
    value: float
    param_type: int


@dataclass(frozen=True, slots=True)
class RequestDataStream:
    stream_id: int
    rate_hz: int
    start: bool


@dataclass(frozen=True, slots=True)
class PositionTarget:
    """SET_POSITION_TARGET_LOCAL_NED as sent: frame and mask not yet interpreted.

    | field | unit | frame |
    |---|---|---|
    | north_m, east_m, down_m | m | `frame` (x, y, z) |
    | vel_north_m_s, vel_east_m_s, vel_down_m_s | m/s | `frame` (vx, vy, vz) |
    | yaw_rad | rad | absolute, except BODY_OFFSET_NED (relative) |
    | yaw_rate_rad_s | rad/s | |
    """

    frame: int
    type_mask: int
    north_m: float
    east_m: float
    down_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class AttitudeTarget:
    """SET_ATTITUDE_TARGET: quaternion (w, x, y, z) and `thrust` (a climb rate on a sub)."""

    type_mask: int
    q: tuple[float, float, float, float]
    thrust: float


@dataclass(frozen=True, slots=True)
class MissionCount:
    count: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionItemIn:
    """MISSION_ITEM_INT or (legacy, `int_form=False`) MISSION_ITEM.

    `item` is None when the wire values cannot form a `MissionItem` (latitude out of range,
    infinite parameter); `invalid` then says which MISSION_ACK result to answer.
    """

    seq: int
    mission_type: int
    item: MissionItem | None
    int_form: bool
    invalid: MissionResult = MissionResult.ACCEPTED


@dataclass(frozen=True, slots=True)
class MissionRequest:
    """MISSION_REQUEST_INT, or legacy MISSION_REQUEST (`int_form=False`)."""

    seq: int
    mission_type: int
    int_form: bool


@dataclass(frozen=True, slots=True)
class MissionRequestList:
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionAckIn:
    result: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionClearAll:
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionSetCurrent:
    seq: int


@dataclass(frozen=True, slots=True)
class UnsupportedTarget:
    """A setpoint message the bridge does not follow (SET_POSITION_TARGET_GLOBAL_INT):
    counted and reported as dropped rather than ignored in silence."""

    kind: str


Event = (
    Heartbeat
    | PingRequest
    | TimesyncRequest
    | SetModeRequest
    | CommandRequest
    | ParamRequestList
    | ParamRequestRead
    | ParamSet
    | RequestDataStream
    | PositionTarget
    | AttitudeTarget
    | UnsupportedTarget
    | MissionCount
    | MissionItemIn
    | MissionRequest
    | MissionRequestList
    | MissionAckIn
    | MissionClearAll
    | MissionSetCurrent
)


# --- reply bodies (what the cores ask the shell to send) --------------------------------------


@dataclass(frozen=True, slots=True)
class CommandAck:
    command: int
    result: MavResult


@dataclass(frozen=True, slots=True)
class StatusText:
    severity: Severity
    text: str


@dataclass(frozen=True, slots=True)
class ParamValue:
    """PARAM_VALUE; `value` as a float whatever the type (ArduPilot's C-cast encoding)."""

    name: str
    value: float
    param_type: int
    count: int
    index: int


@dataclass(frozen=True, slots=True)
class MessageInterval:
    """MESSAGE_INTERVAL: interval_us > 0, -1 (off) or 0 (not available)."""

    message_id: int
    interval_us: int


@dataclass(frozen=True, slots=True)
class SendMessage:
    """Send telemetry message `message_id` now, built from the vehicle's state."""

    message_id: int


@dataclass(frozen=True, slots=True)
class PingReply:
    time_usec: int
    seq: int


@dataclass(frozen=True, slots=True)
class TimesyncReply:
    tc1_ns: int
    ts1_ns: int


@dataclass(frozen=True, slots=True)
class MissionItemReached:
    seq: int


@dataclass(frozen=True, slots=True)
class MissionCountOut:
    count: int
    mission_type: int
    mission_id: int


@dataclass(frozen=True, slots=True)
class MissionRequestOut:
    seq: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionItemOut:
    item: MissionItem
    int_form: bool


@dataclass(frozen=True, slots=True)
class MissionAckOut:
    result: MissionResult
    mission_type: int
    mission_id: int = 0


ReplyBody = (
    CommandAck
    | StatusText
    | ParamValue
    | MessageInterval
    | SendMessage
    | PingReply
    | TimesyncReply
    | MissionItemReached
    | MissionCountOut
    | MissionRequestOut
    | MissionItemOut
    | MissionAckOut
)


@dataclass(frozen=True, slots=True)
class Reply:
    """`body` for `to` (on its link, addressed to its sysid/compid), or for every link."""

    to: Peer | None
    body: ReplyBody
