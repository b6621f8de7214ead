"""Telemetry: what the vehicle reports, and when, per link. Pure.

Rates are in the vehicle's (simulated) time, like every other vehicle behaviour: a
companion that takes its clock from `time_boot_ms` sees the same rates at any `--speedup`.

Default rates are ArduSub's for a link that requested nothing (the `SRn_*` defaults of
`GCS_MAVLink_Parameters.cpp` for ArduSub; only the messages the bridge implements):

| stream (REQUEST_DATA_STREAM id) | default | messages |
|---|---|---|
| RAW_SENSORS (1) | 2 Hz | SCALED_PRESSURE2 (the external depth sensor) |
| EXTENDED_STATUS (2) | 2 Hz | SYS_STATUS, MISSION_CURRENT |
| POSITION (6) | 3 Hz | GLOBAL_POSITION_INT, LOCAL_POSITION_NED |
| EXTRA1 (10) | 10 Hz | ATTITUDE |
| EXTRA2 (11) | 10 Hz | VFR_HUD |
| EXTRA3 (12) | 3 Hz | SYSTEM_TIME |
| (none) | 1 Hz | HEARTBEAT |
| (none) | on request | AUTOPILOT_VERSION, HOME_POSITION, GPS_GLOBAL_ORIGIN, EXTENDED_SYS_STATE |

SET_MESSAGE_INTERVAL (per message, per link) overrides the stream rate of one message
(interval 0: back to the default, -1: off); REQUEST_DATA_STREAM sets a whole stream (id 0:
all), leaving individually set messages alone.

Depth sensor (SCALED_PRESSURE2, ArduSub's second barometer, the external Bar30-type sensor):
absolute pressure in hPa = surface pressure + rho g depth, with ArduPilot's SITL values for
the sea (`AP_Baro::SimpleUnderWaterAtmosphere`: 1024 kg/m³, 101325 Pa at the surface).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Final

from sim_bridge.mavlink.types import MavResult, SubMode, SystemStatus
from sim_bridge.sim.navnoise import NavError, wrap_rad


class Msg(enum.IntEnum):
    """Message ids the bridge can send as telemetry (also the REQUEST_MESSAGE set)."""

    HEARTBEAT = 0
    SYS_STATUS = 1
    SYSTEM_TIME = 2
    ATTITUDE = 30
    LOCAL_POSITION_NED = 32
    GLOBAL_POSITION_INT = 33
    MISSION_CURRENT = 42
    GPS_GLOBAL_ORIGIN = 49
    VFR_HUD = 74
    SCALED_PRESSURE2 = 137
    AUTOPILOT_VERSION = 148
    HOME_POSITION = 242
    EXTENDED_SYS_STATE = 245


class Stream(enum.IntEnum):
    """MAV_DATA_STREAM ids."""

    ALL = 0
    RAW_SENSORS = 1
    EXTENDED_STATUS = 2
    RC_CHANNELS = 3
    RAW_CONTROLLER = 4
    POSITION = 6
    EXTRA1 = 10
    EXTRA2 = 11
    EXTRA3 = 12


STREAM_MESSAGES: Final[dict[Stream, tuple[Msg, ...]]] = {
    Stream.RAW_SENSORS: (Msg.SCALED_PRESSURE2,),
    Stream.EXTENDED_STATUS: (Msg.SYS_STATUS, Msg.MISSION_CURRENT),
    Stream.RC_CHANNELS: (),
    Stream.RAW_CONTROLLER: (),
    Stream.POSITION: (Msg.GLOBAL_POSITION_INT, Msg.LOCAL_POSITION_NED),
    Stream.EXTRA1: (Msg.ATTITUDE,),
    Stream.EXTRA2: (Msg.VFR_HUD,),
    Stream.EXTRA3: (Msg.SYSTEM_TIME,),
}
#: ArduSub's default stream rates (Hz).
DEFAULT_STREAM_RATE_HZ: Final[dict[Stream, float]] = {
    Stream.RAW_SENSORS: 2.0,
    Stream.EXTENDED_STATUS: 2.0,
    Stream.RC_CHANNELS: 2.0,
    Stream.RAW_CONTROLLER: 0.0,
    Stream.POSITION: 3.0,
    Stream.EXTRA1: 10.0,
    Stream.EXTRA2: 10.0,
    Stream.EXTRA3: 3.0,
}
HEARTBEAT_INTERVAL_S: Final = 1.0
#: Shortest interval honoured (s of vehicle time): faster than the physics makes no sense.
MIN_INTERVAL_S: Final = 0.01
_STREAM_OF: Final = {msg: stream for stream, msgs in STREAM_MESSAGES.items() for msg in msgs}
_US_PER_S: Final = 1e6

#: Pressure at the surface (Pa) and the water's density (kg/m³), ArduPilot's SITL sea.
SURFACE_PRESSURE_PA: Final = 101325.0
WATER_DENSITY_KG_M3: Final = 1024.0
GRAVITY_M_S2: Final = 9.80665
#: Water temperature the depth sensor reports (degrees C).
WATER_TEMPERATURE_C: Final = 15.0


def depth_sensor_pressure_pa(depth_m: float) -> float:
    """Absolute pressure (Pa) at `depth_m` below the surface: p0 + rho g depth."""
    return SURFACE_PRESSURE_PA + WATER_DENSITY_KG_M3 * GRAVITY_M_S2 * depth_m


class TelemetryScheduler:
    """Which messages are due on one link, at what interval (vehicle seconds)."""

    def __init__(self, start_s: float = 0.0) -> None:
        self._stream_hz = dict(DEFAULT_STREAM_RATE_HZ)
        self._override_s: dict[Msg, float | None] = {}
        self._next_s: dict[Msg, float] = {msg: start_s for msg in Msg}

    def interval_s(self, msg: Msg) -> float | None:
        """Current interval of `msg`, None when it is not streamed."""
        if msg in self._override_s:
            return self._override_s[msg]
        if msg is Msg.HEARTBEAT:
            return HEARTBEAT_INTERVAL_S
        stream = _STREAM_OF.get(msg)
        if stream is None:
            return None
        rate = self._stream_hz[stream]
        return 1.0 / rate if rate > 0.0 else None

    def set_message_interval(self, message_id: int, interval_us: float, now_s: float) -> MavResult:
        """MAV_CMD_SET_MESSAGE_INTERVAL: > 0 interval, 0 default, -1 off."""
        try:
            msg = Msg(message_id)
        except ValueError:
            return MavResult.FAILED
        if not math.isfinite(interval_us):
            return MavResult.DENIED
        if interval_us == 0:
            self._override_s.pop(msg, None)
        elif interval_us < 0:
            if interval_us != -1:
                return MavResult.DENIED
            self._override_s[msg] = None
        else:
            self._override_s[msg] = max(interval_us / _US_PER_S, MIN_INTERVAL_S)
        self._next_s[msg] = now_s
        return MavResult.ACCEPTED

    def interval_us(self, message_id: int) -> int:
        """MESSAGE_INTERVAL.interval_us: > 0, -1 (not streamed) or 0 (unknown message)."""
        try:
            msg = Msg(message_id)
        except ValueError:
            return 0
        interval = self.interval_s(msg)
        return -1 if interval is None else round(interval * _US_PER_S)

    def request_data_stream(
        self, stream_id: int, rate_hz: float, start: bool, now_s: float
    ) -> bool:
        """REQUEST_DATA_STREAM; False for an unknown stream id."""
        rate = max(float(rate_hz), 0.0) if start else 0.0
        if stream_id == Stream.ALL:
            streams = list(STREAM_MESSAGES)
        else:
            try:
                streams = [Stream(stream_id)]
            except ValueError:
                return False
        for stream in streams:
            self._stream_hz[stream] = rate
            for msg in STREAM_MESSAGES[stream]:
                self._next_s[msg] = now_s
        return True

    def due(self, now_s: float) -> list[Msg]:
        """Messages due at `now_s`; each is rescheduled one interval on (no catch-up bursts)."""
        due: list[Msg] = []
        for msg, next_s in self._next_s.items():
            if now_s < next_s:
                continue
            interval = self.interval_s(msg)
            if interval is None:
                continue
            due.append(msg)
            following = next_s + interval
            self._next_s[msg] = following if following > now_s else now_s + interval
        return due


@dataclass(frozen=True, slots=True)
class NavEstimate:
    """What the autopilot believes (truth plus sensor noise)."""

    north_m: float
    east_m: float
    yaw_rad: float
    yaw_rate_rad_s: float
    vel_north_m_s: float
    vel_east_m_s: float


def noisy(nav: NavEstimate, error: NavError | None) -> NavEstimate:
    """`nav` with the sensor errors added (unchanged when `error` is None)."""
    if error is None:
        return nav
    return NavEstimate(
        north_m=nav.north_m + error.north_m,
        east_m=nav.east_m + error.east_m,
        yaw_rad=wrap_rad(nav.yaw_rad + error.yaw_rad),
        yaw_rate_rad_s=nav.yaw_rate_rad_s + error.yaw_rate_rad_s,
        vel_north_m_s=nav.vel_north_m_s + error.vel_north_m_s,
        vel_east_m_s=nav.vel_east_m_s + error.vel_east_m_s,
    )


@dataclass(frozen=True, slots=True)
class Telemetry:
    """Everything the telemetry messages report, in SI (one snapshot per send).

    | field | unit | frame |
    |---|---|---|
    | t_s | s | vehicle time since boot (time_boot_ms) |
    | north_m, east_m, down_m | m | local NED from the EKF origin |
    | lat_deg, lon_deg, alt_m | deg, deg, m | geodetic; alt above mean sea level |
    | yaw_rad, yaw_rate_rad_s | rad, rad/s | heading from north, clockwise |
    | vel_north_m_s, vel_east_m_s, vel_down_m_s | m/s | NED, over ground |
    | water_speed_m_s | m/s | speed through the water |
    | throttle_fraction | 1 | surge force / its limit, -1..1 |
    | origin_*, home_* | deg, m | EKF origin and home |
    | mission_* | - | MISSION_CURRENT fields |
    """

    t_s: float
    north_m: float
    east_m: float
    down_m: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_rad: float
    yaw_rate_rad_s: float
    vel_north_m_s: float
    vel_east_m_s: float
    vel_down_m_s: float
    water_speed_m_s: float
    throttle_fraction: float
    mode: SubMode
    armed: bool
    system_status: SystemStatus
    position_ok: bool
    origin_lat_deg: float
    origin_lon_deg: float
    origin_alt_m: float
    mission_seq: int
    mission_total: int
    mission_state: int
    mission_mode: int
    mission_id: int
    fence_id: int
    rally_id: int

    @property
    def ground_speed_m_s(self) -> float:
        return math.hypot(self.vel_north_m_s, self.vel_east_m_s)
