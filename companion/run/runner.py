"""`selos-companion run`: the loop that polls the link and coordinates the companion's parts.

One thread, one socket. Each received LOCAL_POSITION_NED (with the latest ATTITUDE's yaw)
is a navigation sample: the follower answers it and the setpoint goes out at once, before
anything is logged, so the companion streams one setpoint per sample (20 Hz of vehicle
time by default, MAVLINK.md's 10-20 Hz) at any `--speedup`. Between datagrams the loop
wakes at least every `TICK_S` for its timers: heartbeat (1 Hz), command resends, mission
transfer timeouts, the telemetry watchdog, `--engage` requests.

The loop owns the link, the clocks and the order of things; each job is a collaborator's:

| part | job |
|---|---|
| `companion.run.connection` | the autopilot: discovery, heartbeats, loss, commands, vehicle clock |
| `companion.run.autosetup` | the guidance keys left `auto`, from the autopilot's parameters |
| `companion.run.missionsync` | the origin, the mission download and re-download, the plan |
| `companion.run.navigation` | navigation samples, staleness, the stream-rate check |
| `companion.run.supervision` | the current estimate, leg feasibility, the GCS current report |
| `companion.run.linkdelay` | TIMESYNC; how far forward a sample is moved for the link's delay |
| `companion.run.engage` | the follower: which leg, whether to steer, the guidance step (pure) |
| `companion.run.operator` | what is said: stderr, STATUSTEXT, events, status lines |
| `companion.run.runlog` | the MCAP topics and what is written when; `RunStats` |
| `companion.run.pagestate` | the operator's page's document (`companion.run.webpage` serves it) |
| `companion.run.params` | the companion's own parameters (compid 191), validated, kept |

Clock: the guidance's `t_s` is the vehicle's `time_boot_ms`, continued across autopilot
restarts (an offset keeps it increasing, `connection.VehicleClock`), so logs stay
monotonic. Everything that shapes the guidance steps on it: the guidance and its filters,
the current estimate, the turns, the drift and rest waits, the link-delay lead (TIMESYNC
answered on the autopilot's clock, `companion.run.linkdelay`), so a run at `--speedup` X
in lock-step steers as a real-time one (docs/MODEL.md §12). Wall time (`time.monotonic`)
only drives link timeouts (heartbeats, the autopilot's silence, command resends and
`--engage`'s requests, the parameter and origin waits, telemetry staleness) and the
operator's repeat filter and status lines; the loop reads it and hands it to the parts as
`now`.

Recovery:

| situation | detected by | reaction |
|---|---|---|
| telemetry pause | no sample for `stale_after_s` | say so; no setpoints (the autopilot's |
| | (`TelemetryWatchdog`) | timeout stops the vehicle); same path after |
| autopilot silent | no HEARTBEAT for | say so; on return ask again for streams, |
| | `autopilot_timeout_s` (wall) | origin and mission |
| autopilot restart | `time_boot_ms` back by > 1 s | as above; re-engaged, re-planned |
| new mission | MISSION_CURRENT.mission_id | download while steering on the old one, |
| | changes | then follow it |
| pilot takeover | HEARTBEAT: not GUIDED, or | setpoints stop at once; back in GUIDED: |
| | disarmed | resume from where the vehicle is |

Link delay (docs/MODEL.md §12, `companion.run.linkdelay`): the sample the follower steers from
is moved forward by the time from its measurement to its setpoint's arrival, measured with
TIMESYNC on the autopilot's clock (0 until an answer arrives, or with `link.max_lead_s: 0`).

Currents (docs/MODEL.md §9, `companion.run.supervision`): every sample also feeds the current
estimator (with VFR_HUD's airspeed, the speed through the water, when it is fresh); while
a leg is steered the supervisor watches whether it can be made good and applies
`currents.policy`; a change is said once (STATUSTEXT, `/guidance/event`). The estimate
goes to the ground station once a second of vehicle time as NAMED_VALUE_FLOAT `CUR_SPD`,
`CUR_DIR` and, on a leg, `SMG_LEG`, with the mission's progress (`DTG_LEG`, `DTG_MIS`,
`ETA_LEG`, `ETA_MIS`, `XTE`; `companion.core.progress`), computed after the setpoint is sent.

Parameters (docs/MAVLINK.md "Parameters", `companion.run.params`): PARAM_REQUEST_LIST,
PARAM_REQUEST_READ and PARAM_SET addressed to the companion's component (or broadcast) are
answered by the parameter table, from whomever they come; a value set reaches the parts
at once (`_apply_params`: the follower, the current supervisor, the link delay), the law,
crab source and setpoint mode from the next leg. The autopilot's own PARAM_VALUEs (its
WPNAV_SPEED_UP / _DN) are a different thing: they come from compid 1 and go to the depth law.

MCAP topics (ARCHITECTURE.md, plus the companion's own; `companion.run.runlog` says when each
is written): `/run/info`, `/mission/path`, `/guidance/state`, `/guidance/event`,
`/vehicle/pose`, `/vehicle/location`, `/vehicle/nav`, `/companion/setpoint`,
`/companion/event`, `/companion/stats`, `/mavlink/raw`. All log times are the companion's
vehicle clock `t_s` in ns.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, Final

from companion.core.guidance import GuidanceOutput
from companion.core.guidance_params import GuidanceParams
from companion.core.latency import predict
from companion.errors import LinkError
from companion.logs.writer import LogSink
from companion.mavlink.encode import mission_set_current_message, setpoint_message
from companion.mavlink.enums import mode_name
from companion.mavlink.link import Link
from companion.mavlink.messages import (
    Heartbeat,
    LocalPosition,
    PeerMessageError,
    decode_attitude,
    decode_command_ack,
    decode_ekf_position_ok,
    decode_heartbeat,
    decode_local_position,
    decode_mission_current,
    decode_origin,
    decode_param_value,
    decode_timesync,
    decode_vfr_hud_speeds,
)
from companion.run.autosetup import FRAME_CONFIG, AutopilotSetup, Setup
from companion.run.connection import Connection, Contact, VehicleClock, speed_param
from companion.run.engage import Event, Follower, Level, Phase, Step
from companion.run.linkdelay import LinkDelay
from companion.run.missionsync import MissionSync
from companion.run.navigation import Navigation
from companion.run.operator import Operator, Reporter, StatusSink, progress_fields
from companion.run.pagestate import PageFeed
from companion.run.params import NEXT_LEG_GUIDANCE_FIELDS, PARAM_REQUESTS, ParamTable
from companion.run.runlog import RunLog, RunStats
from companion.run.supervision import CurrentWatch
from companion.run.turnsetup import TURN_PARAMS, TurnSetup
from companion.settings import CompanionConfig

#: Longest sleep between two passes of the timers (s, wall).
TICK_S: Final = 0.02


def outgoing_setpoint(step: Step, ap: Heartbeat, time_boot_ms: int, hold_down_m: float) -> Any:
    """The SET_POSITION_TARGET_LOCAL_NED of a step's setpoint, stamped with the sample's
    `time_boot_ms`: a position target (`path`) is at the depth profile's command, else at
    `hold_down_m` (the depth of the engagement); velocity-only otherwise."""
    sp = step.setpoint
    assert sp is not None
    position = None
    if sp.north_m is not None and sp.east_m is not None:
        depth = step.depth
        down = hold_down_m
        if depth is not None and math.isfinite(depth.depth_cmd_m):
            down = depth.depth_cmd_m
        position = (sp.north_m, sp.east_m, down)
    return setpoint_message(
        target_system=ap.system_id,
        target_component=ap.component_id,
        time_boot_ms=time_boot_ms,
        vel_north_m_s=sp.vel_north_m_s,
        vel_east_m_s=sp.vel_east_m_s,
        yaw_rad=sp.yaw_rad,
        vel_down_m_s=sp.vel_down_m_s,
        position_ned_m=position,
    )


def unheard(link: Link, timeout_s: float) -> str:
    """No autopilot heard within `timeout_s`, and the likely reason: frames refused for their
    signature (another key, or none while this side signs), else the usual two."""
    if link.bad_signature_frames:
        why = (
            f"{link.bad_signature_frames} frames signed with another key refused: "
            "is --signing-key the autopilot's?"
        )
    elif link.unsigned_frames:
        why = f"{link.unsigned_frames} unsigned frames refused: is signing set up on the autopilot?"
    else:
        why = "is the autopilot running, and is the URL right?"
    return f"no autopilot heartbeat on {link.url} within {timeout_s:g} s ({why})"


class EkfWatch:
    """EKF_STATUS_REPORT: whether the autopilot's EKF has a position (None: no report yet).
    Without one (`ok` False) the runner takes no sample, so no setpoint, whatever the mode:
    ArduSub keeps GUIDED on a dead-reckoned estimate, then stops LOCAL_POSITION_NED
    (docs/FAULT_DRILLS.md). With one again after more than the autopilot's setpoint
    timeout, the follower re-plans from where the vehicle is. A change is said once."""

    def __init__(self, *, say: Callable[..., None]) -> None:
        self.say = say
        self.position_ok: bool | None = None

    @property
    def ok(self) -> bool:
        return self.position_ok is not False

    def on_status(self, position_ok: bool) -> None:
        was, self.position_ok = self.position_ok, position_ok
        if was is None or was == position_ok:
            return
        if position_ok:
            self.say(Level.NOTICE, "the autopilot's EKF has a position again")
        else:
            text = "the autopilot's EKF has no position (EKF_STATUS_REPORT): setpoints stopped"
            self.say(Level.WARNING, text)


class Runner:
    """The companion process's loop (module docstring). `run()` returns when `should_stop()`
    says so; it raises LinkError if no autopilot answers within `connect_timeout_s`."""

    def __init__(
        self,
        config: CompanionConfig,
        link: Link,
        *,
        auto_engage: bool = False,
        log: LogSink | None = None,
        report: Reporter = lambda line: None,
        status: StatusSink | None = None,
        clock: Callable[[], float] = time.monotonic,
        params: ParamTable | None = None,
        page: PageFeed | None = None,
    ) -> None:
        self.params = ParamTable(config) if params is None else params
        config = self.params.config
        self.config = config
        self.link = link
        self.auto_engage = auto_engage
        self.clock = clock
        self.follower = Follower(
            config.guidance, end_action=config.end.action, depth_params=config.depth.params()
        )
        self.stats = RunStats()
        self.page = page  # the operator's page (companion.run.webpage), if served
        lc = config.link
        self.runlog = (
            None if log is None else RunLog(log, url=link.url, raw_mavlink=config.log.raw_mavlink)
        )
        self.vclock = VehicleClock(1.0 / lc.telemetry_rate_hz)
        send = self._send  # late-bound: whatever `self.link` is when a part sends
        self.operator = Operator(report=report, status=status, send=send, log=self.runlog)
        self.connection = Connection(lc, send=send, say=self._say)
        self.navigation = Navigation(lc, say=self._say)
        self.setup = AutopilotSetup(
            config.guidance, config.from_autopilot, send=send, also_request=TURN_PARAMS
        )
        self.turns = TurnSetup(config.from_autopilot, r_min_m=config.guidance.r_min_m)
        self._heading_cmd_rad: float | None = None  # the last setpoint's, while steering
        self.ekf = EkfWatch(say=self._say)
        self.delay = LinkDelay(lc.max_lead_s, send=send)
        # one current estimate for the guidance's crab angle, the supervisor, the progress
        # and the plans, and the ground station
        self.currents = CurrentWatch(
            config.currents, config.guidance.water_speed_max_m_s, say=self._say, log=self.runlog
        )
        self.missions = MissionSync(
            config.mission,
            self.connection,
            self.follower,
            own_system=lambda: self.link.source_system,
            send=send,
            say=self._say,
            events=self._events,
            currents=self.currents,
        )
        self._last_output: GuidanceOutput | None = None
        self._hold_down_m: float | None = None  # depth at engagement (position setpoints)
        self._phase_reported = self.follower.phase

    @property
    def t_s(self) -> float:
        """The companion's vehicle clock (module docstring)."""
        return self.vclock.t_s

    def run(self, should_stop: Callable[[], bool]) -> RunStats:
        start_wall = time.monotonic()
        start_cpu = time.process_time()
        deadline = self.clock() + self.config.link.connect_timeout_s
        if self.runlog is not None:
            self.runlog.info(self.config, max_speed_m_s=self.currents.max_speed_m_s)
        try:
            while not should_stop():
                self.step(TICK_S)
                if self.connection.autopilot is None and self.clock() >= deadline:
                    raise LinkError(unheard(self.link, self.config.link.connect_timeout_s))
        finally:
            self._flush_raw()
            self.stats.wall_s = time.monotonic() - start_wall
            self.stats.cpu_s = time.process_time() - start_cpu
            self.stats.count_link(self.link)
            if self.runlog is not None:
                self.runlog.stats(self.t_s, self.stats)
        return self.stats

    def step(self, timeout_s: float) -> None:
        """One pass: what arrives within `timeout_s`, then the timers."""
        for msg, t_rx in self.link.poll(timeout_s):
            self._handle(msg, t_rx)
            self._flush_raw()
        self._tick(self.clock())
        self._flush_raw()

    def _handle(self, msg: Any, t_rx: float) -> None:
        kind = msg.get_type()
        now = self.clock()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, now)
            return
        if kind in PARAM_REQUESTS:  # a ground station's, to the companion's own parameters
            self._on_param_request(msg)
            return
        if not self.connection.accepts(msg, self.link.source_system):
            return
        try:
            if kind == "LOCAL_POSITION_NED":
                self._on_position(decode_local_position(msg), t_rx, now)
            elif kind == "ATTITUDE":
                att = decode_attitude(msg)
                self._vehicle_time(att.time_boot_ms, self.clock())
                self.navigation.on_attitude(att)
            elif kind == "VFR_HUD":
                self.navigation.on_vfr_hud(*decode_vfr_hud_speeds(msg), self.t_s)
            elif kind == "MISSION_CURRENT":
                self.missions.on_mission_current(decode_mission_current(msg), now)
            elif kind == "EKF_STATUS_REPORT":
                self.ekf.on_status(decode_ekf_position_ok(msg))
            elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
                self.missions.on_origin(decode_origin(msg))
            elif kind == "COMMAND_ACK":
                self.connection.on_command_ack(decode_command_ack(msg))
            elif kind == "PARAM_VALUE":
                name, value = decode_param_value(msg)
                self._on_param_value(name, value)
                self._set_up(self.setup.on_param(name, value))
            elif kind == "TIMESYNC":
                self.delay.on_timesync(*decode_timesync(msg))
            elif kind.startswith("MISSION_") and self.missions.download is not None:
                self.missions.on_transfer_message(msg, now)
        except PeerMessageError as exc:
            self._say(Level.WARNING, f"ignored a bad {kind} from the autopilot: {exc}", key=kind)

    def _tick(self, now: float) -> None:
        self.connection.tick_heartbeat(now, active=self.follower.phase is Phase.ENGAGED)
        if self.operator.progress_due(now):
            self.operator.progress(self._progress_fields())
        if self.page is not None:
            self.page.tick(self, now)
        if self.connection.autopilot is None:
            return
        self._set_up(self.setup.tick(now))
        self.connection.watch(now)
        self.navigation.watch(now, steering=self.follower.phase is Phase.ENGAGED)
        self.connection.poll_commands(now)
        self.missions.tick(now)
        if self.navigation.rate_too_low(now, self.t_s):
            self.connection.request_position_streams(now)
        if self.auto_engage and self._engagement_wanted():
            self.connection.request_engagement(now, retry_s=self.config.engage.retry_s)

    # --- the autopilot --------------------------------------------------------------------------

    def _on_heartbeat(self, msg: Any, now: float) -> None:
        beat = decode_heartbeat(msg)
        contact = self.connection.on_heartbeat(beat, now)
        if contact is None:
            return
        if contact is Contact.FOUND:
            self.link.set_source_system(beat.system_id)
            self._reconnect(now)
            self._set_up(self.setup.start(beat.system_id, beat.component_id, beat.autopilot, now))
            return
        if contact is Contact.BACK:
            self._reconnect(now)
        self.navigation.on_armed(beat.armed)
        self._events(
            self.follower.on_vehicle(
                guided_and_armed=beat.guided_and_armed, mode=mode_name(beat.mode), armed=beat.armed
            )
        )

    def _reconnect(self, now: float) -> None:
        """Ask for what the companion needs (after discovery, a restart or a lapse)."""
        self.connection.request_streams(now)
        self.missions.request_origin(now)
        self.connection.request_params()
        self.navigation.reset_rate_check(now)
        if self.missions.download is None:
            self.missions.start_download(now)

    def _vehicle_time(self, time_boot_ms: int, now: float) -> float:
        """The companion's clock for a `time_boot_ms`; reacts to an autopilot restart."""
        t_s, restarted = self.vclock.convert(time_boot_ms)
        if restarted:
            self.navigation.reset()
            self.delay.forget()
            self._say(Level.WARNING, "autopilot restarted (its clock went back)", send=False)
            self.ekf.position_ok = None  # a new EKF
            self.connection.on_restart()
            self._events(self.follower.on_restart())
            self.missions.forget()
            self._reconnect(now)
        return t_s

    def _set_up(self, setup: Setup | None) -> None:
        """The guidance keys left `auto`, decided (`companion.run.autosetup`): the follower
        steers with them from its first engagement on, and it is said once."""
        if setup is None:
            return
        self.follower.params = self._steering(self.config)
        self.navigation.airspeed_paired = setup.airspeed.paired
        self.currents.supervisor.estimator.sway = not setup.sideways
        self._say(setup.level, setup.text)
        if (line := self.turns.announce()) is not None:
            self._say(Level.INFO, line)

    def _steering(self, config: CompanionConfig) -> GuidanceParams:
        """The configuration's guidance, its `auto` keys as the setup and the yaw decide them
        (turnsetup); the yaw-sized ones in use are what the read-only SEL_AU_* show."""
        self.params.derived.update(self.turns.in_use(config.guidance))
        return self.turns.apply(self.setup.guidance_for(config.guidance, config.from_autopilot))

    def _retune(self, line: str | None) -> None:
        """The yaw-sized keys changed (`line` says how): the follower steers by them now."""
        if line is not None:
            self.follower.set_params(self._steering(self.config), keep=NEXT_LEG_GUIDANCE_FIELDS)
            self._say(Level.INFO, line)

    def _engagement_wanted(self) -> bool:
        """`--engage`: set up, mission, telemetry, autopilot, origin, the current (or the drift
        of a disarmed vehicle sampled long enough to show it: MODEL.md §13.8) known."""
        return (
            self.setup.result is not None
            and self.follower.wants_engage()
            and not (self.navigation.stale or self.connection.lost or self.missions.origin is None)
            and (self.navigation.drift_known(self.t_s) or self.currents.estimate.valid)
        )

    def _on_param_value(self, name: str, value: float) -> None:
        """The yaw limits and the frame (turnsetup), the speeds (connection.speed_param)."""
        frame_known = FRAME_CONFIG in self.setup.values
        if self.turns.reads(name):
            self._retune(self.turns.on_autopilot_param(name, value, frame_known=frame_known))
            return
        found = speed_param(name, value, own_speed_m_s=self.config.guidance.speed_m_s)
        if found is None:
            return
        field_name, speed_m_s, level, text = found
        if field_name is not None:
            params = self.follower.depth_params
            self.follower.depth_params = replace(params, **{field_name: speed_m_s})
        self._say(level, text, send=level is not Level.INFO, key=name)

    def _on_param_request(self, msg: Any) -> None:
        """A ground station's parameter request (companion.run.params)."""
        reply = self.params.handle(msg, self.link.source_system)
        if reply is None:
            return
        for out in reply.messages:
            self.link.send(out)
        for level, text in reply.said:  # a client's resends of one refused value: said once
            self._say(level, text, key=None if level is Level.INFO else f"param:{text}")
        if reply.changed is not None and reply.config is not None:
            self._apply_params(reply.config)

    def _apply_params(self, config: CompanionConfig) -> None:
        """A parameter changed: every part takes its new values (module docstring)."""
        self.config = config
        self.turns.reconfigure(config.from_autopilot, r_min_m=config.guidance.r_min_m)
        guidance = self._steering(config)
        if not self.follower.set_params(guidance, keep=NEXT_LEG_GUIDANCE_FIELDS):
            self._say(Level.NOTICE, "the new value waits for the next leg (running gains)")
        supervisor = self.currents.supervisor
        supervisor.params = config.currents
        top = config.guidance.water_speed_max_m_s
        supervisor.max_speed_m_s = math.inf if top is None else top
        self.delay.max_lead_s = config.link.max_lead_s

    # --- the guidance step ----------------------------------------------------------------------

    def _on_position(self, pos: LocalPosition, t_rx: float, now: float) -> None:
        """One navigation sample: the follower's step, its setpoint sent at once, then the log."""
        t_s = self._vehicle_time(pos.time_boot_ms, now)
        if not self.navigation.is_new(pos):
            self.stats.dropped_samples += 1  # duplicate or reordered datagram
            return
        self.vclock.advance(t_s)
        sample = self.navigation.sample(pos, t_s, now, clock_t_s=self.t_s)
        if sample is None:
            self.stats.dropped_samples += 1
            return
        if not self.ekf.ok:  # dead-reckoned: no sample (back from a gap, re-planned: engage)
            return
        est = self.currents.observe(sample)
        ap = self.connection.autopilot
        att = self.navigation.attitude
        assert ap is not None and att is not None
        # steer from where the vehicle will be when the setpoint takes effect (the link's
        # delay, companion.run.linkdelay); estimate, supervise and log what was measured
        lead_s = self.delay.lead_s()
        step = self.follower.on_sample(
            predict(sample, att.yaw_rate_rad_s, lead_s),
            guided_and_armed=ap.guided_and_armed and self.setup.result is not None,
            current_ned_m_s=(est.north_m_s, est.east_m_s) if est.valid else None,
            depth_m=pos.down_m,
        )
        step, supervision = self.currents.supervise(sample, step, self.follower)
        # the vehicle's own turns against the heading it was last told (turnsetup)
        self._retune(
            self.turns.observe(t_s, sample.yaw_rad, att.yaw_rate_rad_s, self._heading_cmd_rad)
        )
        steering = step.setpoint is not None and self.follower.phase is Phase.ENGAGED
        self._heading_cmd_rad = step.setpoint.yaw_rad if steering and step.setpoint else None
        if step.route is not None or self._hold_down_m is None:
            # A position setpoint (`path`) holds the depth of the engagement, as vz = 0
            # does, unless the mission has depths: then it is the profile's depth here.
            self._hold_down_m = pos.down_m
        latency_ms = None
        if step.setpoint is not None:
            self.link.send(outgoing_setpoint(step, ap, pos.time_boot_ms, self._hold_down_m))
            latency_s = time.perf_counter() - t_rx
            latency_ms = 1e3 * latency_s
            self.stats.setpoint_sent(latency_s, lead_s)
        self.delay.after_sample(pos.time_boot_ms)  # right behind the setpoint (linkdelay)
        if step.target_seq is not None:
            self.link.send(
                mission_set_current_message(ap.system_id, ap.component_id, step.target_seq)
            )
        if step.output is not None:
            self._last_output = step.output
        self.currents.update_progress(self.follower)  # after the setpoint: off its way
        if self.runlog is not None:
            self.runlog.sample(
                t_s=t_s,
                time_boot_ms=pos.time_boot_ms,
                down_m=pos.down_m,
                sample=sample,
                origin=self.missions.origin,
                law=self.follower.running_params.law.value,
                out=step.output,
                route=step.route,
                supervision=supervision,
                depth=step.depth,
                yaw_rate_rad_s=att.yaw_rate_rad_s,
                lead_s=lead_s,
                progress=self.currents.progress,
            )
            if step.setpoint is not None and latency_ms is not None:
                self.runlog.setpoint(t_s, step.setpoint, latency_ms, 1e3 * lead_s)
        self._events(list(step.events))
        for msg in self.currents.report(t_s, pos.time_boot_ms, supervision):
            self.link.send(msg)
        if self.page is not None:
            self.page.on_sample(sample, step.output, pos.down_m)

    # --- output -----------------------------------------------------------------------------------

    def _send(self, msg: Any) -> None:
        self.link.send(msg)

    def _events(self, events: list[Event]) -> None:
        for event in events:
            self._say(event.level, event.text)
        phase = self.follower.phase
        if phase is not self._phase_reported:
            self._phase_reported = phase
            if phase is Phase.COMPLETE:
                self.connection.release(self.config.end, self.clock())
            if self.operator.status is not None:
                self.operator.progress(self._progress_fields())

    def _say(self, level: Level, text: str, *, send: bool = True, key: str | None = None) -> None:
        """Report an event on stderr, in the log and (unless `send` is False) as STATUSTEXT;
        with a `key`, at most once per REPEAT_S (companion.run.operator)."""
        self.operator.say(
            level,
            text,
            now_s=self.clock(),
            t_s=self.t_s,
            phase=self.follower.phase,
            to_autopilot=send and self.connection.autopilot is not None,
            fields=self._progress_fields,
            key=key,
        )

    def _progress_fields(self) -> dict[str, Any]:
        return progress_fields(
            t_s=self.t_s,
            follower=self.follower,
            last_output=self._last_output,
            stale=self.navigation.stale,
            progress=self.currents.progress,
        )

    # --- log --------------------------------------------------------------------------------------

    def log_raw(self, frame: bytes, direction: str) -> None:
        """`Link` raw sink: every frame on `/mavlink/raw`, written by `_flush_raw` (a
        setpoint's frame is sent before its log record is)."""
        if self.runlog is not None:
            self.runlog.raw(self.t_s, frame, direction)

    def _flush_raw(self) -> None:
        if self.runlog is not None:
            self.runlog.flush_raw()
