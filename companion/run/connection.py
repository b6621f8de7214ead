"""The autopilot at the other end of the link: finding it, heartbeats both ways, losing and
regaining it, the commands sent to it and their acks, engagement and release requests,
and the vehicle clock.

- `VehicleClock`: `time_boot_ms` to the companion's vehicle time `t_s`, continued across
  autopilot restarts (a clock going back by more than `RESTART_JUMP_S`), so logs stay
  monotonic.
- `Connection`: the autopilot's identity, mode and arming (HEARTBEAT, corrected early by
  an accepted COMMAND_ACK), our 1 Hz HEARTBEAT, `autopilot_timeout_s` of silence, the
  stream and parameter requests, GUIDED and arming for `--engage`, the end mode on release.

Wall time (`time.monotonic`, STYLE.md practice 9) arrives as `now` and drives only link
timeouts; nothing here reads a clock or owns a socket: messages go out through `send`,
words through `say` (`companion.run.operator.Say`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import replace
from typing import Any, Final

from companion.mavlink.commands import Command, CommandTracker, arm, set_message_interval, set_mode
from companion.mavlink.encode import heartbeat_message, param_request_read_message
from companion.mavlink.enums import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    SubMode,
    mode_name,
)
from companion.mavlink.link import PeerWatch
from companion.mavlink.messages import (
    COMPANION_COMPONENT_ID,
    MSG_ID_ATTITUDE,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_VFR_HUD,
    CommandAck,
    Heartbeat,
    addressed_to,
    source_of,
)
from companion.run.engage import Level
from companion.run.operator import Say, Send
from companion.settings import EndAction, EndConfig, EndMode, LinkConfig

#: MISSION_CURRENT is asked for at this rate (Hz).
MISSION_CURRENT_RATE_HZ = 1.0
#: MAVLink message id of MISSION_CURRENT.
MSG_ID_MISSION_CURRENT = 42
#: HEARTBEAT.custom_mode stand-in while the autopilot's mode is not known (after a restart).
UNKNOWN_MODE: Final = -1
#: A vehicle clock going back by more than this means the autopilot restarted (s).
RESTART_JUMP_S: Final = 1.0
#: Wall time between two of our HEARTBEATs (s).
HEARTBEAT_PERIOD_S: Final = 1.0
#: The autopilot's vertical speed limits the depth law keeps to (docs/MODEL.md §10): name ->
#: (DepthParams field, metres per the parameter's unit). ArduPilot 4.7 renames WPNAV_SPEED_UP
#: and _DN (cm/s) to WP_SPD_UP and WP_SPD_DN (m/s); an autopilot answers the names it has.
VERTICAL_SPEED_PARAMS: Final = {
    "WPNAV_SPEED_UP": ("speed_up_m_s", 0.01),
    "WPNAV_SPEED_DN": ("speed_down_m_s", 0.01),
    "WP_SPD_UP": ("speed_up_m_s", 1.0),
    "WP_SPD_DN": ("speed_down_m_s", 1.0),
}
#: The autopilot's horizontal waypoint speed (AUTO's), by name -> metres per its unit.
WP_SPEED_PARAMS: Final = {"WPNAV_SPEED": 0.01, "WP_SPD": 1.0}


def speed_param(
    name: str, value: float, *, own_speed_m_s: float
) -> tuple[str | None, float, Level, str] | None:
    """An autopilot speed parameter (`VERTICAL_SPEED_PARAMS`, `WP_SPEED_PARAMS`) as
    (the DepthParams field it sets or None, the speed in m/s, level, the line to say);
    None for another parameter. Pure."""
    unit = {0.01: "cm/s", 1.0: "m/s"}
    horizontal = WP_SPEED_PARAMS.get(name)
    if horizontal is not None:
        if not math.isfinite(value):
            return None
        speed = value * horizontal
        text = (
            f"{name} {value:g} {unit[horizontal]}: AUTO flies at {speed:g} m/s, the companion "
            f"at {own_speed_m_s:g} m/s (SEL_SPEED)"
        )
        return None, speed, Level.INFO, text
    vertical = VERTICAL_SPEED_PARAMS.get(name)
    if vertical is None:
        return None
    field_name, scale = vertical
    if not value > 0.0:
        return None, math.nan, Level.WARNING, f"ignored {name} = {value:g}: not a speed"
    text = f"{name} {value:g} {unit[scale]}: vz limit of the depth law"
    return field_name, value * scale, Level.INFO, text


_END_MODES: Final = {
    EndMode.POSHOLD: SubMode.POSHOLD,
    EndMode.ALT_HOLD: SubMode.ALT_HOLD,
    EndMode.STABILIZE: SubMode.STABILIZE,
    EndMode.MANUAL: SubMode.MANUAL,
    EndMode.SURFACE: SubMode.SURFACE,
}


class VehicleClock:
    """The companion's vehicle clock (module docstring). Pure.

    `t_s` is the latest sample's time: it only grows (`advance`). `convert` maps a
    `time_boot_ms` onto it; a `time_boot_ms` more than `RESTART_JUMP_S` behind the latest
    one seen is a new boot, whose first time continues one sample period (`period_s`) after
    `t_s`. A smaller step back (a reordered datagram) converts without moving the reference.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.t_s = 0.0
        self._offset_s = 0.0
        self._last_boot_ms: int | None = None

    def convert(self, time_boot_ms: int) -> tuple[float, bool]:
        """(the vehicle time of `time_boot_ms`, whether it says the autopilot restarted)."""
        boot_s = time_boot_ms / 1000.0
        last = self._last_boot_ms
        restarted = last is not None and time_boot_ms < last - RESTART_JUMP_S * 1000.0
        if restarted:
            self._offset_s = self.t_s + self.period_s - boot_s
            self._last_boot_ms = time_boot_ms
        elif last is None or time_boot_ms > last:
            self._last_boot_ms = time_boot_ms
        return self._offset_s + boot_s, restarted

    def advance(self, t_s: float) -> None:
        """A sample at `t_s` was used: the clock is at least there."""
        self.t_s = max(self.t_s, t_s)


