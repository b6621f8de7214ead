"""Navigation samples from the autopilot's telemetry, and whether telemetry still flows.

A sample (`companion.core.guidance.NavSample`) is a LOCAL_POSITION_NED with the latest
ATTITUDE's yaw (within `stale_after_s` of it in `time_boot_ms`) and, when fresh and taken
at the same ground speed, VFR_HUD's airspeed as the speed through the water, unless the
autopilot said it is not one (`airspeed_paired`, `companion.run.autosetup`). Duplicated or
reordered positions (a `time_boot_ms` not after the last one) are dropped.

| check | detected by | said |
|---|---|---|
| telemetry stale | no sample for `stale_after_s` (`TelemetryWatchdog`) | once; then "back" |
| a short gap | a vehicle-time gap too short in wall time to be stale | info, rate-limited |
| a slow stream | under half `telemetry_rate_hz` over `RATE_CHECK_S` | warning; asked again |

A vehicle disarmed for `DRIFT_SETTLE_S` of vehicle time has no thrust and has lost the way
it had: it drifts with the water, so its speed through the water is 0 and its ground
velocity is the current (docs/MODEL.md §13.8). Its samples carry a water speed of 0 (`on_armed`),
whatever VFR_HUD says, and the current estimator's water track then knows the current
exactly before the vehicle moves off: the follower starts its crab from it.

Times arrive as arguments (`now`: wall, `t_s`: the companion's vehicle clock).
"""

from __future__ import annotations

import math
from typing import Final

from companion.core.guidance import NavSample
from companion.mavlink.link import TelemetryWatchdog
from companion.mavlink.messages import Attitude, LocalPosition
from companion.run.engage import Level
from companion.run.operator import Say
from companion.settings import LinkConfig

#: Wall time between two checks that telemetry arrives at the rate asked for (s).
RATE_CHECK_S: Final = 2.0
#: VFR_HUD's groundspeed must be within this of the sample's ground speed for its airspeed
#: to be paired with the sample (m/s; sensor noise is ~0.03, a tick's acceleration ~0.05).
WATER_MATCH_M_S: Final = 0.1
#: Disarmed this long (s of vehicle time), the vehicle drifts with the water (docstring).
DRIFT_SETTLE_S: Final = 5.0
#: ... and its drift shows the current once sampled this long after that (s): `--engage`
#: waits for it before it arms a disarmed vehicle (`drift_known`).
DRIFT_OBSERVE_S: Final = 2.0


