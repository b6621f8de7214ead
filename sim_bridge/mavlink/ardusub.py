"""The simulated ArduSub vehicle behind the MAVLink link: modes, arming, commands, parameters,
setpoints, AUTO, failsafe and physics. Pure.

`VehicleCore` takes decoded events (`types`) and returns `Reply` objects; it never
touches a socket or a clock. Two times come in: the vehicle's own (simulated) time advances
only through `advance(n_steps)`, one physics step of `scenario.sim.step_s` at a time, and
everything the vehicle does runs on it (telemetry rates, setpoint timeouts, failsafe,
`time_boot_ms`); the wall-clock time `wall_s` passed to `handle` / `poll` drives only the
mission-transfer timeouts and the rate limit of STATUSTEXT reports.

Commands (COMMAND_LONG / COMMAND_INT -> COMMAND_ACK to the sender), MAVLINK.md "Commands":

| command | behaviour |
|---|---|
| SET_MODE message, DO_SET_MODE 176 | ArduSub modes (unknown: FAILED), see below |
| COMPONENT_ARM_DISARM 400 | p1 1 arm / 0 disarm (always possible; force codes accepted) |
| SET_MESSAGE_INTERVAL 511, GET_MESSAGE_INTERVAL 510 | per message, per link |
| REQUEST_MESSAGE 512 | the message, on the sender's link |
| GET_HOME_POSITION 410 | HOME_POSITION, on the sender's link |
| REQUEST_AUTOPILOT_CAPABILITIES 520 | AUTOPILOT_VERSION, on the sender's link |
| DO_SET_MISSION_CURRENT 224 | current item (1..count-1; 0 means 1); also the message |
| MISSION_START 300 | AUTO from item p1 (if > 0) |
| DO_CHANGE_SPEED 178 | AUTO speed (p2, m/s, at most 5) |
| anything else | UNSUPPORTED |

AUTO (`control`): engaged when the vehicle is in AUTO and armed, from where it is, at the
current item; leaving AUTO or disarming pauses it (MISSION_CURRENT state PAUSED), coming
back resumes at the current item; after the last item it is COMPLETE and the vehicle stops
at its heading (AUTO again restarts at item 1). A new mission (upload, clear) resets the
current item to 1 and, when AUTO is running, restarts it. Each waypoint reached gives one
MISSION_ITEM_REACHED and a STATUSTEXT "Reached command #n", to every link.

Modes: GUIDED, AUTO, POSHOLD and CIRCLE are FAILED without a position estimate, AUTO also
without a mission waypoint. The vehicle boots disarmed in MANUAL. Only GUIDED with a target
and AUTO with a mission produce horizontal thrust, and only armed; in every other case the
vehicle drifts with the current (no pilot input exists here).

Depth (docs/MODEL.md §10), armed only, as ArduSub with its pilot's sticks centred: ALT_HOLD,
POSHOLD and CIRCLE hold the depth they were entered (or armed) at; GUIDED holds it until
its first target, then follows the target's z / vz (`control`); AUTO follows the
waypoint depths; SURFACE rises to the surface at WPNAV_SPEED_UP; MANUAL, STABILIZE, ACRO and
a disarmed vehicle have idle vertical thrusters, so the slightly buoyant vehicle floats up.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

from companion.core.guidance import GuidanceOutput, NavSample
from companion.core.guidance_params import GuidanceParams
from companion.mavlink.enums import MAV_CMD_COMPONENT_ARM_DISARM as CMD_COMPONENT_ARM_DISARM
from companion.mavlink.enums import MAV_CMD_DO_SET_MISSION_CURRENT as CMD_DO_SET_MISSION_CURRENT
from companion.mavlink.enums import MAV_CMD_DO_SET_MODE as CMD_DO_SET_MODE
from companion.mavlink.enums import MAV_CMD_GET_HOME_POSITION as CMD_GET_HOME_POSITION
from companion.mavlink.enums import MAV_CMD_GET_MESSAGE_INTERVAL as CMD_GET_MESSAGE_INTERVAL
from companion.mavlink.enums import MAV_CMD_MISSION_START as CMD_MISSION_START
from companion.mavlink.enums import (
    MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES as CMD_REQUEST_AUTOPILOT_CAPABILITIES,
)
from companion.mavlink.enums import MAV_CMD_REQUEST_MESSAGE as CMD_REQUEST_MESSAGE
from companion.mavlink.enums import MAV_CMD_SET_MESSAGE_INTERVAL as CMD_SET_MESSAGE_INTERVAL
from companion.mavlink.enums import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED as MODE_FLAG_CUSTOM_MODE_ENABLED,
)
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_CMD_DO_CHANGE_SPEED as CMD_DO_CHANGE_SPEED
from companion.missions.model import MAV_FRAME_GLOBAL, MissionItem
from sim_bridge.mavlink.control import (
    MAX_AUTO_SPEED_M_S,
    AutoRunner,
    AutoWaypoint,
    DropReason,
    GuidedController,
    GuidedLimits,
    auto_guidance_params,
    auto_plan,
    resolve_attitude_target,
    resolve_position_target,
)
from sim_bridge.mavlink.mission import MissionServer
from sim_bridge.mavlink.params import ParamTable, bridge_param_specs
from sim_bridge.mavlink.telemetry import (
    Msg,
    NavEstimate,
    Telemetry,
    TelemetryScheduler,
    noisy,
)
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandAck,
    CommandRequest,
    Event,
    Heartbeat,
    MavResult,
    MessageInterval,
    MissionAckIn,
    MissionClearAll,
    MissionCount,
    MissionItemIn,
    MissionItemReached,
    MissionRequest,
    MissionRequestList,
    MissionSetCurrent,
    MissionState,
    MissionType,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    Peer,
    PingReply,
    PingRequest,
    PositionTarget,
    Reply,
    RequestDataStream,
    SendMessage,
    SetModeRequest,
    Severity,
    StatusText,
    SubMode,
    SystemStatus,
    TimesyncReply,
    TimesyncRequest,
    UnsupportedTarget,
)
from sim_bridge.sim.closedloop import nav_sample, sim_state_message
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.navnoise import NavError, NavNoise, NoiseModel
from sim_bridge.sim.plant import NO_THRUST, Plant, Setpoint
from sim_bridge.sim.vehicle import VehicleState

if TYPE_CHECKING:  # the scenario loader reads files; the core only needs the type
    from sim_bridge.sim.scenario import Scenario

# MAV_CMD ids handled here.
#: The SET_MODE message is acknowledged as "command" 11 (its message id), like ArduPilot.
SET_MODE_MESSAGE_ID: Final = 11

#: Seconds without heartbeats from SYSID_MYGCS before the GCS failsafe (ArduSub: 5 s).
GCS_FAILSAFE_TIMEOUT_S: Final = 5.0
#: Wall seconds between two STATUSTEXT reports of dropped setpoints.
DROP_REPORT_INTERVAL_S: Final = 5.0
#: STATUSTEXT.text is char[50].
STATUSTEXT_MAX_CHARS: Final = 50
#: Events of the mission microservice (handled by `MissionServer`).
_MISSION_EVENTS: Final = (
    MissionCount,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionAckIn,
    MissionClearAll,
)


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


class VehicleCore:
    """One simulated ArduSub vehicle (see the module docstring)."""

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

    # --- time and state ------------------------------------------------------------------------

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

    # --- physics -------------------------------------------------------------------------------

    def advance(
        self, n_steps: int, *, sample_every: int = 0
    ) -> tuple[list[Reply], list[dict[str, float]]]:
        """Run `n_steps` physics steps. Returns the replies they caused (MISSION_ITEM_REACHED,
        STATUSTEXT) and the `/sim/state` messages of the steps whose index is a multiple of
        `sample_every` (none when 0), taken at the start of the step."""
        replies: list[Reply] = []
        samples: list[dict[str, float]] = []
        plant = Plant(self.scenario.vehicle, self.scenario.gains)
        h = self.step_s
        every = self._every
        varies = self.current.varies
        for _ in range(n_steps):
            k = self.steps
            if varies:
                self._cn, self._ce = self.current.ned_at(k * h)
            if k % every == 0:
                replies += self._control_tick()
            s_next, tau_x, tau_n = plant.step(self.state, self._setpoint, self._cn, self._ce, h)
            self.tau_x_n = tau_x
            self.tau_n_nm = tau_n
            if sample_every and k % sample_every == 0:
                samples.append(self.sim_state())
            self.state = s_next
            self.steps = k + 1
        return replies, samples

    def _control_tick(self) -> list[Reply]:
        """The autopilot's outer loop at the guidance rate: failsafe, GUIDED, AUTO."""
        replies: list[Reply] = []
        self._check_gcs_failsafe(replies)
        if not self.armed:
            self._setpoint = NO_THRUST
            return replies
        mode = self.mode
        if mode is SubMode.GUIDED:
            sp = self.guided.setpoint(
                self.nav(), self._tick_s, self._guided_limits(), self.state.down_m
            )
            self._setpoint = self._depth_hold() if sp is NO_THRUST else sp
        elif mode is SubMode.AUTO and self._auto is not None:
            replies += self._auto_tick()
        elif mode is SubMode.AUTO and self.mission_state is MissionState.COMPLETE:
            pass  # keep the end-of-mission setpoint (stop, hold heading and depth)
        elif mode in _DEPTH_HOLD_MODES:
            self._setpoint = self._depth_hold()
        elif mode is SubMode.SURFACE:
            self._setpoint = self._depth_hold(0.0)
        else:
            self._setpoint = NO_THRUST
        return replies

    def _depth_hold(self, depth_m: float | None = None) -> Setpoint:
        """No horizontal thrust; the depth held (that of entering the mode, by default)."""
        if depth_m is None:
            if self._hold_depth_m is None:
                self._hold_depth_m = self.state.down_m
            depth_m = self._hold_depth_m
        p = self.params
        return Setpoint(
            thrust=False,
            heave=True,
            depth_m=depth_m,
            speed_up_m_s=p.speed_up_m_s,
            speed_down_m_s=p.speed_down_m_s,
        )

    def _auto_tick(self) -> list[Reply]:
        assert self._auto is not None
        truth = self.nav()
        est = self._estimate(truth)
        sample = NavSample(
            t_s=truth.t_s,
            north_m=est.north_m,
            east_m=est.east_m,
            yaw_rad=est.yaw_rad,
            vel_north_m_s=est.vel_north_m_s,
            vel_east_m_s=est.vel_east_m_s,
        )
        step = self._auto.update(sample, self.params.speed_up_m_s, self.params.speed_down_m_s)
        if self.options.keep_guidance:
            self._guidance_log.append((step.output, self.state.down_m, step.setpoint.depth_m))
        self._setpoint = step.setpoint
        replies = [Reply(None, MissionItemReached(seq)) for seq in step.reached]
        for seq in step.reached:
            replies.append(self._text(Severity.INFO, f"Reached command #{seq}"))
        self.mission_seq = step.current_seq
        if step.finished:
            self._auto = None
            self.mission_state = MissionState.COMPLETE
            replies.append(self._text(Severity.INFO, "Mission complete"))
        return replies

    def _guided_limits(self) -> GuidedLimits:
        p = self.params
        return GuidedLimits(
            velocity_timeout_s=p.velocity_timeout_s,
            attitude_timeout_s=p.attitude_timeout_s,
            speed_m_s=p.auto_speed_m_s,
            radius_m=p.acceptance_radius_m,
            speed_up_m_s=p.speed_up_m_s,
            speed_down_m_s=p.speed_down_m_s,
        )

    def _check_gcs_failsafe(self, replies: list[Reply]) -> None:
        if not self.params.gcs_failsafe_enabled or self._gcs_heartbeat_s is None:
            return
        lost = self.t_s - self._gcs_heartbeat_s > GCS_FAILSAFE_TIMEOUT_S
        if lost and not self.failsafe:
            self.failsafe = True
            self.counters["gcs_failsafes"] += 1
            replies.append(self._text(Severity.CRITICAL, "GCS Failsafe"))
            if self.armed:
                self._disarm()

    # --- events ----------------------------------------------------------------------------------

    def handle(self, event: Event, peer: Peer, wall_s: float) -> list[Reply]:
        """Replies to one decoded event from `peer` (wall_s: wall-clock seconds)."""
        self.counters["events"] += 1
        if isinstance(event, _MISSION_EVENTS):
            replies = self.mission.handle(event, peer, wall_s)
            self._sync_mission()
            return replies
        if isinstance(event, PositionTarget | AttitudeTarget):
            return self._on_target(event, wall_s)
        if isinstance(event, UnsupportedTarget):
            return self._drop(DropReason.UNSUPPORTED, wall_s)
        if isinstance(event, CommandRequest):
            result, extra = self._on_command(event, peer)
            return [Reply(peer, CommandAck(event.command, result)), *extra]
        if isinstance(event, SetModeRequest):
            result = self._on_set_mode_message(event)
            return [Reply(peer, CommandAck(SET_MODE_MESSAGE_ID, result))]
        if isinstance(event, Heartbeat):
            self._on_heartbeat(peer)
            return []
        if isinstance(event, ParamRequestList):
            return [Reply(peer, value) for value in self.params.all_values()]
        if isinstance(event, ParamRequestRead):
            return self._on_param_read(event, peer)
        if isinstance(event, ParamSet):
            return self._on_param_set(event)
        if isinstance(event, RequestDataStream):
            if not self._scheduler(peer.link).request_data_stream(
                event.stream_id, event.rate_hz, event.start, self.t_s
            ):
                self.counters["unknown_streams"] += 1
            return []
        if isinstance(event, MissionSetCurrent):
            self._set_current(event.seq)
            return [Reply(None, SendMessage(Msg.MISSION_CURRENT))]
        if isinstance(event, PingRequest):
            return [Reply(peer, PingReply(event.time_usec, event.seq))]
        if isinstance(event, TimesyncRequest):
            return [Reply(peer, TimesyncReply(round(self.t_s * 1e9), event.ts1_ns))]
        self.counters["unhandled_events"] += 1  # pragma: no cover (the union is exhaustive)
        return []

    def poll(self, wall_s: float) -> list[Reply]:
        """Periodic work on the wall clock: mission transfer timeouts, drop reports."""
        replies = self.mission.poll(wall_s)
        self._sync_mission()
        if (
            self._drops_unreported
            and wall_s - self._last_drop_report_wall_s >= DROP_REPORT_INTERVAL_S
        ):
            replies.append(self._drop_report(wall_s))
        return replies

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

    def _on_heartbeat(self, peer: Peer) -> None:
        if peer.sysid == self.params.gcs_sysid:
            self._gcs_heartbeat_s = self.t_s
            if self.failsafe:
                self.failsafe = False

    # --- setpoints -------------------------------------------------------------------------------

    def _on_target(self, event: PositionTarget | AttitudeTarget, wall_s: float) -> list[Reply]:
        if self.mode is not SubMode.GUIDED:
            return self._drop(DropReason.NOT_GUIDED, wall_s)
        nav = self.nav()
        depth = self.state.down_m
        if isinstance(event, PositionTarget):
            target = resolve_position_target(event, nav, depth)
        else:
            target = resolve_attitude_target(event, nav)
        if isinstance(target, DropReason):
            return self._drop(target, wall_s)
        self.counters["setpoints_accepted"] += 1
        self.guided.accept(target, nav, depth)
        if self.armed:
            # Take effect now rather than at the next control tick (the latency of a real
            # autopilot's 400 Hz loop is far below one physics step).
            self._setpoint = self.guided.setpoint(nav, 0.0, self._guided_limits(), depth)
        return []

    def _drop(self, reason: DropReason, wall_s: float) -> list[Reply]:
        self.drops[reason] += 1
        self._drops_unreported[reason] += 1
        self.counters["setpoints_dropped"] += 1
        if wall_s - self._last_drop_report_wall_s >= DROP_REPORT_INTERVAL_S:
            return [self._drop_report(wall_s)]
        return []

    def _drop_report(self, wall_s: float) -> Reply:
        total = sum(self._drops_unreported.values())
        ((reason, n),) = self._drops_unreported.most_common(1)
        self._drops_unreported.clear()
        self._last_drop_report_wall_s = wall_s
        return self._text(Severity.WARNING, f"Dropped {total} setpoints ({n} {reason.value})")

    # --- modes and arming ------------------------------------------------------------------------

    def set_mode(self, mode_number: int) -> MavResult:
        """Change mode as ArduSub does; the same mode again changes nothing."""
        try:
            mode = SubMode(mode_number)
        except ValueError:
            return MavResult.FAILED
        if mode is self.mode:
            return MavResult.ACCEPTED
        if mode.needs_position and not self.position_ok:
            return MavResult.FAILED
        if mode is SubMode.AUTO and not self._plan:
            return MavResult.FAILED
        previous = self.mode
        self.mode = mode
        # Until the next control tick decides otherwise: no mode carries its thrust over.
        self._setpoint = NO_THRUST
        self._hold_depth_m = None
        if previous is SubMode.AUTO:
            self._pause_auto()
        if mode is SubMode.GUIDED:
            self.guided.reset()
        if mode is SubMode.AUTO and self.armed:
            self._engage_auto()
        self.counters["mode_changes"] += 1
        return MavResult.ACCEPTED

    def arm(self) -> None:
        if self.armed:
            return
        self.armed = True
        self.counters["arms"] += 1
        self._hold_depth_m = None
        if self.mode is SubMode.AUTO:
            self._engage_auto()

    def _disarm(self) -> None:
        if not self.armed:
            return
        self.armed = False
        self._setpoint = NO_THRUST
        self.counters["disarms"] += 1
        if self.mode is SubMode.AUTO:
            self._pause_auto()

    def _on_set_mode_message(self, ev: SetModeRequest) -> MavResult:
        if not ev.base_mode & MODE_FLAG_CUSTOM_MODE_ENABLED:
            return MavResult.DENIED
        return self.set_mode(ev.custom_mode)

    # --- commands --------------------------------------------------------------------------------

    def _on_command(self, ev: CommandRequest, peer: Peer) -> tuple[MavResult, list[Reply]]:
        p = ev.params
        cmd = ev.command
        self.counters["commands"] += 1
        if cmd == CMD_DO_SET_MODE:
            if not _finite(p[0], p[1]) or not int(p[0]) & MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED, []
            return self.set_mode(int(p[1])), []
        if cmd == CMD_COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                self.arm()
                return MavResult.ACCEPTED, []
            if p[0] == 0.0:
                self._disarm()
                return MavResult.ACCEPTED, []
            return MavResult.DENIED, []
        if cmd == CMD_SET_MESSAGE_INTERVAL:
            if not _finite(p[0], p[1]):
                return MavResult.DENIED, []
            return self._scheduler(peer.link).set_message_interval(int(p[0]), p[1], self.t_s), []
        if cmd == CMD_GET_MESSAGE_INTERVAL:
            if not _finite(p[0]):
                return MavResult.DENIED, []
            interval = self._scheduler(peer.link).interval_us(int(p[0]))
            return MavResult.ACCEPTED, [Reply(peer, MessageInterval(int(p[0]), interval))]
        if cmd == CMD_REQUEST_MESSAGE:
            if not _finite(p[0]):
                return MavResult.DENIED, []
            return self._request_message(int(p[0]), peer)
        if cmd == CMD_GET_HOME_POSITION:
            return MavResult.ACCEPTED, [Reply(peer, SendMessage(Msg.HOME_POSITION))]
        if cmd == CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return MavResult.ACCEPTED, [Reply(peer, SendMessage(Msg.AUTOPILOT_VERSION))]
        if cmd == CMD_DO_SET_MISSION_CURRENT:
            if not _finite(p[0]):
                return MavResult.DENIED, []
            ok = self._set_current(int(p[0]))
            return (MavResult.ACCEPTED if ok else MavResult.FAILED), [
                Reply(None, SendMessage(Msg.MISSION_CURRENT))
            ]
        if cmd == CMD_MISSION_START:
            return self._mission_start(p[0]), []
        if cmd == CMD_DO_CHANGE_SPEED:
            if not (_finite(p[1]) and 0.0 < p[1] <= MAX_AUTO_SPEED_M_S):
                return MavResult.DENIED, []
            self._auto_speed_override_m_s = p[1]
            if self._auto is not None:
                self._auto.params = self._auto_params()
            return MavResult.ACCEPTED, []
        self.counters["unsupported_commands"] += 1
        return MavResult.UNSUPPORTED, []

    def _request_message(self, message_id: int, peer: Peer) -> tuple[MavResult, list[Reply]]:
        try:
            msg = Msg(message_id)
        except ValueError:
            return MavResult.FAILED, []
        if msg is Msg.GPS_GLOBAL_ORIGIN and not self.position_ok:
            return MavResult.FAILED, []
        return MavResult.ACCEPTED, [Reply(peer, SendMessage(msg))]

    # --- parameters ------------------------------------------------------------------------------

    def _on_param_read(self, ev: ParamRequestRead, peer: Peer) -> list[Reply]:
        if ev.index >= 0:
            value = self.params.value_message_at(ev.index)
        elif self.params.index_of(ev.name) is not None:
            value = self.params.value_message(ev.name)
        else:
            value = None
        if value is None:
            self.counters["unknown_params"] += 1
            return []
        return [Reply(peer, value)]

    def _on_param_set(self, ev: ParamSet) -> list[Reply]:
        if self.params.index_of(ev.name) is None:
            self.counters["unknown_params"] += 1
            return []
        changed, error = self.params.set(ev.name, ev.value)
        replies = [Reply(None, self.params.value_message(ev.name))]
        if error is not None:
            self.counters["params_refused"] += 1
            replies.append(self._text(Severity.WARNING, error))
            return replies
        if changed:
            self.counters["params_set"] += 1
            self._apply_param(ev.name)
        return replies

    def _apply_param(self, name: str) -> None:
        if name in ("SIM_CURRENT_SPD", "SIM_CURRENT_DIR"):
            self.current = CurrentModel(
                speed_m_s=self.params.current_speed_m_s,
                direction_rad=self.params.current_direction_rad,
            )
            self._cn, self._ce = self.current.ned_at(self.t_s)
        elif name in ("WPNAV_RADIUS", "WPNAV_SPEED") and self._auto is not None:
            self._auto.params = self._auto_params()

    # --- mission execution ----------------------------------------------------------------------

    def _sync_mission(self) -> None:
        """React to a changed mission store: new plan, restart AUTO, new path to log."""
        if self.mission.revision == self._mission_revision:
            return
        self._mission_revision = self.mission.revision
        mission = self.mission.mission
        self._plan, warnings = auto_plan(
            mission, self.scenario.origin_lat_deg, self.scenario.origin_lon_deg
        )
        self.counters["auto_plan_warnings"] += len(warnings)
        self.mission_seq = 1 if mission.items else 0
        self.mission_state = MissionState.NOT_STARTED if self._plan else MissionState.NO_MISSION
        self._auto = None
        located = [wp for wp in self._plan if wp.north_m is not None and wp.east_m is not None]
        self._publish_path(tuple((wp.north_m or 0.0, wp.east_m or 0.0) for wp in located))
        if self.mode is SubMode.AUTO and self.armed:
            self._engage_auto()
        elif self.mode is SubMode.AUTO:
            self._setpoint = NO_THRUST

    def _publish_path(self, path: tuple[tuple[float, float], ...]) -> None:
        self.path_ne_m = tuple((float(n), float(e)) for n, e in path)
        self.path_revision += 1

    def _auto_params(self) -> GuidanceParams:
        speed = self._auto_speed_override_m_s or self.params.auto_speed_m_s
        return auto_guidance_params(
            self.scenario.guidance, speed_m_s=speed, radius_m=self.params.acceptance_radius_m
        )

    def _engage_auto(self) -> None:
        """Start or resume the mission from the current item, from where the vehicle is."""
        if not self._plan:
            self._auto = None
            self._setpoint = NO_THRUST
            return
        last = self._plan[-1].seq
        if self.mission_state is MissionState.COMPLETE or self.mission_seq > last:
            self.mission_seq = self._plan[0].seq
        nav = self.nav()
        start = max(self.mission_seq, self._plan[0].seq)
        start = next(wp.seq for wp in self._plan if wp.seq >= start)
        self.mission_seq = start
        self._auto = AutoRunner(
            self._auto_params(),
            self._plan,
            start,
            (nav.north_m, nav.east_m),
            vehicle_depth_m=self.state.down_m,
        )
        self.mission_state = MissionState.ACTIVE
        self._publish_path(self._auto.path_ne_m)
        self.counters["auto_starts"] += 1

    def _pause_auto(self) -> None:
        self._auto = None
        if self.mission_state is MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED

    def _set_current(self, seq: int) -> bool:
        count = self.mission.mission.count
        if seq == 0 and count > 1:
            seq = 1
        if not 1 <= seq < count:
            return False
        self.mission_seq = seq
        if self.mission_state is MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
        if self._auto is not None:
            self._engage_auto()
        return True

    def _mission_start(self, first_item: float) -> MavResult:
        if not self._plan:
            return MavResult.FAILED
        if _finite(first_item) and int(first_item) > 0 and not self._set_current(int(first_item)):
            return MavResult.FAILED
        if self.mission_state is MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
            self.mission_seq = self._plan[0].seq
        if self.mode is SubMode.AUTO:
            if self.armed:
                self._engage_auto()
            return MavResult.ACCEPTED
        return self.set_mode(SubMode.AUTO)

    # --- telemetry snapshot ----------------------------------------------------------------------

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


#: Modes that hold the depth they were entered at (ArduSub with the throttle stick centred).
_DEPTH_HOLD_MODES: Final = frozenset({SubMode.ALT_HOLD, SubMode.POSHOLD, SubMode.CIRCLE})


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


__all__ = ["VehicleCore", "VehicleOptions", "home_item"]
