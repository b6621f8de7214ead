"""The simulated ArduSub vehicle behind the MAVLink link: modes, arming, commands, parameters,
setpoints, AUTO, failsafe and physics. Pure.

`VehicleCore` takes decoded events (`types`) and returns `Reply` objects; it never
touches a socket or a clock. Two times come in: the vehicle's own (simulated) time advances
only through `advance(n_steps)`, one physics step of `scenario.sim.step_s` at a time, and
everything the vehicle does runs on it (telemetry rates, setpoint timeouts, failsafe,
`time_boot_ms`); the wall-clock time `wall_s` passed to `handle` / `poll` drives only the
mission-transfer timeouts and the rate limit of STATUSTEXT reports.

The vehicle is one class built in layers, a module each, every layer using only those below
it: `ardusub_state.VehicleBase` (its whole state, its time and navigation, the telemetry
snapshot), `ardusub_mission.VehicleMission` (AUTO's mission), `ardusub_modes.VehicleModes`
(modes, arming, the GCS failsafe, commands, parameters) and here `VehicleCore` (events in,
replies out, the setpoints it takes, the physics it advances).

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

from typing import Final

from sim_bridge.mavlink.ardusub_modes import VehicleModes
from sim_bridge.mavlink.control import (
    DropReason,
    GuidedLimits,
    resolve_attitude_target,
    resolve_position_target,
)
from sim_bridge.mavlink.telemetry import Msg
from sim_bridge.mavlink.types import (
    AttitudeTarget,
    CommandAck,
    CommandRequest,
    Event,
    Heartbeat,
    MissionAckIn,
    MissionClearAll,
    MissionCount,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionSetCurrent,
    MissionState,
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
    SubMode,
    TimesyncReply,
    TimesyncRequest,
    UnsupportedTarget,
)
from sim_bridge.sim.plant import NO_THRUST, Plant, Setpoint

# MAV_CMD ids handled here.
#: The SET_MODE message is acknowledged as "command" 11 (its message id), like ArduPilot.
SET_MODE_MESSAGE_ID: Final = 11

#: Wall seconds between two STATUSTEXT reports of dropped setpoints.
DROP_REPORT_INTERVAL_S: Final = 5.0
#: Events of the mission microservice (handled by `MissionServer`).
_MISSION_EVENTS: Final = (
    MissionCount,
    MissionItemIn,
    MissionRequest,
    MissionRequestList,
    MissionAckIn,
    MissionClearAll,
)


class VehicleCore(VehicleModes):
    """One simulated ArduSub vehicle (see the module docstring): events in, replies out; the
    setpoints it takes and the physics it advances. Its state and the rest of its behaviour
    are the layers below (`ardusub_state`, `ardusub_mission`, `ardusub_modes`)."""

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


#: Modes that hold the depth they were entered at (ArduSub with the throttle stick centred).
_DEPTH_HOLD_MODES: Final = frozenset({SubMode.ALT_HOLD, SubMode.POSHOLD, SubMode.CIRCLE})
