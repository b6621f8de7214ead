"""The link's delay, measured with TIMESYNC, and how far forward a sample is moved for it.

Once the autopilot is found the companion sends TIMESYNC (`tc1` = 0, `ts1` = its own clock
in ns) every `PERIOD_S` of wall time; the autopilot answers with `tc1` = its time since boot
in ns and the same `ts1` (ArduPilot's `handle_timesync`, the bridge's `ardusub`). Answers
whose `ts1` the companion did not send (another component's, a duplicate) are ignored.
`companion.core.latency.ClockSync` turns the round trips into the autopilot's clock and the
uplink's delay, and `lead_s` says, for a sample stamped `time_boot_ms`, how long before its
setpoint takes effect it was measured (docs/MODEL.md §12). Until an answer arrives, with
`link.max_lead_s` = 0, or with an autopilot that does not answer, the lead is 0: samples go
to the guidance as measured.

Times arrive as arguments (`now`: the loop's wall clock, s).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable
from typing import Any, Final

from companion.core.latency import ClockSync
from companion.mavlink.encode import timesync_request

#: Wall time between two TIMESYNC requests (s).
PERIOD_S: Final = 1.0
#: Requests remembered while their answers are awaited (older ones count as lost).
MAX_PENDING: Final = 8
_NS_PER_S: Final = 1e9


class LinkDelay:
    """TIMESYNC requests and answers, and the lead they give a sample (module docstring)."""

    def __init__(self, max_lead_s: float, *, send: Callable[[Any], None]) -> None:
        self.max_lead_s = max_lead_s
        self.send = send
        self.sync = ClockSync()
        self._pending: OrderedDict[int, float] = OrderedDict()  # ts1 (ns) -> sent (wall s)
        self._next_s = -float("inf")

    @property
    def enabled(self) -> bool:
        return self.max_lead_s > 0.0

    def tick(self, now: float) -> None:
        """A TIMESYNC request when one is due."""
        if not self.enabled or now < self._next_s:
            return
        ts1 = int(now * _NS_PER_S)
        while ts1 in self._pending:  # two requests within a nanosecond: keep both distinct
            ts1 += 1
        self._pending[ts1] = now
        while len(self._pending) > MAX_PENDING:
            self._pending.popitem(last=False)
        self.send(timesync_request(ts1))
        self._next_s = now + PERIOD_S

    def on_timesync(self, tc1_ns: int, ts1_ns: int, now: float) -> bool:
        """An autopilot's TIMESYNC; True if it answered one of ours (and was learnt)."""
        if tc1_ns == 0:
            return False  # a request, not an answer
        sent = self._pending.pop(ts1_ns, None)
        if sent is None:
            return False
        return self.sync.add(sent, now, tc1_ns / _NS_PER_S)

    def forget(self) -> None:
        """The autopilot restarted or was lost: its clock is to be learnt again."""
        self.sync = ClockSync()
        self._pending.clear()
        self._next_s = -float("inf")

    def lead_s(self, time_boot_ms: int, now: float) -> float:
        """How far forward (autopilot s) to move a sample stamped `time_boot_ms`."""
        if not self.enabled:
            return 0.0
        return self.sync.lead_s(time_boot_ms / 1000.0, now, self.max_lead_s)
