"""The simulated ArduSub vehicle's state, and what reads it: its time, its navigation
(ground truth and the noisy estimate), the telemetry snapshot and the counters. Pure.

The bottom layer of `sim_bridge.mavlink.ardusub.VehicleCore` (that module's docstring says
what the vehicle does): `VehicleBase` builds every part of the vehicle's state in one place;
`ardusub_mission.VehicleMission` (AUTO), `ardusub_modes.VehicleModes` (modes, arming,
commands, parameters) and `VehicleCore` (events, setpoints, physics) add behaviour on top,
each using only the layers below it.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

from companion.core.guidance import GuidanceOutput, NavSample
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_FRAME_GLOBAL, MissionItem
from sim_bridge.mavlink.control import AutoRunner, AutoWaypoint, DropReason, GuidedController
from sim_bridge.mavlink.mission import MissionServer
from sim_bridge.mavlink.params import ParamTable, bridge_param_specs
from sim_bridge.mavlink.telemetry import Msg, NavEstimate, Telemetry, TelemetryScheduler, noisy
from sim_bridge.mavlink.types import (
    MissionState,
    MissionType,
    Reply,
    Severity,
    StatusText,
    SubMode,
    SystemStatus,
)
from sim_bridge.sim.closedloop import nav_sample, sim_state_message
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.navnoise import NavError, NavNoise, NoiseModel
from sim_bridge.sim.plant import NO_THRUST, Setpoint
from sim_bridge.sim.vehicle import VehicleState

if TYPE_CHECKING:  # the scenario loader reads files; the core only needs the type
    from sim_bridge.sim.scenario import Scenario

#: STATUSTEXT.text is char[50].
STATUSTEXT_MAX_CHARS: Final = 50


@dataclass(frozen=True, slots=True)
class VehicleOptions:
    """Start-up options of the simulated vehicle.

    | name | unit | meaning |
    |---|---|---|
    | ekf_delay_s | s | vehicle time before a position estimate exists (0: at once) |
    | noise | - | sensor noise on reported navigation (None: exact) |
    | noise_seed | - | seed of the noise |
    | keep_guidance | - | keep AUTO's guidance outputs for logging (`drain_guidance`) |
    """

    ekf_delay_s: float = 0.0
    noise: NoiseModel | None = None
    noise_seed: int = 0
    keep_guidance: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.ekf_delay_s) and self.ekf_delay_s >= 0.0):
            raise ValueError(f"ekf_delay_s must be >= 0, got {self.ekf_delay_s!r}")


def home_item(origin_lat_deg: float, origin_lon_deg: float) -> MissionItem:
    """Mission item 0: home at the EKF origin, altitude 0 (frame GLOBAL), as ArduPilot sends it."""
    return MissionItem.global_position(
        seq=0, lat_deg=origin_lat_deg, lon_deg=origin_lon_deg, alt_m=0.0, frame=MAV_FRAME_GLOBAL
    )


class VehicleBase:
    """The vehicle's state and its readings (see the module docstring)."""

    def __init__(self, scenario: Scenario, options: VehicleOptions | None = None) -> None:
        self.scenario = scenario
        self.options = options or VehicleOptions()
        self.step_s = scenario.sim.step_s
        self._every = max(1, round(1.0 / (scenario.sim.guidance_rate_hz * self.step_s)))
        self._tick_s = self._every * self.step_s
        self.steps = 0
        self.state: VehicleState = scenario.initial
        self.tau_x_n = 0.0
        self.tau_n_nm = 0.0
        self.current: CurrentModel = scenario.current
        self._cn, self._ce = self.current.ned_at(0.0)
        self.mode = SubMode.MANUAL
        self.armed = False
        self.params = ParamTable(
            bridge_param_specs(
                acceptance_radius_m=scenario.guidance.acceptance_radius_m,
                speed_m_s=scenario.guidance.speed_m_s,
                current_speed_m_s=scenario.current.speed_m_s,
                current_direction_rad=scenario.current.direction_rad,
            )
        )
        self.mission = MissionServer(home_item(scenario.origin_lat_deg, scenario.origin_lon_deg))
        self._mission_revision = self.mission.revision
        self._plan: tuple[AutoWaypoint, ...] = ()
        self.mission_seq = 0
        self.mission_state = MissionState.NO_MISSION
        self._auto: AutoRunner | None = None
        self._auto_speed_override_m_s: float | None = None
        self.guided = GuidedController()
        self._setpoint: Setpoint = NO_THRUST
        self._schedulers: dict[int, TelemetryScheduler] = {}
        noise = self.options.noise
        self._noise = None if noise is None else NavNoise(noise, self.options.noise_seed)
        self.counters: Counter[str] = Counter()
        self.drops: Counter[DropReason] = Counter()
        self._drops_unreported: Counter[DropReason] = Counter()
        self._last_drop_report_wall_s = -math.inf
        self._gcs_heartbeat_s: float | None = None
        self.failsafe = False
        self.path_revision = 0
        self.path_ne_m: tuple[tuple[float, float], ...] = ()
        self._guidance_log: list[tuple[GuidanceOutput, float, float]] = []
        self._hold_depth_m: float | None = None

    @property
    def t_s(self) -> float:
        """Vehicle time since boot (s)."""
        return self.steps * self.step_s

    @property
    def position_ok(self) -> bool:
        return self.t_s >= self.options.ekf_delay_s

    @property
    def setpoint(self) -> Setpoint:
        return self._setpoint

    def nav(self) -> NavSample:
        """Ground-truth navigation sample now."""
        return nav_sample(self.t_s, self.state, (self._cn, self._ce))

    def sim_state(self) -> dict[str, float]:
        """The `/sim/state` message now (ground truth)."""
        return sim_state_message(
            self.t_s, self.state, self.tau_x_n, self.tau_n_nm, self._cn, self._ce
        )

    def drain_guidance(self) -> list[tuple[GuidanceOutput, float, float]]:
        """AUTO guidance outputs since the last call, each with the depth and the depth
        target at that step (m; kept only with `keep_guidance`)."""
        out, self._guidance_log = self._guidance_log, []
        return out

    def telemetry_due(self, link: int) -> list[Msg]:
        """Messages due on `link` now (vehicle time)."""
        return self._scheduler(link).due(self.t_s)

    def _scheduler(self, link: int) -> TelemetryScheduler:
        sched = self._schedulers.get(link)
        if sched is None:
            sched = self._schedulers[link] = TelemetryScheduler(self.t_s)
        return sched

    def _text(self, severity: Severity, text: str) -> Reply:
        return Reply(None, StatusText(severity, text[:STATUSTEXT_MAX_CHARS]))

    def _error(self, t_s: float) -> NavError | None:
        return None if self._noise is None else self._noise.error_at(t_s)

    def _estimate(self, truth: NavSample) -> NavEstimate:
        nav = NavEstimate(
            north_m=truth.north_m,
            east_m=truth.east_m,
            yaw_rad=truth.yaw_rad,
            yaw_rate_rad_s=self.state.r_rad_s,
            vel_north_m_s=truth.vel_north_m_s,
            vel_east_m_s=truth.vel_east_m_s,
        )
        return noisy(nav, self._error(truth.t_s))

    @property
    def system_status(self) -> SystemStatus:
        if self.failsafe:
            return SystemStatus.CRITICAL
        return SystemStatus.ACTIVE if self.armed else SystemStatus.STANDBY

    def telemetry(self) -> Telemetry:
        """What the autopilot reports now (with sensor noise when configured)."""
        truth = self.nav()
        est = self._estimate(truth)
        error = self._error(truth.t_s)
        water_error = 0.0 if error is None else error.water_speed_m_s
        sc = self.scenario
        lat, lon = geodetic_from_ned(
            est.north_m,
            est.east_m,
            origin_lat_deg=sc.origin_lat_deg,
            origin_lon_deg=sc.origin_lon_deg,
        )
        s = self.state
        count = self.mission.mission.count
        in_auto = self.mode is SubMode.AUTO
        return Telemetry(
            t_s=self.t_s,
            north_m=est.north_m,
            east_m=est.east_m,
            down_m=s.down_m,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=0.0 - s.down_m,  # origin (the surface) at altitude 0
            yaw_rad=est.yaw_rad,
            yaw_rate_rad_s=est.yaw_rate_rad_s,
            vel_north_m_s=est.vel_north_m_s,
            vel_east_m_s=est.vel_east_m_s,
            vel_down_m_s=s.w_m_s,
            water_speed_m_s=math.hypot(s.u_r_m_s, s.v_r_m_s) + water_error,
            throttle_fraction=self.tau_x_n / sc.vehicle.tau_x_max_n,
            mode=self.mode,
            armed=self.armed,
            system_status=self.system_status,
            position_ok=self.position_ok,
            origin_lat_deg=sc.origin_lat_deg,
            origin_lon_deg=sc.origin_lon_deg,
            origin_alt_m=0.0,
            mission_seq=self.mission_seq,
            mission_total=count - 1 if count > 1 else 0xFFFF,
            mission_state=int(self.mission_state),
            mission_mode=1 if in_auto else 2,
            mission_id=self.mission.mission_id(MissionType.MISSION),
            fence_id=self.mission.mission_id(MissionType.FENCE),
            rally_id=self.mission.mission_id(MissionType.RALLY),
        )

    def stats(self) -> dict[str, object]:
        """Counters for logs and the closing summary."""
        return {
            "t_s": self.t_s,
            "vehicle": dict(self.counters),
            "mission": dict(self.mission.counters),
            "setpoints_dropped": {r.name.lower(): n for r, n in self.drops.items()},
        }
