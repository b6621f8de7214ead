"""The link's delay, measured with TIMESYNC on the autopilot's clock alone, and how far
forward a sample is moved for it (docs/MODEL.md §12).

Right behind the setpoint of a sample stamped `time_boot_ms` = T (or behind the sample,
while there is no setpoint), once every `PERIOD_S` of the autopilot's clock, the companion
sends TIMESYNC with `tc1` = 0 and `ts1` = T in ns (plus a serial number, so that every
request is its own); the autopilot answers with `tc1` = its time since boot in ns, the clock
`time_boot_ms` counts, and the same `ts1` (ArduPilot's `handle_timesync`, the bridge's
`ardusub`). The request arrives right behind the setpoint, so `tc1 - T` is how long before
that setpoint took effect its sample was measured: the downlink, the companion's own time
and the uplink, on the vehicle's clock, with no assumption about the two directions and no
wall clock. The lead of the next samples is the least of the last `WINDOW` such trips (the
one least delayed by queues), within [0, `max_lead_s`]: 0 until an answer arrives, with
`link.max_lead_s` = 0, or with an autopilot that does not answer. Answers whose `ts1` the
companion did not send (another component's, a duplicate) are ignored.

Pure: times arrive as arguments, messages leave through `send`.
"""

from __future__ import annotations

from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any, Final

from companion.mavlink.encode import timesync_request

#: Autopilot time between two TIMESYNC requests (s; counted in its milliseconds).
PERIOD_S: Final = 1.0
_PERIOD_MS: Final = round(1000 * PERIOD_S)
#: Trips the lead is the least of (at 1 Hz: the last 8 s).
WINDOW: Final = 8
#: Requests remembered while their answers are awaited (older ones count as lost).
MAX_PENDING: Final = 8
#: ts1 = T in ns + a serial number below this (requests within one ms stay distinct).
_SERIALS: Final = 1_000_000
_NS_PER_MS: Final = 1_000_000
_NS_PER_S: Final = 1e9


class LinkDelay:
    """TIMESYNC requests and answers, and the lead they give a sample (module docstring)."""

    def __init__(self, max_lead_s: float, *, send: Callable[[Any], None]) -> None:
        self.max_lead_s = max_lead_s
        self.send = send
        self._pending: OrderedDict[int, int] = OrderedDict()  # ts1 (ns) -> T (time_boot_ms)
        self._trips: deque[float] = deque(maxlen=WINDOW)  # tc1 - T (autopilot s)
        self._next_ms: int | None = None
        self._serial = 0

    @property
    def enabled(self) -> bool:
        return self.max_lead_s > 0.0

    @property
    def measured_s(self) -> float | None:
        """The least trip of the window (autopilot s, unclipped), None before an answer."""
        return min(self._trips) if self._trips else None

    def after_sample(self, time_boot_ms: int) -> None:
        """The sample stamped `time_boot_ms` was answered (its setpoint, if any, is sent):
        a TIMESYNC request right behind it when one is due."""
        due = self._next_ms is None or time_boot_ms >= self._next_ms
        if not self.enabled or not due:
            return
        self._serial = (self._serial + 1) % _SERIALS
        ts1 = time_boot_ms * _NS_PER_MS + self._serial
        self._pending[ts1] = time_boot_ms
        while len(self._pending) > MAX_PENDING:
            self._pending.popitem(last=False)
        self.send(timesync_request(ts1))
        self._next_ms = time_boot_ms + _PERIOD_MS

    def on_timesync(self, tc1_ns: int, ts1_ns: int) -> bool:
        """An autopilot's TIMESYNC; True if it answered one of ours (and was learnt)."""
        if tc1_ns == 0:
            return False  # a request, not an answer
        sample_ms = self._pending.pop(ts1_ns, None)
        if sample_ms is None:
            return False
        trip_ns = tc1_ns - sample_ms * _NS_PER_MS  # in integers: exact
        if trip_ns < 0:
            return False  # answered from another boot's clock
        self._trips.append(trip_ns / _NS_PER_S)
        return True

    def forget(self) -> None:
        """The autopilot restarted or was lost: its clock is to be learnt again."""
        self._pending.clear()
        self._trips.clear()
        self._next_ms = None

    def lead_s(self) -> float:
        """How far forward (autopilot s) to move the next sample."""
        measured = self.measured_s
        if not self.enabled or measured is None:
            return 0.0
        return min(measured, self.max_lead_s)
