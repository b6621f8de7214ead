"""The MAVLink mission microservice as ArduPilot serves it (MAVLINK.md "Missions"). Pure.

A state machine over decoded events (`types`): no sockets, no clock, no pymavlink. Time
comes in as `now_s` (the shell passes wall-clock seconds: transfer timeouts are about the
client on the other end of the link, not about the simulated vehicle, so they stay the same
whatever `--speedup` is).

Behaviour (ArduPilot `GCS_MAVLink/MissionItemProtocol.cpp`, with the differences noted):

| event | answer |
|---|---|
| MISSION_COUNT n from P | MISSION_REQUEST_INT 0 to P (n = 0: the store is cleared, ACCEPTED) |
| ... n above capacity | NO_SPACE |
| ... from P during P's upload | the upload restarts |
| ... from Q during P's upload | DENIED (P's upload goes on) |
| MISSION_ITEM(_INT) seq = expected | stored, next requested; after the last: ACCEPTED |
| item with seq > expected | INVALID_SEQUENCE (the upload goes on) |
| item with seq < expected | a duplicate: ignored, expected item requested again (1) (4) |
| item from another client | DENIED |
| invalid item | its result (UNSUPPORTED_FRAME, UNSUPPORTED, INVALID_PARAMn); upload abandoned |
| no item for `rerequest_interval_s` | the request again |
| no item for `upload_timeout_s` | OPERATION_CANCELLED, upload abandoned |
| MISSION_ACK with an error from the uploader mid-upload | upload abandoned (the client cancelled) |
| MISSION_ACK ACCEPTED (a download's last word, maybe late) | ignored |
| item seq < last from the client of the completed upload | a late duplicate: ignored (3) |
| MISSION_REQUEST_LIST | MISSION_COUNT (DENIED during an upload of that type) |
| MISSION_REQUEST(_INT) seq | MISSION_ITEM(_INT) seq; out of range: INVALID_SEQUENCE (2) |
| MISSION_CLEAR_ALL | ACCEPTED (ERROR during an upload of that type) |

(1) ArduPilot answers INVALID_SEQUENCE, which some clients take as the end of the upload.
(2) Stateless, so pipelined and duplicate requests just work, and no final ACK is awaited.
(3) ArduPilot answers ERROR, which a client still waiting for the final ACK takes as failure.
(4) Unless a request went out less than `DUPLICATE_REQUEST_GAP_S` ago (below).

On a bad radio (duplicated, delayed, reordered datagrams): items are re-requested after
mavlink.io's item timeout (0.25 s; ArduPilot waits 1 s), and a duplicate item answered at
once by a request would make the client answer twice, whose duplicate is answered again...
for the rest of the upload: so a duplicate right after a request gets no answer (the timer
re-requests if needed).

An upload is assembled aside and replaces the stored mission only when complete, so a failed
or abandoned upload leaves the previous mission in place (ArduPilot writes items in place).

Mission type 0 (mission): ArduPilot's layout, home at seq 0 and counted. The uploaded item 0
is accepted but not kept: a download returns the vehicle's home there, as ArduPilot does.
Fence (1) and rally (2) items are stored as uploaded (no home).
"""

from __future__ import annotations

import math
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field, replace
from typing import Final

from companion.errors import MissionError
from companion.missions.model import GLOBAL_FRAMES, MAV_FRAME_MISSION, Mission, MissionItem
from sim_bridge.mavlink.types import (
    Event,
    MissionAckIn,
    MissionAckOut,
    MissionClearAll,
    MissionCount,
    MissionCountOut,
    MissionItemIn,
    MissionItemOut,
    MissionRequest,
    MissionRequestList,
    MissionRequestOut,
    MissionResult,
    MissionType,
    Peer,
    Reply,
)

