"""Mission download and upload: the MAVLink mission microservice, client side.

`MissionDownload` and `MissionUpload` are protocol state machines without I/O: they take
received messages and the time as arguments and return the messages to send, so that the
run loop can download a new mission while it keeps streaming setpoints, and the
`upload`/`download` commands can drive them to completion (`run_transfer`).

Protocol (mavlink.io "Mission Protocol"; MAVLINK.md "Missions"):

| step | client sends | expects | timeout, then |
|---|---|---|---|
| download | MISSION_REQUEST_LIST | MISSION_COUNT | 1.5 s, resend (5 retries) |
| | MISSION_REQUEST_INT seq k | MISSION_ITEM_INT / MISSION_ITEM seq k | 0.25 s, resend |
| | MISSION_ACK ACCEPTED | - | - |
| upload | MISSION_COUNT | MISSION_REQUEST_INT / MISSION_REQUEST seq 0 | 1.5 s, resend count |
| | MISSION_ITEM_INT seq k (each request) | next request, or MISSION_ACK | 1.5 s, resend item |

Out-of-sequence items are dropped (the timeout re-requests), duplicate requests are answered.
A MISSION_ACK with an error ends the transfer, except INVALID_SEQUENCE during an upload
(ArduPilot re-requests after it). Errors: the vehicle refusing the content of a mission
(unsupported frame or command, bad parameters, no space) is a `MissionError`; timeouts and
refusals of the operation itself (denied, cancelled) are a `LinkError`. ArduPilot's seq 0
is home and is counted.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final

from companion.errors import LinkError, MissionError, SelosError
from companion.link import (
    Link,
    MissionResult,
    addressed_to,
    heartbeat_message,
    mission_ack_message,
    mission_ack_opaque_id,
    mission_count_message,
    mission_count_opaque_id,
    mission_item_from_message,
    mission_item_int_message,
    mission_request_int_message,
    mission_request_list_message,
    mission_result_name,
    source_of,
)
from companion.mission import MAV_MISSION_TYPE_MISSION, Mission, MissionItem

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


@dataclass(frozen=True, slots=True)
class TransferConfig:
    """Timeouts and retries, mavlink.io defaults.

    | name | unit | meaning |
    |---|---|---|
    | timeout_s | s | wait for MISSION_COUNT / the next request or ack before resending |
    | item_timeout_s | s | wait for a requested item (download) before re-requesting it |
    | retries | 1 | resends of one message before the transfer fails |
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5

    def __post_init__(self) -> None:
        if not 0.0 < self.timeout_s <= 60.0:
            raise ValueError(f"timeout_s must be in (0, 60] s, got {self.timeout_s!r}")
        if not 0.0 < self.item_timeout_s <= 60.0:
            raise ValueError(f"item_timeout_s must be in (0, 60] s, got {self.item_timeout_s!r}")
        if not 0 <= self.retries <= 100:
            raise ValueError(f"retries must be in 0..100, got {self.retries!r}")


ProgressSink = Callable[[int, int], None]


class _Transfer:
    """What download and upload share: addressing, the resend timer, the outcome."""

    kind = "transfer"

    def __init__(
        self,
        *,
        own: tuple[int, int],
        target: tuple[int, int],
        mission_type: int = MAV_MISSION_TYPE_MISSION,
        config: TransferConfig = TransferConfig(),
        on_progress: ProgressSink | None = None,
    ) -> None:
        self.own = own
        self.target = target
        self.mission_type = mission_type
        self.config = config
        self.on_progress = on_progress
        self.done = False
        self.error: SelosError | None = None
        self.opaque_id = 0
        self._last: Any = None
        self._deadline_s = 0.0
        self._timeout_s = config.timeout_s
        self._tries = 0
        self._waiting_for = ""

    @property
    def ok(self) -> bool:
        return self.done and self.error is None

    def _send(self, msg: Any, now_s: float, timeout_s: float, waiting_for: str) -> list[Any]:
        self._last = msg
        self._timeout_s = timeout_s
        self._deadline_s = now_s + timeout_s
        self._tries = 0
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

    def poll(self, now_s: float) -> list[Any]:
        """Resend on timeout; fail after `retries` resends."""
        if self.done or self._last is None or now_s < self._deadline_s:
            return []
        if self._tries >= self.config.retries:
            self._finish(
                LinkError(
                    f"mission {self.kind}: no {self._waiting_for} from "
                    f"{self.target[0]}/{self.target[1]} after {self._tries + 1} tries "
                    f"{self._timeout_s:g} s apart"
                )
            )
            return []
        self._tries += 1
        self._deadline_s = now_s + self._timeout_s
        return [self._last]

    def _refused(self, result: int, during: str) -> SelosError:
        text = f"mission {self.kind}: the vehicle answered {mission_result_name(result)} {during}"
        if result in _CONTENT_RESULTS:
            return MissionError(text)
        return LinkError(text)


