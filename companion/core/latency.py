"""Link-delay compensation: how old a sample is when its setpoint takes effect, and the
sample moved forward by that much (docs/MODEL.md §12). Pure.

Over a slow radio the companion steers from where the vehicle *was*: a position sample
spends the downlink's delay reaching the companion, and the setpoint computed from it
spends the uplink's delay reaching the autopilot. Over 50 ms each way that costs the paper
mission about a tenth of its distance-to-path RMS (docs/MAVLINK.md "A bad radio").

`ClockSync` learns the autopilot's clock from MAVLink TIMESYNC round trips (the companion
sends `ts1` = its own clock, the autopilot answers with `tc1` = its time since boot, the
base of `time_boot_ms`). Of the last `window` round trips it anchors on the fastest (the
one least delayed by queues): a round trip `rtt` sent at `t0` and answered with the remote
time `tc` says the remote clock read `tc` at `t0 + rtt / 2`, and the uplink takes
`rtt / 2`. The remote clock's rate against the local one (1 on a vehicle; the simulator's
`--speedup` on the bridge) comes from the oldest and newest round trips once they are
`RATE_SPAN_S` apart. The delay of a sample stamped `time_boot_ms`, in the remote clock's
seconds (the unit of the sample's velocities), is then

    lead = (remote clock now - time_boot_ms) + rate * rtt / 2,

and `predict` moves the sample forward by it: position by the ground velocity, heading by
the yaw rate (the vehicle does not change speed or turn rate appreciably in 0.1 s; beyond
`max_lead_s` nothing is extrapolated). The sample's time stays the measurement's, so the
filters that integrate over time see the vehicle clock unchanged.

| name | unit | clock |
|---|---|---|
| local_s | s | the companion's monotonic clock |
| remote_s | s | the autopilot's time since boot (TIMESYNC tc1, time_boot_ms) |
| rtt_s, uplink_s, lead_s | s | durations |
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from companion.core.angles import ssa
from companion.core.guidance import NavSample

#: Round trips kept for the estimate (at 1 Hz: the last 8 s).
DEFAULT_WINDOW = 8
#: Shortest span of round trips (local s) the clock rate is measured over; until then 1.
RATE_SPAN_S = 2.0
#: A remote time this much (s) earlier than the last one is a reboot, not a late answer.
REBOOT_STEP_S = 2.0


@dataclass(frozen=True, slots=True)
class RoundTrip:
    """One TIMESYNC exchange: sent and answered on the local clock, the remote time in it."""

    sent_local_s: float
    received_local_s: float
    remote_s: float

    @property
    def rtt_s(self) -> float:
        return self.received_local_s - self.sent_local_s

    @property
    def mid_local_s(self) -> float:
        """When the remote clock read `remote_s`, on the local clock (equal delays)."""
        return self.sent_local_s + 0.5 * self.rtt_s


class ClockSync:
    """The autopilot's clock and the uplink delay from TIMESYNC round trips (module
    docstring). Empty until the first round trip; the autopilot's clock going back (a
    reboot) forgets the round trips from before it."""

    def __init__(self, window: int = DEFAULT_WINDOW) -> None:
        if window < 2:
            raise ValueError(f"window must be >= 2, got {window!r}")
        self._trips: deque[RoundTrip] = deque(maxlen=window)
        self._best: RoundTrip | None = None
        self._rate = 1.0

    def add(self, sent_local_s: float, received_local_s: float, remote_s: float) -> bool:
        """Take one round trip; False (and nothing learnt) if its times are impossible."""
        trip = RoundTrip(sent_local_s, received_local_s, remote_s)
        values = (sent_local_s, received_local_s, remote_s)
        if not all(math.isfinite(v) for v in values) or trip.rtt_s < 0.0 or remote_s < 0.0:
            return False
        if self._trips and remote_s < self._trips[-1].remote_s - REBOOT_STEP_S:
            self._trips.clear()
        self._trips.append(trip)
        self._best = min(self._trips, key=lambda t: t.rtt_s)
        first, last = min(self._trips, key=lambda t: t.mid_local_s), self._trips[-1]
        span_s = last.mid_local_s - first.mid_local_s
        rate = (last.remote_s - first.remote_s) / span_s if span_s >= RATE_SPAN_S else 1.0
        self._rate = rate if math.isfinite(rate) and rate > 0.0 else 1.0
        return True

    @property
    def rate(self) -> float:
        """Remote seconds per local second (1 until measured)."""
        return self._rate

    @property
    def rtt_s(self) -> float | None:
        """The fastest recent round trip (local s), or None before the first."""
        return None if self._best is None else self._best.rtt_s

    def remote_s(self, local_s: float) -> float | None:
        """The autopilot's clock at local time `local_s`, or None before the first trip."""
        best = self._best
        if best is None:
            return None
        return best.remote_s + self._rate * (local_s - best.mid_local_s)

    def lead_s(self, sample_remote_s: float, local_s: float, max_lead_s: float) -> float:
        """How long (remote s) before its setpoint takes effect a sample stamped
        `sample_remote_s` was measured (the module docstring's `lead`); 0 before the first
        round trip; within [0, max_lead_s]."""
        best = self._best
        if best is None:
            return 0.0
        now = best.remote_s + self._rate * (local_s - best.mid_local_s)
        lead = now - sample_remote_s + self._rate * 0.5 * best.rtt_s
        return min(max(lead, 0.0), max_lead_s)


def predict(sample: NavSample, yaw_rate_rad_s: float, lead_s: float) -> NavSample:
    """`sample` moved `lead_s` forward: position by its ground velocity, heading by the yaw
    rate; velocities, water speed and the sample's time unchanged."""
    if lead_s == 0.0:
        return sample
    return NavSample(
        t_s=sample.t_s,
        north_m=sample.north_m + sample.vel_north_m_s * lead_s,
        east_m=sample.east_m + sample.vel_east_m_s * lead_s,
        yaw_rad=ssa(sample.yaw_rad + yaw_rate_rad_s * lead_s),
        vel_north_m_s=sample.vel_north_m_s,
        vel_east_m_s=sample.vel_east_m_s,
        water_speed_m_s=sample.water_speed_m_s,
    )