#: Seconds without the requested item before it is requested again: mavlink.io's timeout
#: for mission items (ArduPilot: 1 s).
REREQUEST_INTERVAL_S: Final = 0.25
#: A duplicate item this soon after a request is not answered with another (see above).
DUPLICATE_REQUEST_GAP_S: Final = 0.05
#: Seconds without any item before an upload is cancelled (ArduPilot: 8 s).
UPLOAD_TIMEOUT_S: Final = 8.0
#: Capacity per mission type (items, home included). ArduPilot's depends on its storage;
#: these are the order of a SITL build's.
DEFAULT_CAPACITY: Final = {MissionType.MISSION: 700, MissionType.FENCE: 100, MissionType.RALLY: 20}
#: Largest |altitude| of a location (ArduPilot `LOCATION_ALT_MAX_M`).
LOCATION_ALT_MAX_M: Final = 83000.0

#: Mission commands accepted in a mission (the common subset of ArduPilot's
#: `AP_Mission::mavlink_int_to_mission_cmd`); anything else gets UNSUPPORTED.
MISSION_COMMANDS: Final = frozenset(
    {
        16, 17, 18, 19, 20, 21, 22, 82, 92, 93,  # NAV_*
        112, 114, 115,  # CONDITION_DELAY / _DISTANCE / _YAW
        177, 178, 179, 181, 182, 183, 184, 189, 195, 197,  # DO_JUMP .. DO_SET_ROI_NONE
        201, 202, 203, 205, 206, 211, 1000,  # DO_SET_ROI .. DO_GIMBAL_MANAGER_PITCHYAW
    }
)  # fmt: skip
#: Commands whose x/y/z are a location, so the frame must be global (ArduPilot
#: `AP_Mission::stored_in_location`): navigation commands with a position, set-home, ROIs.
LOCATION_COMMANDS: Final = frozenset({16, 17, 18, 19, 21, 22, 82, 179, 189, 195, 201})
#: Fence vertices / circles / return point, and rally points.
FENCE_COMMANDS: Final = frozenset({5000, 5001, 5002, 5003, 5004})
RALLY_COMMANDS: Final = frozenset({5100})
#: Frames a location may be given in (global, or MAV_FRAME_MISSION, which ArduPilot reads as
#: absolute altitude).
LOCATION_FRAMES: Final = GLOBAL_FRAMES | {MAV_FRAME_MISSION}

_STORED_TYPES: Final = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


def mission_checksum(items: tuple[MissionItem, ...]) -> int:
    """A 32-bit id of a set of items (MISSION_CURRENT.mission_id / MISSION_ACK.opaque_id).

    CRC-32 over every field, so the same content always gets the same id; never 0, which
    means "no mission".
    """
    if not items:
        return 0
    crc = 0
    for it in items:
        crc = zlib.crc32(
            struct.pack(
                "<HBHBBffffiifB",
                it.seq,
                it.frame,
                it.command,
                it.current,
                it.autocontinue,
                it.param1,
                it.param2,
                it.param3,
                it.param4,
                it.x,
                it.y,
                it.z,
                it.mission_type,
            ),
            crc,
        )
    return crc or 1


def check_item(item: MissionItem, mission_type: MissionType) -> MissionResult:
    """ACCEPTED, or the MISSION_ACK result ArduPilot gives for this item."""
    command = item.command
    if mission_type is MissionType.MISSION:
        if command not in MISSION_COMMANDS:
            return MissionResult.UNSUPPORTED
        located = command in LOCATION_COMMANDS
    else:
        allowed = FENCE_COMMANDS if mission_type is MissionType.FENCE else RALLY_COMMANDS
        if command not in allowed:
            return MissionResult.UNSUPPORTED
        located = True
    if located:
        if item.frame not in LOCATION_FRAMES:
            return MissionResult.UNSUPPORTED_FRAME
        if not (math.isfinite(item.z) and abs(item.z) < LOCATION_ALT_MAX_M):
            return MissionResult.INVALID_PARAM7
    return MissionResult.ACCEPTED


@dataclass(slots=True)
class _Upload:
    """An upload in progress: who, how many, what has arrived, when."""

    peer: Peer
    mission_type: MissionType
    count: int
    started_s: float
    items: list[MissionItem] = field(default_factory=list)
    last_receive_s: float = 0.0
    last_request_s: float = 0.0

    @property
    def expected(self) -> int:
        return len(self.items)


@dataclass(slots=True)
class _Completed:
    """The last completed upload, to re-acknowledge a resent last item."""

    peer: Peer
    mission_type: MissionType
    last_seq: int
    mission_id: int