class MissionDownload(_Transfer):
    """Download the vehicle's mission. `mission` is the result (None: the vehicle has no
    items at all, count 0), `opaque_id` the MISSION_COUNT's id (0: not supported)."""

    kind = "download"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.count: int | None = None
        self.mission: Mission | None = None
        self._items: list[MissionItem] = []

    def start(self, now_s: float) -> list[Any]:
        return self._send(
            mission_request_list_message(*self.target, self.mission_type),
            now_s,
            self.config.timeout_s,
            "MISSION_COUNT",
        )

    def _request(self, seq: int, now_s: float) -> list[Any]:
        return self._send(
            mission_request_int_message(*self.target, seq, self.mission_type),
            now_s,
            self.config.item_timeout_s,
            f"MISSION_ITEM_INT {seq}",
        )

    def _ack(self, result: MissionResult) -> Any:
        return mission_ack_message(*self.target, result, self.mission_type)

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or not self._ours(msg):
            return []
        kind = msg.get_type()
        if kind == "MISSION_COUNT":
            if self.count is not None:
                return []  # an answer to a resent request list
            self.count = int(msg.count)
            self.opaque_id = mission_count_opaque_id(msg)
            if self.count == 0:
                self._finish()
                return [self._ack(MissionResult.ACCEPTED)]
            return self._request(0, now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if self.count is None or int(msg.seq) != len(self._items):
                return []  # out of sequence: dropped, the timeout re-requests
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
            during = (
                "to MISSION_REQUEST_LIST"
                if self.count is None
                else (f"while sending item {len(self._items)} of {self.count}")
            )
            self._finish(self._refused(int(msg.type), during))
        return []


class MissionUpload(_Transfer):
    """Upload `mission` (home at seq 0 and the items: `Mission.all_items()`)."""

    kind = "upload"

    def __init__(self, mission: Mission, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.items = mission.all_items()
        self.sent_up_to = -1  # highest seq sent

    def start(self, now_s: float) -> list[Any]:
        return self._send(
            mission_count_message(*self.target, len(self.items), self.mission_type),
            now_s,
            self.config.timeout_s,
            "MISSION_REQUEST_INT 0",
        )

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
            if seq > self.sent_up_to:
                self.sent_up_to = seq
                if self.on_progress is not None:
                    self.on_progress(seq + 1, len(self.items))
            waiting = (
                f"MISSION_REQUEST_INT {seq + 1}" if seq + 1 < len(self.items) else "MISSION_ACK"
            )
            return self._send(
                mission_item_int_message(*self.target, self.items[seq]),
                now_s,
                self.config.timeout_s,
                waiting,
            )
        if kind == "MISSION_ACK":
            result = int(msg.type)
            if result == MissionResult.ACCEPTED:
                if self.sent_up_to < len(self.items) - 1:
                    self._finish(
                        LinkError(
                            f"mission upload: the vehicle accepted after item {self.sent_up_to} "
                            f"of {len(self.items)}"
                        )
                    )
                    return []
                self.opaque_id = mission_ack_opaque_id(msg)
                self._finish()
            elif result != MissionResult.INVALID_SEQUENCE:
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