class Contact(enum.Enum):
    """What an autopilot HEARTBEAT meant (`Connection.on_heartbeat`)."""

    FOUND = "found"  # the first: ask for everything
    BACK = "back"  # after `autopilot_timeout_s` of silence: ask again
    BEAT = "beat"  # one more: its mode and arming are news for the follower


class Connection:
    """The autopilot connection (module docstring)."""

    def __init__(self, config: LinkConfig, *, send: Send, say: Say) -> None:
        self.config = config
        self.send = send
        self.say = say
        self.peer = PeerWatch(config.autopilot_timeout_s)
        self.autopilot: Heartbeat | None = None
        self.commands: CommandTracker | None = None
        self.lost = False
        self.found_wall_s = 0.0
        self._next_beat_s = -math.inf
        self._next_engage_s = -math.inf

    # --- heartbeats ---------------------------------------------------------------------------

    def tick_heartbeat(self, now: float, *, active: bool) -> None:
        """Our HEARTBEAT once per `HEARTBEAT_PERIOD_S` (`active`: steering)."""
        if now >= self._next_beat_s:
            self.send(heartbeat_message(active=active))
            self._next_beat_s = now + HEARTBEAT_PERIOD_S

    def on_heartbeat(self, beat: Heartbeat, now: float) -> Contact | None:
        """Take a HEARTBEAT; None if it is not from the autopilot asked for (or, before it
        is found, one `config` does not accept)."""
        if not beat.is_autopilot:
            return None
        ap = self.autopilot
        if ap is None:
            wanted = self.config
            if wanted.system_id not in (None, beat.system_id):
                return None
            if beat.component_id != wanted.autopilot_component_id:
                return None
            self.autopilot = beat
            self.peer.beat(now)
            self.commands = CommandTracker(
                beat.system_id,
                beat.component_id,
                timeout_s=wanted.command_timeout_s,
                retries=wanted.command_retries,
            )
            self.found_wall_s = now
            self.say(
                Level.INFO,
                f"autopilot {beat.system_id}/{beat.component_id} found: {mode_name(beat.mode)}, "
                f"{'armed' if beat.armed else 'disarmed'}",
                send=False,
            )
            return Contact.FOUND
        if (beat.system_id, beat.component_id) != (ap.system_id, ap.component_id):
            return None
        self.peer.beat(now)
        self.autopilot = beat
        contact = Contact.BEAT
        if self.lost:
            self.lost = False
            self.say(Level.NOTICE, "autopilot heartbeat back: requesting streams and mission")
            contact = Contact.BACK
        if (ap.mode, ap.armed) != (beat.mode, beat.armed):
            self.say(
                Level.INFO,
                f"autopilot {mode_name(beat.mode)}, {'armed' if beat.armed else 'disarmed'}",
                send=False,
            )
        return contact

    def accepts(self, msg: Any, own_system: int) -> bool:
        """A message from the autopilot found, addressed to us (or to everyone)."""
        ap = self.autopilot
        if ap is None or source_of(msg) != (ap.system_id, ap.component_id):
            return False
        return addressed_to(msg, own_system, COMPANION_COMPONENT_ID)

    def watch(self, now: float) -> None:
        """Say once when the autopilot's heartbeats stop for `autopilot_timeout_s`."""
        if not self.peer.alive(now) and not self.lost:
            self.lost = True
            self.say(
                Level.WARNING,
                f"autopilot silent for {self.config.autopilot_timeout_s:g} s",
                send=False,
            )

    def on_restart(self) -> None:
        """The autopilot restarted: its mode and arming are unknown until it beats."""
        if self.autopilot is not None:
            self.autopilot = replace(self.autopilot, mode=UNKNOWN_MODE, armed=False)

    # --- commands -----------------------------------------------------------------------------

    def _tracker(self) -> CommandTracker:
        assert self.commands is not None  # exists from the first heartbeat on
        return self.commands

    def submit(self, command: Command, now: float) -> None:
        """`command` now, or once the command in flight with its id is answered."""
        msg = self._tracker().submit(command, now)
        if msg is not None:
            self.send(msg)

    def submit_once(self, command: Command, now: float) -> None:
        """`command`, unless the same one is still waiting for its ack."""
        if not self._tracker().pending(command):
            self.submit(command, now)

    def poll_commands(self, now: float) -> None:
        """Resend unacknowledged commands; say which ran out of tries."""
        resend, failed = self._tracker().poll(now)
        for msg in resend:
            self.send(msg)
        for outcome in failed:
            self.say(Level.WARNING, f"the autopilot did not answer: {outcome.describe()}")

    def on_command_ack(self, ack: CommandAck) -> None:
        if self.commands is None:
            return
        outcome = self.commands.on_ack(ack)
        if outcome is None:
            return
        if not outcome.accepted:
            self.say(
                Level.WARNING,
                f"the autopilot refused {outcome.describe()}",
                key=outcome.command.label,
            )
            return
        # An accepted mode change or arming is in effect now (ArduPilot acks after acting);
        # the next HEARTBEAT confirms it. Engaging on the ack saves up to a heartbeat period.
        ap = self.autopilot
        command = outcome.command
        if ap is not None and command.command == MAV_CMD_DO_SET_MODE:
            self.autopilot = replace(ap, mode=round(command.params[1]))
        elif ap is not None and command.command == MAV_CMD_COMPONENT_ARM_DISARM:
            self.autopilot = replace(ap, armed=command.params[0] > 0.5)

    # --- requests -----------------------------------------------------------------------------

    def request_streams(self, now: float) -> None:
        """The telemetry the companion steers on, at `telemetry_rate_hz`, and MISSION_CURRENT."""
        rate = self.config.telemetry_rate_hz
        for msg_id, label in (
            (MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
            (MSG_ID_ATTITUDE, "ATTITUDE"),
            (MSG_ID_VFR_HUD, "VFR_HUD"),  # airspeed: the current estimate (docs/MODEL.md §9)
        ):
            self.submit(set_message_interval(msg_id, rate, label), now)
        # MISSION_CURRENT carries mission_id, how a new upload is noticed: do not rely on the
        # port's default stream rates for it (MAVLINK.md: >= 1 Hz).
        self.submit(
            set_message_interval(
                MSG_ID_MISSION_CURRENT, MISSION_CURRENT_RATE_HZ, "MISSION_CURRENT"
            ),
            now,
        )

    def request_position_streams(self, now: float) -> None:
        """LOCAL_POSITION_NED and ATTITUDE again (they came too slowly)."""
        rate = self.config.telemetry_rate_hz
        for msg_id, label in (
            (MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
            (MSG_ID_ATTITUDE, "ATTITUDE"),
        ):
            self.submit(set_message_interval(msg_id, rate, label), now)

    def request_params(self) -> None:
        """The depth law's vertical speed limits and AUTO's speed (`VERTICAL_SPEED_PARAMS`,
        `WP_SPEED_PARAMS`: both generations' names)."""
        ap = self.autopilot
        assert ap is not None
        for name in (*VERTICAL_SPEED_PARAMS, *WP_SPEED_PARAMS):
            self.send(param_request_read_message(ap.system_id, ap.component_id, name))

    def request_engagement(self, now: float, *, retry_s: float) -> None:
        """GUIDED and arming, whichever is missing, at most once per `retry_s`."""
        ap = self.autopilot
        if ap is None or self.commands is None or now < self._next_engage_s:
            return
        self._next_engage_s = now + retry_s
        # Both at once: ArduSub arms in GUIDED, and each request is idempotent.
        wanted = []
        if ap.mode != SubMode.GUIDED:
            wanted.append(set_mode(SubMode.GUIDED))
        if not ap.armed:
            wanted.append(arm(True))
        for command in wanted:
            self.submit_once(command, now)

    def release(self, end: EndConfig, now: float) -> None:
        """At the end of the mission with `end.action: release`: the end mode, disarming."""
        if end.action is not EndAction.RELEASE or self.commands is None:
            return
        if end.mode is not None:
            self.submit(set_mode(_END_MODES[end.mode]), now)
        if end.disarm:
            self.submit(arm(False), now)