class MissionServer:
    """The vehicle's mission, fence and rally stores and their transfer protocol.

    `home` is item 0 of every downloaded mission. `handle` takes a decoded event from `peer`
    at `now_s`; `poll(now_s)` drives re-requests and timeouts. Both return the replies to
    send. `revision` increases whenever the stored mission (type 0) changes.
    """

    def __init__(
        self,
        home: MissionItem,
        *,
        capacity: dict[MissionType, int] | None = None,
        rerequest_interval_s: float = REREQUEST_INTERVAL_S,
        upload_timeout_s: float = UPLOAD_TIMEOUT_S,
    ) -> None:
        if home.seq != 0 or home.mission_type != MissionType.MISSION:
            raise ValueError("home must be a mission item with seq 0")
        if not (0.0 < rerequest_interval_s < upload_timeout_s):
            raise ValueError("need 0 < rerequest_interval_s < upload_timeout_s")
        self._home = home
        self._capacity = dict(DEFAULT_CAPACITY if capacity is None else capacity)
        self._rerequest_s = rerequest_interval_s
        self._timeout_s = upload_timeout_s
        self._stores: dict[MissionType, tuple[MissionItem, ...]] = {t: () for t in _STORED_TYPES}
        self._ids: dict[MissionType, int] = {t: 0 for t in _STORED_TYPES}
        self._uploads: dict[MissionType, _Upload] = {}
        self._completed: _Completed | None = None
        self.revision = 0
        self.counters: Counter[str] = Counter()

    # --- stored state ------------------------------------------------------------------------

    @property
    def home(self) -> MissionItem:
        return self._home

    @property
    def mission(self) -> Mission:
        """The stored mission: home at seq 0, then the uploaded items."""
        return Mission(home=self._home, items=self._stores[MissionType.MISSION])

    def items(self, mission_type: MissionType) -> tuple[MissionItem, ...]:
        """What a download of `mission_type` returns, seq 0 first."""
        if mission_type is MissionType.MISSION:
            return (self._home, *self._stores[MissionType.MISSION])
        return self._stores[mission_type]

    def mission_id(self, mission_type: MissionType = MissionType.MISSION) -> int:
        """Checksum of the stored items of that type (0: none stored)."""
        return self._ids[mission_type]

    def receiving(self, mission_type: MissionType = MissionType.MISSION) -> bool:
        return mission_type in self._uploads

    # --- protocol ------------------------------------------------------------------------------

    def handle(self, event: Event, peer: Peer, now_s: float) -> list[Reply]:
        """Replies to one mission-protocol event (other events: no replies)."""
        if isinstance(event, MissionCount):
            return self._on_count(event, peer, now_s)
        if isinstance(event, MissionItemIn):
            return self._on_item(event, peer, now_s)
        if isinstance(event, MissionRequest):
            return self._on_request(event, peer)
        if isinstance(event, MissionRequestList):
            return self._on_request_list(event, peer)
        if isinstance(event, MissionClearAll):
            return self._on_clear(event, peer)
        if isinstance(event, MissionAckIn):
            return self._on_ack(event, peer)
        return []

    def poll(self, now_s: float) -> list[Reply]:
        """Re-request stalled items; cancel uploads that have stalled for too long."""
        replies: list[Reply] = []
        for mission_type, up in list(self._uploads.items()):
            if now_s - up.last_receive_s > self._timeout_s:
                del self._uploads[mission_type]
                self.counters["uploads_timed_out"] += 1
                replies.append(self._ack(up.peer, MissionResult.OPERATION_CANCELLED, mission_type))
            elif now_s - up.last_request_s >= self._rerequest_s:
                up.last_request_s = now_s
                self.counters["rerequests"] += 1
                replies.append(Reply(up.peer, MissionRequestOut(up.expected, mission_type)))
        return replies

    def clear(self, mission_type: MissionType) -> None:
        """Empty one store (MISSION_CLEAR_ALL without the protocol)."""
        self._store(mission_type, ())

    # --- handlers ------------------------------------------------------------------------------

    def _ack(self, peer: Peer, result: MissionResult, mission_type: int) -> Reply:
        mission_id = self._ids[MissionType(mission_type)] if mission_type in _STORED_TYPES else 0
        return Reply(peer, MissionAckOut(result, mission_type, mission_id))

    def _store(self, mission_type: MissionType, items: tuple[MissionItem, ...]) -> None:
        # whatever is stored now, a resent last item of an earlier upload no longer
        # describes it: it must not be ACCEPTED again with that upload's id
        self._completed = None
        self._stores[mission_type] = items
        self._ids[mission_type] = mission_checksum(items)
        if mission_type is MissionType.MISSION:
            self.revision += 1

    def _on_count(self, ev: MissionCount, peer: Peer, now_s: float) -> list[Reply]:
        if ev.mission_type not in _STORED_TYPES:
            self.counters["unsupported_type"] += 1
            return [self._ack(peer, MissionResult.UNSUPPORTED, ev.mission_type)]
        mission_type = MissionType(ev.mission_type)
        current = self._uploads.get(mission_type)
        if current is not None:
            if current.peer != peer:
                self.counters["uploads_denied"] += 1
                return [self._ack(peer, MissionResult.DENIED, mission_type)]
            self.counters["uploads_restarted"] += 1
            del self._uploads[mission_type]
        if ev.count > self._capacity[mission_type]:
            self.counters["uploads_no_space"] += 1
            return [self._ack(peer, MissionResult.NO_SPACE, mission_type)]
        if ev.count == 0:
            self._store(mission_type, ())
            self.counters["uploads_completed"] += 1
            return [self._ack(peer, MissionResult.ACCEPTED, mission_type)]
        up = _Upload(
            peer, mission_type, ev.count, now_s, last_receive_s=now_s, last_request_s=now_s
        )
        self._uploads[mission_type] = up
        self._completed = None
        return [Reply(peer, MissionRequestOut(0, mission_type))]

    def _on_item(self, ev: MissionItemIn, peer: Peer, now_s: float) -> list[Reply]:
        if ev.mission_type not in _STORED_TYPES:
            self.counters["unsupported_type"] += 1
            return [self._ack(peer, MissionResult.UNSUPPORTED, ev.mission_type)]
        mission_type = MissionType(ev.mission_type)
        up = self._uploads.get(mission_type)
        if up is None:
            done = self._completed
            if (
                done is not None
                and done.peer == peer
                and done.mission_type is mission_type
                and done.last_seq == ev.seq
            ):
                # The client missed our final ACK and resent its last item.
                self.counters["final_ack_resent"] += 1
                return [
                    Reply(
                        peer, MissionAckOut(MissionResult.ACCEPTED, mission_type, done.mission_id)
                    )
                ]
            if (
                done is not None
                and done.peer == peer
                and done.mission_type is mission_type
                and ev.seq < done.last_seq
            ):
                self.counters["late_duplicate_items"] += 1
                return []
            self.counters["items_outside_upload"] += 1
            return [self._ack(peer, MissionResult.ERROR, mission_type)]
        if peer != up.peer:
            self.counters["items_from_other_peer"] += 1
            return [self._ack(peer, MissionResult.DENIED, mission_type)]
        if ev.seq < up.expected:
            self.counters["duplicate_items"] += 1
            if now_s - up.last_request_s < DUPLICATE_REQUEST_GAP_S:
                return []
            up.last_request_s = now_s
            return [Reply(peer, MissionRequestOut(up.expected, mission_type))]
        if ev.seq > up.expected:
            self.counters["invalid_sequence"] += 1
            return [self._ack(peer, MissionResult.INVALID_SEQUENCE, mission_type)]
        result = ev.invalid
        item = ev.item
        if item is not None and result is MissionResult.ACCEPTED:
            item = replace(item, mission_type=int(mission_type))
            if not (mission_type is MissionType.MISSION and ev.seq == 0):
                result = check_item(item, mission_type)
        if item is None or result is not MissionResult.ACCEPTED:
            if result is MissionResult.ACCEPTED:
                result = MissionResult.INVALID
            del self._uploads[mission_type]
            self.counters["uploads_rejected"] += 1
            return [self._ack(peer, result, mission_type)]
        up.items.append(item)
        up.last_receive_s = now_s
        if up.expected < up.count:
            up.last_request_s = now_s
            return [Reply(peer, MissionRequestOut(up.expected, mission_type))]
        return self._complete(up)

    def _complete(self, up: _Upload) -> list[Reply]:
        del self._uploads[up.mission_type]
        items = tuple(up.items)
        if up.mission_type is MissionType.MISSION:
            items = items[1:]  # item 0 is home: the vehicle's own, not the uploaded one
        try:
            stored = (
                Mission(home=self._home, items=items).items
                if up.mission_type is MissionType.MISSION
                else items
            )
        except MissionError:  # pragma: no cover (items were validated one by one)
            self.counters["uploads_rejected"] += 1
            return [self._ack(up.peer, MissionResult.ERROR, up.mission_type)]
        self._store(up.mission_type, stored)
        self.counters["uploads_completed"] += 1
        mission_id = self._ids[up.mission_type]
        self._completed = _Completed(up.peer, up.mission_type, up.count - 1, mission_id)
        return [Reply(up.peer, MissionAckOut(MissionResult.ACCEPTED, up.mission_type, mission_id))]

    def _on_request_list(self, ev: MissionRequestList, peer: Peer) -> list[Reply]:
        if ev.mission_type not in _STORED_TYPES:
            self.counters["unsupported_type"] += 1
            return [self._ack(peer, MissionResult.UNSUPPORTED, ev.mission_type)]
        mission_type = MissionType(ev.mission_type)
        if mission_type in self._uploads:
            self.counters["downloads_denied"] += 1
            return [self._ack(peer, MissionResult.DENIED, mission_type)]
        self.counters["downloads_started"] += 1
        count = len(self.items(mission_type))
        return [Reply(peer, MissionCountOut(count, mission_type, self._ids[mission_type]))]

    def _on_request(self, ev: MissionRequest, peer: Peer) -> list[Reply]:
        if ev.mission_type not in _STORED_TYPES:
            self.counters["unsupported_type"] += 1
            return [self._ack(peer, MissionResult.UNSUPPORTED, ev.mission_type)]
        mission_type = MissionType(ev.mission_type)
        if mission_type in self._uploads:
            self.counters["downloads_denied"] += 1
            return [self._ack(peer, MissionResult.DENIED, mission_type)]
        stored = self.items(mission_type)
        if not 0 <= ev.seq < len(stored):
            self.counters["requests_out_of_range"] += 1
            return [self._ack(peer, MissionResult.INVALID_SEQUENCE, mission_type)]
        self.counters["items_sent"] += 1
        return [Reply(peer, MissionItemOut(stored[ev.seq], ev.int_form))]

    def _on_clear(self, ev: MissionClearAll, peer: Peer) -> list[Reply]:
        if ev.mission_type == MissionType.ALL:
            types: tuple[MissionType, ...] = _STORED_TYPES
        elif ev.mission_type in _STORED_TYPES:
            types = (MissionType(ev.mission_type),)
        else:
            self.counters["unsupported_type"] += 1
            return [self._ack(peer, MissionResult.UNSUPPORTED, ev.mission_type)]
        if any(t in self._uploads for t in types):
            self.counters["clears_refused"] += 1
            return [self._ack(peer, MissionResult.ERROR, ev.mission_type)]
        for t in types:
            self._store(t, ())
        self.counters["clears"] += 1
        return [self._ack(peer, MissionResult.ACCEPTED, ev.mission_type)]

    def _on_ack(self, ev: MissionAckIn, peer: Peer) -> list[Reply]:
        if ev.mission_type not in _STORED_TYPES:
            return []
        mission_type = MissionType(ev.mission_type)
        up = self._uploads.get(mission_type)
        if up is not None and up.peer == peer and ev.result != MissionResult.ACCEPTED:
            # The uploader gave up (MAVLink: an error ACK from the client cancels it).
            del self._uploads[mission_type]
            self.counters["uploads_cancelled_by_client"] += 1
        else:
            self.counters["acks_received"] += 1
        return []
