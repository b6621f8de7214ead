"""Mission download and upload: the MAVLink mission microservice, client side.

`MissionDownload` and `MissionUpload` are protocol state machines without I/O: they take
received messages and the time as arguments and return the messages to send, so that the
run loop can download a new mission while it keeps streaming setpoints, and the
`upload`/`download` commands can drive them to completion (`run_transfer`).

Protocol (mavlink.io "Mission Protocol"; MAVLINK.md "Missions"). Each message that needs an
answer is resent when no answer came within its timeout; the transfer gives up only when
its total `deadline_s` has passed (not after a fixed number of tries: on a lossy radio a
transfer that keeps making progress should be allowed to finish):

| step | client sends | expects | resent after |
|---|---|---|---|
| download | MISSION_REQUEST_LIST | MISSION_COUNT | `timeout_s` (1.5 s) |
| | MISSION_REQUEST_INT seq k | MISSION_ITEM_INT / MISSION_ITEM seq k | `item_timeout_s` (0.25 s) |
| | MISSION_ACK ACCEPTED | - | - |
| upload | MISSION_COUNT | MISSION_REQUEST_INT / MISSION_REQUEST seq 0 | `timeout_s` |
| | MISSION_ITEM_INT seq k (each request) | next request, or MISSION_ACK | `timeout_s` |

The timeouts in the table are mavlink.io's recommended values and the longest wait. Once
the link's round-trip time has been measured (from answers to messages sent once: Karn's
rule), a message is resent after RFC 6298's retransmission timeout, srtt + 4 rttvar, but
not sooner than `min_timeout_s` (0.1 s); after `BACKOFF_AFTER` resends of the same
message (an outage rather than random loss) the wait doubles on each resend up to the
table's value. On a loopback or a short tether that makes a lost datagram cost 0.1 s instead of
0.25-1.5 s; on a slow radio with long round trips it is the table's values. The sequence
of messages is the protocol's either way. (`min_timeout_s` >= the table's values: fixed
timeouts.)

Duplicates and reordering (a bad radio duplicates, delays and reorders datagrams):

| received | download | upload |
|---|---|---|
| item out of sequence, duplicate item | dropped (the timer re-requests) | - |
| MISSION_COUNT again, same count, opaque_id | dropped (answers a resent request) | - |
| MISSION_COUNT, other count or opaque_id | the mission changed: from item 0 again | - |
| MISSION_ACK INVALID_SEQUENCE | the count again (the mission shrank?) | ignored (1) |
| request for an item already sent | - | answered again (2) |
| MISSION_ACK ACCEPTED before the last item | - | an earlier transfer's: ignored |
| MISSION_ACK OPERATION_CANCELLED / ERROR | ends the download | start again (3) |

(1) ArduPilot re-requests after it. (2) The vehicle may have restarted the upload (a
duplicated MISSION_COUNT). (3) The vehicle dropped the upload (its own timeout).

Any other MISSION_ACK with an error ends the transfer. Errors: the vehicle refusing the
content of a mission (unsupported frame or command, bad parameters, no space) is a
`MissionError`; the deadline and refusals of the operation itself (denied) are a
`LinkError` naming the item waited for and the time spent. ArduPilot's seq 0 is home and is
counted. The MISSION_COUNT's (download) or final MISSION_ACK's (upload) `opaque_id` is kept
in `opaque_id` (0: the vehicle does not send one).
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

from companion.errors import LinkError, MissionError, SelosError
from companion.mavlink.encode import (
    heartbeat_message,
    mission_ack_message,
    mission_count_message,
    mission_item_int_message,
    mission_request_int_message,
    mission_request_list_message,
)
from companion.mavlink.enums import MissionResult, mission_result_name
from companion.mavlink.link import Link
from companion.mavlink.messages import (
    addressed_to,
    mission_ack_opaque_id,
    mission_count_opaque_id,
    mission_item_from_message,
    source_of,
)
from companion.missions.model import MAV_MISSION_TYPE_MISSION, Mission, MissionItem

#: Results that say the mission's content is wrong for the vehicle (bad input, exit 2).
_CONTENT_RESULTS: Final = frozenset(
    {
        MissionResult.UNSUPPORTED_FRAME,
        MissionResult.UNSUPPORTED,
        MissionResult.NO_SPACE,
        MissionResult.INVALID,
        MissionResult.INVALID_PARAM1,
        MissionResult.INVALID_PARAM2,
        MissionResult.INVALID_PARAM3,
        MissionResult.INVALID_PARAM4,
        MissionResult.INVALID_PARAM5_X,
        MissionResult.INVALID_PARAM6_Y,
        MissionResult.INVALID_PARAM7,
    }
)


#: Default total time a transfer may take before it gives up (s): a 25-item mission takes
#: about 7 s each way over a radio that loses 30 % of the datagrams each way.
DEFAULT_DEADLINE_S: Final = 60.0
MAX_DEADLINE_S: Final = 3600.0
#: Shortest resend timeout once the round-trip time has been measured (s).
DEFAULT_MIN_TIMEOUT_S: Final = 0.1
#: Resends of one message at the measured timeout before the wait starts doubling.
BACKOFF_AFTER: Final = 3


@dataclass(frozen=True, slots=True)
class TransferConfig:
    """Per-message timeouts (mavlink.io's defaults) and the total deadline.

    | name | unit | meaning |
    |---|---|---|
    | timeout_s | s | wait for MISSION_COUNT / the next request or ack before resending |
    | item_timeout_s | s | wait for a requested item (download) before re-requesting it |
    | deadline_s | s | total time of one transfer before it gives up |
    | min_timeout_s | s | shortest resend timeout once the round-trip time is known |
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    deadline_s: float = DEFAULT_DEADLINE_S
    min_timeout_s: float = DEFAULT_MIN_TIMEOUT_S

    def __post_init__(self) -> None:
        if not 0.0 < self.timeout_s <= 60.0:
            raise ValueError(f"timeout_s must be in (0, 60] s, got {self.timeout_s!r}")
        if not 0.0 < self.item_timeout_s <= 60.0:
            raise ValueError(f"item_timeout_s must be in (0, 60] s, got {self.item_timeout_s!r}")
        if not 0.0 < self.min_timeout_s <= 60.0:
            raise ValueError(f"min_timeout_s must be in (0, 60] s, got {self.min_timeout_s!r}")
        if not max(self.timeout_s, self.item_timeout_s) <= self.deadline_s <= MAX_DEADLINE_S:
            raise ValueError(
                f"deadline_s must be in [timeout_s, {MAX_DEADLINE_S:g}] s, got {self.deadline_s!r}"
            )


ProgressSink = Callable[[int, int], None]


class _Transfer:
    """What download and upload share: addressing, the resend timer, the deadline, the
    outcome."""

    kind = "transfer"

    def __init__(
        self,
        *,
        own: tuple[int, int],
        target: tuple[int, int],
        mission_type: int = MAV_MISSION_TYPE_MISSION,
        config: TransferConfig = TransferConfig(),
        on_progress: ProgressSink | None = None,
        srtt_s: float | None = None,
    ) -> None:
        """`srtt_s`: a round-trip time already measured on this link (an earlier
        transfer's `srtt_s`), so that even the first message is resent on it."""
        self.own = own
        self.target = target
        self.mission_type = mission_type
        self.config = config
        self.on_progress = on_progress
        self.done = False
        self.error: SelosError | None = None
        self.opaque_id = 0
        #: what happened besides the plain exchange (resends, duplicates, restarts, ...)
        self.counters: Counter[str] = Counter()
        self._last: Any = None
        self._resend_at_s = 0.0
        self._timeout_s = config.timeout_s  # the current wait (doubles on each resend)
        self._max_timeout_s = config.timeout_s  # the table's value for the message
        self._sent_s = 0.0
        self._resent = False
        self._resends_of_last = 0
        self._waiting_for = ""
        self._started_s: float | None = None
        #: smoothed round-trip time and its variation (RFC 6298); None until measured
        self.srtt_s: float | None = srtt_s
        self._rttvar_s = 0.0 if srtt_s is None else srtt_s / 2.0

    @property
    def ok(self) -> bool:
        return self.done and self.error is None

    def _begin(self, now_s: float) -> None:
        if self._started_s is None:
            self._started_s = now_s

    def _answered(self, now_s: float) -> None:
        """The message last sent got its answer: a round-trip sample unless it was resent."""
        if self._resent or self._last is None:
            return
        rtt = max(now_s - self._sent_s, 0.0)
        if self.srtt_s is None:
            self.srtt_s, self._rttvar_s = rtt, rtt / 2.0
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self.srtt_s - rtt)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt
        self.counters["rtt_samples"] += 1

    def _first_timeout(self, table_s: float) -> float:
        if self.srtt_s is None:
            return table_s
        rto = self.srtt_s + 4.0 * self._rttvar_s
        return min(max(rto, self.config.min_timeout_s), table_s)

    def _send(self, msg: Any, now_s: float, table_s: float, waiting_for: str) -> list[Any]:
        """Send `msg`, which awaits an answer within `table_s` at most (the module table)."""
        self._last = msg
        self._max_timeout_s = table_s
        self._timeout_s = self._first_timeout(table_s)
        self._resend_at_s = now_s + self._timeout_s
        self._sent_s = now_s
        self._resent = False
        self._resends_of_last = 0
        self._waiting_for = waiting_for
        return [msg]

    def _finish(self, error: SelosError | None = None) -> None:
        self.done = True
        self.error = error

    def _ours(self, msg: Any) -> bool:
        """From the target, for us (or broadcast), of our mission type."""
        if source_of(msg) != self.target or not addressed_to(msg, *self.own):
            return False
        return int(getattr(msg, "mission_type", 0)) == self.mission_type

    def _progress(self) -> str:
        return ""

    def poll(self, now_s: float) -> list[Any]:
        """Resend on the per-message timeout; give up once the deadline has passed."""
        if self.done or self._last is None or self._started_s is None:
            return []
        spent = now_s - self._started_s
        if spent >= self.config.deadline_s:
            self._finish(
                LinkError(
                    f"mission {self.kind}: gave up after {spent:.1f} s (deadline "
                    f"{self.config.deadline_s:g} s) waiting for {self._waiting_for} from "
                    f"{self.target[0]}/{self.target[1]}{self._progress()}; "
                    f"{self.counters['resends']} resends"
                )
            )
            return []
        if now_s < self._resend_at_s:
            return []
        self.counters["resends"] += 1
        self._resent = True
        self._resends_of_last += 1
        if self._resends_of_last >= BACKOFF_AFTER:
            self._timeout_s = min(2.0 * self._timeout_s, self._max_timeout_s)
        self._resend_at_s = now_s + self._timeout_s
        return [self._last]

    def _refused(self, result: int, during: str) -> SelosError:
        text = f"mission {self.kind}: the vehicle answered {mission_result_name(result)} {during}"
        if result in _CONTENT_RESULTS:
            return MissionError(text)
        return LinkError(text)


