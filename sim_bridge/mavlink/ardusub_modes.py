"""The simulated ArduSub vehicle's mode logic: modes, arming, the GCS failsafe, commands
(COMMAND_LONG / COMMAND_INT) and parameters. Pure.

A layer of `sim_bridge.mavlink.ardusub.VehicleCore` (its docstring has the tables of modes
and commands), on `ardusub_mission.VehicleMission`.
"""

from __future__ import annotations

import math
from typing import Final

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
from companion.missions.model import MAV_CMD_DO_CHANGE_SPEED as CMD_DO_CHANGE_SPEED
from sim_bridge.mavlink.ardusub_mission import VehicleMission
from sim_bridge.mavlink.control import MAX_AUTO_SPEED_M_S
from sim_bridge.mavlink.telemetry import Msg
from sim_bridge.mavlink.types import (
    CommandRequest,
    MavResult,
    MessageInterval,
    MissionState,
    ParamRequestRead,
    ParamSet,
    Peer,
    Reply,
    SendMessage,
    SetModeRequest,
    Severity,
    SubMode,
)
from sim_bridge.sim.current import CurrentModel
from sim_bridge.sim.plant import NO_THRUST

#: Seconds without heartbeats from SYSID_MYGCS before the GCS failsafe (ArduSub: 5 s).
GCS_FAILSAFE_TIMEOUT_S: Final = 5.0


class VehicleModes(VehicleMission):
    """Modes, arming, commands and parameters (see the module docstring)."""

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

    def _on_heartbeat(self, peer: Peer) -> None:
        if peer.sysid == self.params.gcs_sysid:
            self._gcs_heartbeat_s = self.t_s
            if self.failsafe:
                self.failsafe = False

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


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)