class Navigation:
    """Sample assembly, staleness and the rate check (module docstring)."""

    def __init__(self, config: LinkConfig, *, say: Say) -> None:
        self.config = config
        self.say = say
        self.watchdog = TelemetryWatchdog(config.stale_after_s)
        self.stale = False
        self.attitude: Attitude | None = None
        #: False once the autopilot said VFR_HUD's airspeed is not a speed through the water
        self.airspeed_paired = True
        #: latest VFR_HUD airspeed and groundspeed (m/s), and the companion's vehicle time it
        #: arrived at
        self._water_speed: tuple[float, float, float] | None = None  # air, ground, t_s
        self._last_position_ms: int | None = None
        self._next_rate_check_s = math.inf
        self._samples_since_check = 0
        self._t_at_check_s: float | None = None
        #: the autopilot's arming state (HEARTBEAT; None: not heard) and the vehicle time of
        #: the first sample after it was seen disarmed (None: armed, or no sample since)
        self.armed: bool | None = None
        self._disarmed_since_s: float | None = None

    def on_armed(self, armed: bool) -> None:
        """The autopilot's arming state (HEARTBEAT, which carries no time: the disarmed
        span starts at the next sample's)."""
        self.armed = armed
        if armed:
            self._disarmed_since_s = None

    def drifting(self, t_s: float) -> bool:
        """Whether the vehicle has been disarmed long enough to drift with the water."""
        since = self._disarmed_since_s
        return since is not None and t_s - since >= DRIFT_SETTLE_S

    def drift_known(self, t_s: float) -> bool:
        """Whether a disarmed vehicle's drift has been sampled long enough to show the
        current (True for an armed one: there is nothing to wait for)."""
        if self.armed is not False:
            return True
        since = self._disarmed_since_s
        return since is not None and t_s - since >= DRIFT_SETTLE_S + DRIFT_OBSERVE_S

    def on_attitude(self, att: Attitude) -> None:
        self.attitude = att

    def on_vfr_hud(self, airspeed_m_s: float, groundspeed_m_s: float, t_s: float) -> None:
        self._water_speed = (airspeed_m_s, groundspeed_m_s, t_s)

    def reset(self) -> None:
        """The autopilot restarted: its telemetry so far belongs to the old boot."""
        self._last_position_ms = None
        self.attitude = None
        self._water_speed = None
        self._disarmed_since_s = None
        self.watchdog.reset()

    def is_new(self, pos: LocalPosition) -> bool:
        """False for a duplicate or reordered LOCAL_POSITION_NED; else it is the latest."""
        if self._last_position_ms is not None and pos.time_boot_ms <= self._last_position_ms:
            return False
        self._last_position_ms = pos.time_boot_ms
        return True

    def sample(
        self, pos: LocalPosition, t_s: float, now: float, *, clock_t_s: float
    ) -> NavSample | None:
        """The sample of a new position at vehicle time `t_s` (the clock at `clock_t_s`,
        wall `now`), or None without an attitude of about the same time."""
        self._samples_since_check += 1
        gap = self.watchdog.sample(t_s, now)
        if self.stale:
            self.stale = False
            self.say(Level.NOTICE, "telemetry back" + (f" after {gap:.1f} s" if gap else ""))
        elif gap is not None:  # a lapse too short in wall time to be called stale
            self.say(Level.INFO, f"telemetry gap of {gap:.1f} s", send=False, key="gap")
        if self.armed is False and self._disarmed_since_s is None:
            self._disarmed_since_s = t_s
        att = self.attitude
        max_age_ms = 1000.0 * self.config.stale_after_s
        if att is None or abs(pos.time_boot_ms - att.time_boot_ms) > max_age_ms:
            return None
        return NavSample(
            t_s=t_s,
            north_m=pos.north_m,
            east_m=pos.east_m,
            yaw_rad=att.yaw_rad,
            vel_north_m_s=pos.vel_north_m_s,
            vel_east_m_s=pos.vel_east_m_s,
            water_speed_m_s=0.0
            if self.drifting(t_s)
            else self._paired_water_speed(pos.vel_north_m_s, pos.vel_east_m_s, clock_t_s),
        )

    def _paired_water_speed(
        self, vel_north_m_s: float, vel_east_m_s: float, clock_t_s: float
    ) -> float | None:
        """The latest VFR_HUD airspeed (the speed through the water) for this sample, or None.

        VFR_HUD has no timestamp: its airspeed is used while fresh, and only when its
        groundspeed is this sample's (else it is from another instant: a speed change)."""
        water = self._water_speed
        if (
            self.airspeed_paired
            and water is not None
            and clock_t_s - water[2] <= self.config.stale_after_s
            and abs(water[1] - math.hypot(vel_north_m_s, vel_east_m_s)) <= WATER_MATCH_M_S
        ):
            return water[0]
        return None

    def watch(self, now: float, *, steering: bool) -> None:
        """Say once when telemetry goes stale (a warning while `steering`)."""
        if (
            not self.stale
            and self.watchdog.last_wall_s() is not None
            and not self.watchdog.fresh(now)
        ):
            self.stale = True
            self.say(
                Level.WARNING if steering else Level.INFO,
                "telemetry stale: no setpoints until it returns"
                + (" (the autopilot's timeout stops the vehicle)" if steering else ""),
            )

    def reset_rate_check(self, now: float) -> None:
        """Start counting afresh (the streams were just asked for)."""
        self._next_rate_check_s = now + RATE_CHECK_S
        self._samples_since_check = 0
        self._t_at_check_s = None

    def rate_too_low(self, now: float, t_s: float) -> bool:
        """Every `RATE_CHECK_S`: True (and said) if samples came at under half the rate
        asked for since the last check (an autopilot that restarted without us noticing, a
        lost request), up to vehicle time `t_s`."""
        if now < self._next_rate_check_s:
            return False
        self._next_rate_check_s = now + RATE_CHECK_S
        wanted = self.config.telemetry_rate_hz
        t0 = self._t_at_check_s
        count = self._samples_since_check
        self._samples_since_check = 0
        self._t_at_check_s = t_s
        if t0 is None or t_s - t0 <= 0.0 or self.stale:
            return False
        observed = count / (t_s - t0)
        if observed < 0.5 * wanted:
            self.say(
                Level.WARNING,
                f"LOCAL_POSITION_NED at {observed:.1f} Hz, asked for {wanted:g} Hz: asking again",
                key="rate",
            )
            return True
        return False