class MissionDownload(_Transfer):
    """Download the vehicle's mission. `mission` is the result (None: the vehicle has no
    items at all, count 0), `opaque_id` the MISSION_COUNT's id (0: not supported).

    `upload_in_progress`: the download ended because the vehicle answered DENIED to the
    MISSION_REQUEST_LIST, which ArduPilot does only while it receives an upload, from any
    ground station (GCS_MAVLink/MissionItemProtocol.cpp, `handle_mission_request_list`):
    asked again once that upload is over, it answers."""

    kind = "download"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.count: int | None = None
        self.mission: Mission | None = None
        self.upload_in_progress = False
        self._items: list[MissionItem] = []

    def start(self, now_s: float) -> list[Any]:
        self._begin(now_s)
        self.count = None
        self._items = []
        return self._send(
            mission_request_list_message(*self.target, self.mission_type),
            now_s,
            self.config.timeout_s,
            "MISSION_COUNT",
        )

    def _progress(self) -> str:
        if self.count is None:
            return ""
        return f" ({len(self._items)} of {self.count} items received)"

    def _request(self, seq: int, now_s: float) -> list[Any]:
        assert self.count is not None
        return self._send(
            mission_request_int_message(*self.target, seq, self.mission_type),
            now_s,
            self.config.item_timeout_s,
            f"MISSION_ITEM_INT {seq} of {self.count}",
        )

    def _ack(self, result: MissionResult) -> Any:
        return mission_ack_message(*self.target, result, self.mission_type)

    def _on_count(self, msg: Any, now_s: float) -> list[Any]:
        count, opaque_id = int(msg.count), mission_count_opaque_id(msg)
        if self.count is None:
            self._answered(now_s)
        else:
            if (count, opaque_id) == (self.count, self.opaque_id):
                self.counters["duplicate_counts"] += 1
                return []  # an answer to a resent request list
            # The mission changed on the vehicle since the first answer: start again.
            self.counters["restarts"] += 1
            self._items = []
        self.count, self.opaque_id = count, opaque_id
        if count == 0:
            self._finish()
            return [self._ack(MissionResult.ACCEPTED)]
        return self._request(0, now_s)

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or not self._ours(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            return self._on_count(msg, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self.count is None or int(msg.seq) != len(self._items):
                self.counters["items_out_of_sequence"] += 1
                return []  # a duplicate or stale item: dropped, the timer re-requests
            self._answered(now_s)
            try:
                self._items.append(mission_item_from_message(msg))
            except MissionError as exc:
                self._finish(MissionError(f"mission download: {exc}"))
                return [self._ack(MissionResult.OPERATION_CANCELLED)]
            if self.on_progress is not None:
                self.on_progress(len(self._items), self.count)
            if len(self._items) < self.count:
                return self._request(len(self._items), now_s)
            try:
                self.mission = Mission.from_items(self._items)
            except MissionError as exc:
                self._finish(MissionError(f"mission download: {exc}"))
                return [self._ack(MissionResult.OPERATION_CANCELLED)]
            self._finish()
            return [self._ack(MissionResult.ACCEPTED)]
        if kind == "MISSION_ACK" and int(msg.type) != MissionResult.ACCEPTED:
            if int(msg.type) == MissionResult.INVALID_SEQUENCE and self.count is not None:
                # A request beyond the vehicle's mission: it shrank (or the answer is a
                # stale one). Ask for the count again.
                self.counters["restarts"] += 1
                return self.start(now_s)
            during = (
                "to MISSION_REQUEST_LIST"
                if self.count is None
                else f"while sending item {len(self._items)} of {self.count}"
            )
            self.upload_in_progress = (
                self.count is None and int(msg.type) == MissionResult.DENIED
            )
            self._finish(self._refused(int(msg.type), during))
        return []


#: MISSION_ACK results by which the vehicle says it dropped the upload (its own timeout,
#: or an item that arrived after it had): the client starts it again.
_UPLOAD_DROPPED: Final = frozenset({MissionResult.OPERATION_CANCELLED, MissionResult.ERROR})


class MissionUpload(_Transfer):
    """Upload `mission` (home at seq 0 and the items: `Mission.all_items()`)."""

    kind = "upload"

    def __init__(self, mission: Mission, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.items = mission.all_items()
        self.sent_up_to = -1  # highest seq sent

    def start(self, now_s: float) -> list[Any]:
        self._begin(now_s)
        self.sent_up_to = -1
        return self._send(
            mission_count_message(*self.target, len(self.items), self.mission_type),
            now_s,
            self.config.timeout_s,
            f"MISSION_REQUEST_INT 0 of {len(self.items)}",
        )

    def _progress(self) -> str:
        return f" ({self.sent_up_to + 1} of {len(self.items)} items sent)"

    def _waiting(self) -> str:
        n = len(self.items)
        if self.sent_up_to + 1 < n:
            return f"MISSION_REQUEST_INT {self.sent_up_to + 1} of {n}"
        return f"MISSION_ACK after item {n - 1} of {n}"

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or not self._ours(msg):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(msg.seq)
            if not 0 <= seq < len(self.items):
                self._finish(
                    LinkError(
                        f"mission upload: the vehicle requested item {seq} of a "
                        f"{len(self.items)}-item mission"
                    )
                )
                return []
            if seq == self.sent_up_to + 1:
                self._answered(now_s)  # the request that follows what we sent last
            if seq > self.sent_up_to:
                self.sent_up_to = seq
                if self.on_progress is not None:
                    self.on_progress(seq + 1, len(self.items))
            else:
                self.counters["repeated_requests"] += 1
            if seq < self.sent_up_to:
                # A late or duplicated request for an item a later one has followed: answered,
                # but what a timeout resends stays the latest item. A vehicle that took the
                # last item and whose final ACK was lost re-acknowledges only that item; a
                # resent earlier one is a late duplicate it ignores, until the deadline.
                return [mission_item_int_message(*self.target, self.items[seq])]
            return self._send(
                mission_item_int_message(*self.target, self.items[seq]),
                now_s,
                self.config.timeout_s,
                self._waiting(),
            )
        if kind == "MISSION_ACK":
            result = int(msg.type)
            if result == MissionResult.ACCEPTED:
                if self.sent_up_to < len(self.items) - 1:
                    self.counters["stale_acks"] += 1  # an earlier transfer's
                    return []
                self._answered(now_s)
                self.opaque_id = mission_ack_opaque_id(msg)
                self._finish()
            elif result == MissionResult.INVALID_SEQUENCE:
                self.counters["invalid_sequence"] += 1
            elif result in _UPLOAD_DROPPED and self.sent_up_to >= 0:
                self.counters["restarts"] += 1
                return self.start(now_s)
            else:
                during = (
                    "to MISSION_COUNT"
                    if self.sent_up_to < 0
                    else f"after item {self.sent_up_to} of {len(self.items)}"
                )
                self._finish(self._refused(result, during))
        return []


Transfer = MissionDownload | MissionUpload


def run_transfer(
    link: Link,
    transfer: Transfer,
    *,
    heartbeat: Callable[[], Any] = lambda: heartbeat_message(active=False),
    clock: Callable[[], float] = time.monotonic,
) -> None:
    """Drive `transfer` over `link` to its end, heart-beating at 1 Hz; raise its error."""
    now = clock()
    for msg in transfer.start(now):
        link.send(msg)
    next_beat = now + 1.0
    while not transfer.done:
        for msg, _ in link.poll(0.02):
            for reply in transfer.handle(msg, clock()):
                link.send(reply)
            if transfer.done:
                break
        now = clock()
        for msg in transfer.poll(now):
            link.send(msg)
        if now >= next_beat:
            link.send(heartbeat())
            next_beat = now + 1.0
    if transfer.error is not None:
        raise transfer.error
