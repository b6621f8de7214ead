"""The bridge's vehicle in-process, behind a link object the companion can use: no sockets.

`LoopbackLink` has the part of `companion.mavlink.link.Link` the companion's `Runner` uses (`send`,
`poll`, `url`, the frame counters, `source_system`, `set_source_system`; no signing). Every
message either way is packed into real MAVLink 2 frame bytes and decoded again, with the
codec the bridge uses (`sim_bridge.mavlink.codec`) on the vehicle's side and pymavlink's parser on
the companion's, so the companion talks to the same `VehicleCore` as `selos-bridge serve` does
(modes, arming, GUIDED with its timeouts, the mission protocol, telemetry rates) with the
same encoding, but on a clock the caller advances: `advance(seconds)` runs the vehicle's
physics and sends what falls due (telemetry at the rates asked for, a HEARTBEAT each
second of vehicle time). Deterministic, so tests can break things at exact vehicle times.

The vehicle is link 0; `gcs_upload` / `gcs_clear` act as a ground station on link 1 (its
replies are not delivered anywhere), and `gcs_send` delivers a ground station's message to
the companion as the bridge's router forwards it (addressed to the companion, or
broadcast; the companion's answers are in `received` with everything else it sent).
`paused` drops everything in both directions (a radio that went quiet; what the companion
sent meanwhile is kept in `lost`); `inject` delivers a frame the vehicle would never send
itself.
`delay_s` holds every message, both ways, that long on the caller's wall clock (a slow
radio; the companion's link-delay compensation measures it with TIMESYNC).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator
from typing import Any, Final

from companion.missions.model import Mission
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.codec import FrameDecoder, new_mavlink, targets, to_event
from sim_bridge.mavlink.encode import encode_reply, encode_telemetry
from sim_bridge.mavlink.telemetry import Msg, Telemetry
from sim_bridge.mavlink.types import (
    MissionAckOut,
    MissionClearAll,
    MissionCount,
    MissionItemIn,
    MissionResult,
    Peer,
    Reply,
    SendMessage,
)

VEHICLE_SYSID: Final = 1
VEHICLE_COMPID: Final = 1
COMPANION_COMPID: Final = 191
#: A ground station on the vehicle's second link (for uploads made by a test).
GCS: Final = Peer(link=1, sysid=255, compid=190)
HEARTBEAT_PERIOD_S: Final = 1.0


class LoopbackLink:
    """The companion's end of a link to an in-process `VehicleCore` (module docstring)."""

    url = "loopback:vehicle"

    def __init__(
        self, vehicle: VehicleCore, wall: Callable[[], float], *, delay_s: float = 0.0
    ) -> None:
        self.vehicle = vehicle
        self.delay_s = delay_s
        self.wall = wall  # the clock of the mission-transfer timeouts (the companion's)
        self.bad_frames = 0
        self.signed = False  # no MAVLink 2 signing in-process: nothing is refused for it
        self.unsigned_frames = 0
        self.bad_signature_frames = 0
        self.paused = False
        #: (vehicle time, message) of every message the vehicle took from the companion
        self.received: list[tuple[float, Any]] = []
        #: (vehicle time, message) of every message from the companion that `paused` lost
        self.lost: list[tuple[float, Any]] = []
        self._src = 1
        self._vehicle_mav = new_mavlink(VEHICLE_SYSID, VEHICLE_COMPID)
        self._decoder = FrameDecoder(new_mavlink(VEHICLE_SYSID, VEHICLE_COMPID), None)
        self._parser = new_mavlink(self._src, COMPANION_COMPID)
        self._outbox: deque[tuple[float, Any]] = deque()  # (wall time sent, message)
        self._uplink: deque[tuple[float, bytes]] = deque()  # (wall time sent, frame)
        self._next_heartbeat_s = 0.0

    # --- the companion's side --------------------------------------------------------------

    @property
    def source_system(self) -> int:
        return self._src

    def set_source_system(self, sysid: int) -> None:
        self._src = sysid

    def send(self, msg: Any) -> None:
        """A message from the companion, as frame bytes into the vehicle's decoder (after
        `delay_s`)."""
        frame = bytes(msg.pack(new_mavlink(self._src, COMPANION_COMPID)))
        if self.paused:
            self.lost.append((self.vehicle.t_s, msg))
            return
        if self.delay_s > 0.0:
            self._uplink.append((self.wall(), frame))
            return
        self._to_vehicle(frame)

    def _deliver_uplink(self) -> None:
        """The companion's frames held `delay_s` or longer, into the vehicle."""
        due = self.wall() - self.delay_s + 1e-9
        while self._uplink and self._uplink[0][0] <= due:
            self._to_vehicle(self._uplink.popleft()[1])

    def _to_vehicle(self, frame: bytes) -> None:
        for dec in self._decoder.decode_datagram(frame):
            self.received.append((self.vehicle.t_s, dec.msg))
            target_system, target_component = targets(dec.msg)  # -1: no such field
            if target_system not in (-1, 0, VEHICLE_SYSID) or target_component not in (
                -1,
                0,
                VEHICLE_COMPID,
            ):
                continue
            event = to_event(dec.msg)
            if event is not None:
                peer = Peer(0, dec.sysid, dec.compid)
                self.deliver(self.vehicle.handle(event, peer, self.wall()))

    def poll(self, timeout_s: float) -> Iterator[tuple[Any, float]]:
        """What the vehicle sent since the last poll, `delay_s` ago or earlier (never waits:
        time is the caller's)."""
        self._deliver_uplink()
        due = self.wall() - self.delay_s + 1e-9
        while self._outbox and self._outbox[0][0] <= due:
            yield self._outbox.popleft()[1], self.wall()

    # --- the vehicle's side ----------------------------------------------------------------

    def reboot(self, vehicle: VehicleCore) -> None:
        """Put a freshly booted vehicle behind the link (its clock starts from 0)."""
        self.vehicle = vehicle
        self._next_heartbeat_s = 0.0

    def deliver(self, replies: list[Reply]) -> None:
        """The vehicle's replies that go to link 0 (or to every link), as frames."""
        telemetry: Telemetry | None = None
        for reply in replies:
            if reply.to is not None and reply.to.link != 0:
                continue
            if telemetry is None and isinstance(reply.body, SendMessage):
                telemetry = self.vehicle.telemetry()
            out = encode_reply(reply, telemetry)
            if out is not None:
                self._emit(out.pack(self._vehicle_mav))

    def inject(self, msg: Any) -> None:
        """A message as if the vehicle had sent it (for faults it cannot produce itself)."""
        self._emit(bytes(msg.pack(self._vehicle_mav)))

    def _emit(self, frame: bytes) -> None:
        if self.paused:
            return
        msgs = self._parser.parse_buffer(bytearray(frame)) or []
        now = self.wall()
        self._outbox.extend((now, msg) for msg in msgs)

    def advance(self, seconds: float) -> None:
        """Run the vehicle for `seconds` of its time, then send what is due."""
        self._deliver_uplink()
        vehicle = self.vehicle
        n = max(1, round(seconds / vehicle.step_s))
        replies, _ = vehicle.advance(n)
        self.deliver(replies)
        self.deliver(vehicle.poll(self.wall()))
        due = vehicle.telemetry_due(0)
        if vehicle.t_s >= self._next_heartbeat_s - 1e-9:
            self._next_heartbeat_s = vehicle.t_s + HEARTBEAT_PERIOD_S
            if Msg.HEARTBEAT not in due:
                due.append(Msg.HEARTBEAT)
        if due:
            telemetry = vehicle.telemetry()
            for msg in due:
                self._emit(encode_telemetry(msg, telemetry).pack(self._vehicle_mav))

    # --- a ground station on link 1 --------------------------------------------------------

    def gcs_upload(self, mission: Mission) -> None:
        """Upload `mission` as a well-behaved ground station would; it must be accepted."""
        items = mission.all_items()
        replies = self.vehicle.handle(MissionCount(len(items), 0), GCS, self.wall())
        for item in items:
            replies = self.vehicle.handle(MissionItemIn(item.seq, 0, item, True), GCS, self.wall())
        self.deliver(replies)
        last = replies[-1].body if replies else None
        if not (isinstance(last, MissionAckOut) and last.result is MissionResult.ACCEPTED):
            raise AssertionError(f"the vehicle did not accept the upload: {last!r}")

    def gcs_send(self, msg: Any, *, sysid: int = GCS.sysid, compid: int = 230) -> None:
        """A ground station's message (MAVProxy's identity, 255/230, by default) to the
        companion, as frame bytes."""
        self._emit(bytes(msg.pack(new_mavlink(sysid, compid))))

    def gcs_clear(self) -> None:
        """MISSION_CLEAR_ALL from the ground station."""
        self.deliver(self.vehicle.handle(MissionClearAll(0), GCS, self.wall()))
