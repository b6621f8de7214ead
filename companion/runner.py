"""`selos-companion run`: the loop around the link, the mission client and the follower.

One thread, one socket. Each received LOCAL_POSITION_NED (with the latest ATTITUDE's yaw)
is a navigation sample: the follower answers it and the setpoint goes out at once, before
anything is logged, so the companion streams one setpoint per sample (20 Hz of vehicle
time by default, MAVLINK.md's 10-20 Hz) at any `--speedup`. Between datagrams the loop
wakes at least every `TICK_S` for its timers: heartbeat (1 Hz), command resends, mission
transfer timeouts, the telemetry watchdog, `--engage` requests.

Clock: the guidance's `t_s` is the vehicle's `time_boot_ms`, continued across autopilot
restarts (an offset keeps it increasing), so logs stay monotonic. Wall time
(`time.monotonic`) only drives link timeouts.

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

Currents (docs/MODEL.md §9): every sample also feeds the current estimator (with
VFR_HUD's airspeed, the speed through the water, when it is fresh); while a leg is
steered the supervisor watches whether it can be made good and applies
`currents.policy`; a change is said once (STATUSTEXT, `/guidance/event`). The estimate
goes to the ground station once a second of vehicle time as NAMED_VALUE_FLOAT `CUR_SPD`
(m/s), `CUR_DIR` (deg, towards, clockwise from north) and, on a leg, `SMG_LEG` (m/s).

MCAP topics (ARCHITECTURE.md, plus the companion's own): `/run/info`, `/mission/path`
(each route planned, log time = when), `/guidance/state`, `/guidance/event`, `/vehicle/pose`,
`/vehicle/location`, `/vehicle/nav` (the sample), `/companion/setpoint` (what was sent and
its latency), `/companion/event`, `/companion/stats`, `/mavlink/raw` (every frame both ways).
All log times are the companion's vehicle clock `t_s` in ns.
"""

from __future__ import annotations

import math
import statistics
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Final

from companion.core.depth import DepthOutput
from companion.core.feasibility import CurrentSupervisor, Supervision
from companion.core.guidance import GuidanceOutput, NavSample
from companion.engage import (
    EndAction,
    Event,
    Follower,
    Level,
    MissionPlan,
    Phase,
    Route,
    Step,
)
from companion.errors import LinkError, MissionError
from companion.geodesy import geodetic_from_ned
from companion.link import (
    COMPANION_COMPONENT_ID,
    MSG_ID_ATTITUDE,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    MSG_ID_HOME_POSITION,
    MSG_ID_LOCAL_POSITION_NED,
    MSG_ID_VFR_HUD,
    Attitude,
    CommandTracker,
    GeoOrigin,
    Heartbeat,
    Link,
    PeerMessageError,
    PeerWatch,
    Severity,
    SubMode,
    TelemetryWatchdog,
    addressed_to,
    arm,
    decode_attitude,
    decode_command_ack,
    decode_heartbeat,
    decode_local_position,
    decode_mission_current,
    decode_origin,
    decode_param_value,
    decode_vfr_hud_speeds,
    heartbeat_message,
    mission_set_current_message,
    mode_name,
    named_value_float_message,
    param_request_read_message,
    request_message,
    set_message_interval,
    set_mode,
    setpoint_message,
    source_of,
    statustext_messages,
)
from companion.mavenums import MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_DO_SET_MODE
from companion.mcaplog import (
    LogWriter,
    guidance_event_message,
    guidance_message,
    location_message,
    path_message,
    pose_message,
)
from companion.mission import Mission
from companion.mission_client import MissionDownload
from companion.settings import CompanionConfig, EndMode

#: Latencies kept for the statistics: the last 100,000 setpoints (83 min at 20 Hz).
LATENCY_WINDOW = 100_000
#: MISSION_CURRENT is asked for at this rate (Hz).
MISSION_CURRENT_RATE_HZ = 1.0
#: MAVLink message id of MISSION_CURRENT.
MSG_ID_MISSION_CURRENT = 42
#: MISSION_CURRENT.total when the autopilot has no mission (MAVLink: UINT16_MAX).
NO_MISSION_TOTAL = 0xFFFF

#: HEARTBEAT.custom_mode stand-in while the autopilot's mode is not known (after a restart).
UNKNOWN_MODE: Final = -1
#: Longest sleep between two passes of the timers (s, wall).
TICK_S: Final = 0.02
#: A vehicle clock going back by more than this means the autopilot restarted (s).
RESTART_JUMP_S: Final = 1.0
#: Wall time between two requests of the origin / home (s).
ORIGIN_RETRY_S: Final = 1.0
#: Wall time before a failed mission download is tried again: first, and at most (s). The
#: autopilot denies a download while another client uploads, which takes a few round trips.
DOWNLOAD_RETRY_FIRST_S: Final = 0.05
DOWNLOAD_RETRY_MAX_S: Final = 2.0
#: Wall time between two checks that telemetry arrives at the rate asked for (s).
RATE_CHECK_S: Final = 2.0
#: Same message from the same cause at most this often on stderr / STATUSTEXT (s, wall).
REPEAT_S: Final = 5.0
#: The autopilot's vertical speed limits (cm/s) the depth law keeps to (docs/MODEL.md §10).
VERTICAL_SPEED_PARAMS: Final = {
    "WPNAV_SPEED_UP": "speed_up_m_s",
    "WPNAV_SPEED_DN": "speed_down_m_s",
}
#: Wall interval of the progress report (s).
PROGRESS_S: Final = 0.25
#: Vehicle-time interval of the current estimate's NAMED_VALUE_FLOATs (s).
CURRENT_REPORT_S: Final = 1.0
#: VFR_HUD's groundspeed must be within this of the sample's ground speed for its airspeed
#: to be paired with the sample (m/s; sensor noise is ~0.03, a tick's acceleration ~0.05).
WATER_MATCH_M_S: Final = 0.1
NS_PER_S: Final = 1_000_000_000

_SEVERITY: Final = {
    Level.ERROR: Severity.ERROR,
    Level.WARNING: Severity.WARNING,
    Level.NOTICE: Severity.NOTICE,
    Level.INFO: Severity.INFO,
}
_END_MODES: Final = {
    EndMode.POSHOLD: SubMode.POSHOLD,
    EndMode.ALT_HOLD: SubMode.ALT_HOLD,
    EndMode.STABILIZE: SubMode.STABILIZE,
    EndMode.MANUAL: SubMode.MANUAL,
    EndMode.SURFACE: SubMode.SURFACE,
}


def _schema(title: str, fields: dict[str, tuple[str, str]]) -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {k: {"type": t, "description": d} for k, (t, d) in fields.items()},
        "required": list(fields),
    }


#: The companion's own topics (JSON Schemas; Foxglove-readable scalars only).
COMPANION_TOPICS: Final[dict[str, tuple[str, dict[str, Any]]]] = {
    "/vehicle/nav": (
        "selos.NavSample",
        _schema(
            "selos.NavSample",
            {
                "t_s": ("number", "vehicle time [s]"),
                "time_boot_ms": ("integer", "autopilot time since boot [ms]"),
                "north_m": ("number", "LOCAL_POSITION_NED x [m]"),
                "east_m": ("number", "LOCAL_POSITION_NED y [m]"),
                "down_m": ("number", "LOCAL_POSITION_NED z [m]"),
                "yaw_rad": ("number", "ATTITUDE yaw, from north clockwise [rad]"),
                "vel_north_m_s": ("number", "ground velocity north [m/s]"),
                "vel_east_m_s": ("number", "ground velocity east [m/s]"),
                "water_speed_m_s": (
                    "number",
                    "VFR_HUD airspeed used for the current estimate [m/s]; null: none fresh",
                ),
            },
        ),
    ),
    "/companion/setpoint": (
        "selos.Setpoint",
        _schema(
            "selos.Setpoint",
            {
                "t_s": ("number", "vehicle time of the sample answered [s]"),
                "vel_north_m_s": ("number", "commanded ground velocity north [m/s]"),
                "vel_east_m_s": ("number", "commanded ground velocity east [m/s]"),
                "yaw_rad": ("number", "commanded heading [rad]"),
                "vel_down_m_s": ("number", "commanded vertical velocity, down positive [m/s]"),
                "latency_ms": ("number", "receipt of the sample to send of the setpoint [ms]"),
            },
        ),
    ),
    "/companion/event": (
        "selos.Event",
        _schema(
            "selos.Event",
            {
                "t_s": ("number", "vehicle time [s]"),
                "level": ("string", "error, warning, notice or info"),
                "phase": ("string", "the follower's phase after the event"),
                "text": ("string", "what happened"),
            },
        ),
    ),
    "/companion/stats": (
        "selos.CompanionStats",
        _schema(
            "selos.CompanionStats",
            {
                "setpoints": ("integer", "setpoints sent"),
                "latency_median_ms": ("number", "median sample-to-setpoint latency [ms]"),
                "latency_p99_ms": ("number", "99th percentile of the latency [ms]"),
                "cpu_percent": ("number", "CPU time over wall time, % of one core"),
                "wall_s": ("number", "run length [s]"),
                "bad_frames": ("integer", "frames that failed to parse"),
                "unsigned_frames": ("integer", "frames refused: no signature (signing on)"),
                "bad_signature_frames": (
                    "integer",
                    "frames refused: another key or a replayed timestamp (signing on)",
                ),
            },
        ),
    ),
}


@dataclass(slots=True)
class RunStats:
    """What the run measured about itself (the closing summary)."""

    setpoints: int = 0
    #: the most recent setpoints' latencies (bounded: a long dive must not grow memory)
    latencies_s: deque[float] = field(default_factory=lambda: deque(maxlen=LATENCY_WINDOW))
    cpu_s: float = 0.0
    wall_s: float = 0.0
    bad_frames: int = 0
    dropped_samples: int = 0
    signed: bool = False
    unsigned_frames: int = 0
    bad_signature_frames: int = 0

    @property
    def latency_median_ms(self) -> float | None:
        return 1e3 * statistics.median(self.latencies_s) if self.latencies_s else None

    @property
    def latency_p99_ms(self) -> float | None:
        if not self.latencies_s:
            return None
        ordered = sorted(self.latencies_s)
        return 1e3 * ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]

    @property
    def cpu_percent(self) -> float | None:
        return 100.0 * self.cpu_s / self.wall_s if self.wall_s > 0 else None

    def summary(self) -> str:
        med, p99, cpu = self.latency_median_ms, self.latency_p99_ms, self.cpu_percent
        parts = [f"{self.setpoints} setpoints"]
        if med is not None and p99 is not None:
            parts.append(f"latency median {med:.3f} ms, p99 {p99:.3f} ms")
        if cpu is not None:
            parts.append(f"CPU {cpu:.1f} % of one core over {self.wall_s:.1f} s")
        if self.signed:
            refused = self.unsigned_frames + self.bad_signature_frames
            parts.append(
                f"signing: {refused} frames refused ({self.unsigned_frames} unsigned, "
                f"{self.bad_signature_frames} bad signature)"
            )
        return "; ".join(parts)


Reporter = Callable[[str], None]
StatusSink = Callable[[dict[str, Any]], None]


class Runner:
    """The companion process's loop (module docstring). `run()` returns when `should_stop()`
    says so; it raises LinkError if no autopilot answers within `connect_timeout_s`."""

    def __init__(
        self,
        config: CompanionConfig,
        link: Link,
        *,
        auto_engage: bool = False,
        log: LogWriter | None = None,
        report: Reporter = lambda line: None,
        status: StatusSink | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.link = link
        self.auto_engage = auto_engage
        self.log = log
        self.report = report
        self.status = status
        self.clock = clock
        self.law = config.guidance.law.value
        self.follower = Follower(config.guidance, end_action=config.end.action)
        lc = config.link
        self.watchdog = TelemetryWatchdog(lc.stale_after_s)
        self.peer = PeerWatch(lc.autopilot_timeout_s)
        self.stats = RunStats()
        self.autopilot: Heartbeat | None = None
        self.commands: CommandTracker | None = None
        self.attitude: Attitude | None = None
        self.origin: GeoOrigin | None = None
        self.home: GeoOrigin | None = None
        self.mission: Mission | None = None
        self.mission_id: int | None = None  # id of `mission` (None: none downloaded)
        self.mission_id_seen = 0  # latest MISSION_CURRENT.mission_id
        self.download: MissionDownload | None = None
        self.t_s = 0.0  # companion's vehicle clock (module docstring)
        self._clock_offset_s = 0.0
        self._last_boot_ms: int | None = None
        self._last_position_ms: int | None = None
        self._stale = False
        self._lost = False
        self._found_wall_s = 0.0
        self._origin_asked_s = -math.inf
        self._download_after_s: float | None = None
        self._next_beat_s = -math.inf
        self._next_engage_s = -math.inf
        self._next_rate_check_s = math.inf
        self._next_progress_s = -math.inf
        self._samples_since_check = 0
        self._t_at_check_s: float | None = None
        self._last_said: dict[str, float] = {}
        self._statustext_id = 0  # id of the last chunked STATUSTEXT (MAVLink 2)
        self._last_output: GuidanceOutput | None = None
        self._hold_down_m: float | None = None  # depth at engagement (position setpoints)
        self._id_at_download = 0
        self._download_srtt_s: float | None = None
        self._raw: list[tuple[int, bytes, str]] = []
        self._download_backoff_s = DOWNLOAD_RETRY_FIRST_S
        self._phase_reported = self.follower.phase
        # one current estimate for the guidance's crab angle, the supervisor and the GCS
        max_speed = config.guidance.water_speed_max_m_s
        self.currents = CurrentSupervisor(
            config.currents, math.inf if max_speed is None else max_speed
        )
        #: latest VFR_HUD airspeed and groundspeed (m/s), and the companion's vehicle time it
        #: arrived at
        self._water_speed: tuple[float, float, float] | None = None  # air, ground, t_s
        self._next_current_report_s = -math.inf
        if log is not None:
            for topic, (name, schema) in COMPANION_TOPICS.items():
                log.register(topic, name, schema)

    # --- the loop -----------------------------------------------------------------------------

    def run(self, should_stop: Callable[[], bool]) -> RunStats:
        start_wall = time.monotonic()
        start_cpu = time.process_time()
        deadline = self.clock() + self.config.link.connect_timeout_s
        self._write_info()
        try:
            while not should_stop():
                self.step(TICK_S)
                if self.autopilot is None and self.clock() >= deadline:
                    raise LinkError(
                        f"no autopilot heartbeat on {self.link.url} within "
                        f"{self.config.link.connect_timeout_s:g} s (is the autopilot running, "
                        "and is the URL right?)"
                    )
        finally:
            self._flush_raw()
            self.stats.wall_s = time.monotonic() - start_wall
            self.stats.cpu_s = time.process_time() - start_cpu
            self.stats.bad_frames = self.link.bad_frames
            self.stats.signed = self.link.signed
            self.stats.unsigned_frames = self.link.unsigned_frames
            self.stats.bad_signature_frames = self.link.bad_signature_frames
            self._write_stats()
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
            self._on_heartbeat(decode_heartbeat(msg), now)
            return
        ap = self.autopilot
        if ap is None or source_of(msg) != (ap.system_id, ap.component_id):
            return
        if not addressed_to(msg, self.link.source_system, COMPANION_COMPONENT_ID):
            return
        try:
            if kind == "LOCAL_POSITION_NED":
                self._on_position(msg, t_rx, now)
            elif kind == "ATTITUDE":
                self._on_attitude(decode_attitude(msg))
            elif kind == "VFR_HUD":
                self._water_speed = (*decode_vfr_hud_speeds(msg), self.t_s)
            elif kind == "MISSION_CURRENT":
                current = decode_mission_current(msg)
                self._on_mission_current(
                    current.mission_id, now, cleared=current.total == NO_MISSION_TOTAL
                )
            elif kind in ("GPS_GLOBAL_ORIGIN", "HOME_POSITION"):
                self._on_origin(decode_origin(msg), now)
            elif kind == "COMMAND_ACK":
                self._on_command_ack(msg)
            elif kind == "PARAM_VALUE":
                self._on_param_value(*decode_param_value(msg))
            elif kind.startswith("MISSION_") and self.download is not None:
                self._send_all(self.download.handle(msg, now))
                if self.download.done:
                    self._download_finished(now)
        except PeerMessageError as exc:
            self._say(Level.WARNING, f"ignored a bad {kind} from the autopilot: {exc}", key=kind)

    def _tick(self, now: float) -> None:
        if now >= self._next_beat_s:
            self.link.send(heartbeat_message(active=self.follower.phase is Phase.ENGAGED))
            self._next_beat_s = now + 1.0
        if self.status is not None and now >= self._next_progress_s:
            self._next_progress_s = now + PROGRESS_S
            self._progress()
        if self.autopilot is None:
            return
        self._watch(now)
        assert self.commands is not None
        resend, failed = self.commands.poll(now)
        self._send_all(resend)
        for outcome in failed:
            self._say(Level.WARNING, f"the autopilot did not answer: {outcome.describe()}")
        if self.download is not None:
            self._send_all(self.download.poll(now))
            if self.download.done:
                self._download_finished(now)
        elif self._download_after_s is not None and now >= self._download_after_s:
            self._start_download(now)
        if self.origin is None and now - self._origin_asked_s >= ORIGIN_RETRY_S:
            self._request_origin(now)
        waited = now - self._found_wall_s >= self.config.mission.origin_wait_s
        if self.origin is None and waited:
            if self.home is not None:
                self._say(
                    Level.WARNING,
                    "no GPS_GLOBAL_ORIGIN: using HOME_POSITION as the origin of local NED",
                )
                self.origin = self.home
                self._apply_mission()
            else:
                self._say(
                    Level.WARNING,
                    "no GPS_GLOBAL_ORIGIN or HOME_POSITION yet: the mission cannot be placed",
                    key="origin",
                )
        if now >= self._next_rate_check_s:
            self._check_rates(now)
        if self.auto_engage:
            self._engage_requests(now)

    # --- autopilot discovery and health --------------------------------------------------------

    def _on_heartbeat(self, beat: Heartbeat, now: float) -> None:
        if not beat.is_autopilot:
            return
        ap = self.autopilot
        if ap is None:
            wanted = self.config.link
            if wanted.system_id not in (None, beat.system_id):
                return
            if beat.component_id != wanted.autopilot_component_id:
                return
            self.autopilot = beat
            self.peer.beat(now)
            self._found(beat, now)
            return
        if (beat.system_id, beat.component_id) != (ap.system_id, ap.component_id):
            return
        self.peer.beat(now)
        self.autopilot = beat
        if self._lost:
            self._lost = False
            self._say(Level.NOTICE, "autopilot heartbeat back: requesting streams and mission")
            self._reconnect(now)
        if (ap.mode, ap.armed) != (beat.mode, beat.armed):
            self._say(
                Level.INFO,
                f"autopilot {mode_name(beat.mode)}, {'armed' if beat.armed else 'disarmed'}",
                send=False,
            )
        self._events(
            self.follower.on_vehicle(
                guided_and_armed=beat.guided_and_armed, mode=mode_name(beat.mode), armed=beat.armed
            )
        )

    def _found(self, beat: Heartbeat, now: float) -> None:
        self.link.set_source_system(beat.system_id)
        lc = self.config.link
        self.commands = CommandTracker(
            beat.system_id,
            beat.component_id,
            timeout_s=lc.command_timeout_s,
            retries=lc.command_retries,
        )
        self._found_wall_s = now
        self._say(
            Level.INFO,
            f"autopilot {beat.system_id}/{beat.component_id} found: {mode_name(beat.mode)}, "
            f"{'armed' if beat.armed else 'disarmed'}",
            send=False,
        )
        self._reconnect(now)

    def _reconnect(self, now: float) -> None:
        """Ask for what the companion needs (after discovery, a restart or a lapse)."""
        assert self.commands is not None
        rate = self.config.link.telemetry_rate_hz
        for msg_id, label in (
            (MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
            (MSG_ID_ATTITUDE, "ATTITUDE"),
            (MSG_ID_VFR_HUD, "VFR_HUD"),  # airspeed: the current estimate (docs/MODEL.md §9)
        ):
            self.link.send(self.commands.submit(set_message_interval(msg_id, rate, label), now))
        # MISSION_CURRENT carries mission_id, how a new upload is noticed: do not rely on the
        # port's default stream rates for it (MAVLINK.md: >= 1 Hz).
        self.link.send(
            self.commands.submit(
                set_message_interval(
                    MSG_ID_MISSION_CURRENT, MISSION_CURRENT_RATE_HZ, "MISSION_CURRENT"
                ),
                now,
            )
        )
        self._request_origin(now)
        ap = self.autopilot
        assert ap is not None
        for name in VERTICAL_SPEED_PARAMS:
            self.link.send(param_request_read_message(ap.system_id, ap.component_id, name))
        self._next_rate_check_s = now + RATE_CHECK_S
        self._samples_since_check = 0
        self._t_at_check_s = None
        if self.download is None:
            self._start_download(now)

    def _request_origin(self, now: float) -> None:
        assert self.commands is not None
        self._origin_asked_s = now
        for msg_id, label in (
            (MSG_ID_GPS_GLOBAL_ORIGIN, "GPS_GLOBAL_ORIGIN"),
            (MSG_ID_HOME_POSITION, "HOME_POSITION"),
        ):
            command = request_message(msg_id, label)
            if not self.commands.pending(command):
                self.link.send(self.commands.submit(command, now))

    def _watch(self, now: float) -> None:
        if not self.peer.alive(now) and not self._lost:
            self._lost = True
            self._say(
                Level.WARNING,
                f"autopilot silent for {self.config.link.autopilot_timeout_s:g} s",
                send=False,
            )
        if (
            not self._stale
            and self.watchdog.last_wall_s() is not None
            and not self.watchdog.fresh(now)
        ):
            self._stale = True
            steering = self.follower.phase is Phase.ENGAGED
            self._say(
                Level.WARNING if steering else Level.INFO,
                "telemetry stale: no setpoints until it returns"
                + (" (the autopilot's timeout stops the vehicle)" if steering else ""),
            )

    def _check_rates(self, now: float) -> None:
        """Ask again for the streams if samples come at under half the rate asked for
        (an autopilot that restarted without us noticing, a lost request)."""
        self._next_rate_check_s = now + RATE_CHECK_S
        wanted = self.config.link.telemetry_rate_hz
        t0 = self._t_at_check_s
        count = self._samples_since_check
        self._samples_since_check = 0
        self._t_at_check_s = self.t_s
        if t0 is None or self.t_s - t0 <= 0.0 or self._stale:
            return
        observed = count / (self.t_s - t0)
        if observed < 0.5 * wanted:
            self._say(
                Level.WARNING,
                f"LOCAL_POSITION_NED at {observed:.1f} Hz, asked for {wanted:g} Hz: asking again",
                key="rate",
            )
            assert self.commands is not None
            for msg_id, label in (
                (MSG_ID_LOCAL_POSITION_NED, "LOCAL_POSITION_NED"),
                (MSG_ID_ATTITUDE, "ATTITUDE"),
            ):
                self.link.send(
                    self.commands.submit(set_message_interval(msg_id, wanted, label), now)
                )

    def _on_param_value(self, name: str, value: float) -> None:
        """WPNAV_SPEED_UP / WPNAV_SPEED_DN (cm/s): the depth law's vertical speed limits."""
        field_name = VERTICAL_SPEED_PARAMS.get(name)
        if field_name is None:
            return
        if not value > 0.0:
            self._say(Level.WARNING, f"ignored {name} = {value:g}: not a speed", key=name)
            return
        params = self.follower.depth_params
        self.follower.depth_params = replace(params, **{field_name: value / 100.0})
        self._say(
            Level.INFO, f"{name} {value:g} cm/s: vz limit of the depth law", send=False, key=name
        )

    # --- telemetry --------------------------------------------------------------------------------

    def _vehicle_time(self, time_boot_ms: int, now: float) -> float:
        """The companion's clock for a `time_boot_ms`; notices autopilot restarts."""
        boot_s = time_boot_ms / 1000.0
        last = self._last_boot_ms
        if last is not None and time_boot_ms < last - RESTART_JUMP_S * 1000.0:
            period = 1.0 / self.config.link.telemetry_rate_hz
            self._clock_offset_s = self.t_s + period - boot_s
            self._last_boot_ms = time_boot_ms
            self._last_position_ms = None
            self.attitude = None
            self._water_speed = None
            self.watchdog.reset()
            self._say(Level.WARNING, "autopilot restarted (its clock went back)", send=False)
            if self.autopilot is not None:  # its mode and arming: unknown until it beats
                self.autopilot = replace(self.autopilot, mode=UNKNOWN_MODE, armed=False)
            self._events(self.follower.on_restart())
            self.mission_id = None
            self.mission = None
            self.origin = None  # the new boot's EKF origin may differ: wait for it
            self.download = None  # its answers would come from the old boot's mission
            self._reconnect(now)
        elif last is None or time_boot_ms > last:
            self._last_boot_ms = time_boot_ms
        return self._clock_offset_s + boot_s

    def _on_attitude(self, att: Attitude) -> None:
        self._vehicle_time(att.time_boot_ms, self.clock())
        self.attitude = att

    def _on_position(self, msg: Any, t_rx: float, now: float) -> None:
        pos = decode_local_position(msg)
        t_s = self._vehicle_time(pos.time_boot_ms, now)
        if self._last_position_ms is not None and pos.time_boot_ms <= self._last_position_ms:
            self.stats.dropped_samples += 1  # duplicate or reordered datagram
            return
        self._last_position_ms = pos.time_boot_ms
        self.t_s = max(self.t_s, t_s)
        self._samples_since_check += 1
        gap = self.watchdog.sample(t_s, now)
        if self._stale:
            self._stale = False
            self._say(Level.NOTICE, "telemetry back" + (f" after {gap:.1f} s" if gap else ""))
        elif gap is not None:  # a lapse too short in wall time to be called stale
            self._say(Level.INFO, f"telemetry gap of {gap:.1f} s", send=False, key="gap")
        att = self.attitude
        max_age_ms = 1000.0 * self.config.link.stale_after_s
        if att is None or abs(pos.time_boot_ms - att.time_boot_ms) > max_age_ms:
            self.stats.dropped_samples += 1
            return
        sample = NavSample(
            t_s=t_s,
            north_m=pos.north_m,
            east_m=pos.east_m,
            yaw_rad=att.yaw_rad,
            vel_north_m_s=pos.vel_north_m_s,
            vel_east_m_s=pos.vel_east_m_s,
            water_speed_m_s=self._paired_water_speed(pos.vel_north_m_s, pos.vel_east_m_s),
        )
        est = self.currents.observe(
            t_s, sample.yaw_rad, sample.vel_north_m_s, sample.vel_east_m_s, sample.water_speed_m_s
        )
        ap = self.autopilot
        assert ap is not None
        step = self.follower.on_sample(
            sample,
            guided_and_armed=ap.guided_and_armed,
            current_ned_m_s=(est.north_m_s, est.east_m_s) if est.valid else None,
            depth_m=pos.down_m,
        )
        step, supervision = self._supervise(sample, step)
        if step.route is not None or self._hold_down_m is None:
            # A position setpoint (`path`) holds the depth of the engagement, as vz = 0
            # does, unless the mission has depths: then it is the profile's depth here.
            self._hold_down_m = pos.down_m
        latency_ms = None
        if step.setpoint is not None:
            sp = step.setpoint
            position = None
            if sp.north_m is not None and sp.east_m is not None:
                depth = step.depth
                down = self._hold_down_m
                if depth is not None and math.isfinite(depth.depth_cmd_m):
                    down = depth.depth_cmd_m
                position = (sp.north_m, sp.east_m, down)
            self.link.send(
                setpoint_message(
                    target_system=ap.system_id,
                    target_component=ap.component_id,
                    time_boot_ms=pos.time_boot_ms,
                    vel_north_m_s=sp.vel_north_m_s,
                    vel_east_m_s=sp.vel_east_m_s,
                    yaw_rad=sp.yaw_rad,
                    vel_down_m_s=sp.vel_down_m_s,
                    position_ned_m=position,
                )
            )
            latency_s = time.perf_counter() - t_rx
            latency_ms = 1e3 * latency_s
            self.stats.setpoints += 1
            self.stats.latencies_s.append(latency_s)
        if step.target_seq is not None:
            self.link.send(
                mission_set_current_message(ap.system_id, ap.component_id, step.target_seq)
            )
        if step.output is not None:
            self._last_output = step.output
        self._log_sample(
            t_s,
            pos.time_boot_ms,
            pos.down_m,
            sample,
            step.output,
            step.route,
            supervision,
            step.depth,
        )
        if step.setpoint is not None and self.log is not None and latency_ms is not None:
            self.log.write(
                "/companion/setpoint",
                self._ns(t_s),
                {
                    "t_s": t_s,
                    "vel_north_m_s": step.setpoint.vel_north_m_s,
                    "vel_east_m_s": step.setpoint.vel_east_m_s,
                    "yaw_rad": step.setpoint.yaw_rad,
                    "vel_down_m_s": step.setpoint.vel_down_m_s,
                    "latency_ms": latency_ms,
                },
            )
        self._events(list(step.events))
        self._current_report(t_s, pos.time_boot_ms, supervision)

    # --- currents ---------------------------------------------------------------------------------

    def _paired_water_speed(self, vel_north_m_s: float, vel_east_m_s: float) -> float | None:
        """The latest VFR_HUD airspeed (the speed through the water) for this sample, or None.

        VFR_HUD has no timestamp: its airspeed is used while fresh, and only when its
        groundspeed is this sample's (else it is from another instant: a speed change)."""
        water = self._water_speed
        if (
            water is not None
            and self.t_s - water[2] <= self.config.link.stale_after_s
            and abs(water[1] - math.hypot(vel_north_m_s, vel_east_m_s)) <= WATER_MATCH_M_S
        ):
            return water[0]
        return None

    def _supervise(self, sample: NavSample, step: Step) -> tuple[Step, Supervision | None]:
        """While a leg is steered, the feasibility monitor and its policy on the current
        estimate of this sample (docs/MODEL.md §9). Returns the step to act on."""
        f = self.follower
        out = step.output
        if step.route is not None:
            self.currents.reset_leg()
        if out is None or f.route is None or f.plan is None:
            return step, None
        legs = f.route.path.legs
        alpha = legs[out.leg].alpha_rad if out.leg < len(legs) else 0.0
        target = f.route.target_wp(out.leg)
        label = f"to waypoint {target + 1}/{len(f.plan)}" if target is not None else "final"
        sup = self.currents.supervise(out, alpha, sample.vel_north_m_s, sample.vel_east_m_s, label)
        if sup.holding and step.setpoint is not None:
            held = sup.output
            step = replace(
                step,
                output=held,
                setpoint=replace(  # the depth law's vz stays; a `path` position does not
                    step.setpoint,
                    vel_north_m_s=held.vel_north_cmd_m_s,
                    vel_east_m_s=held.vel_east_cmd_m_s,
                    yaw_rad=held.heading_cmd_rad,
                    north_m=None,
                    east_m=None,
                ),
            )
        event = sup.event
        if event is not None:
            level = Level.WARNING if event.kind == "infeasible" else Level.NOTICE
            self._say(level, event.text)
            if self.log is not None:
                self.log.write(
                    "/guidance/event", self._ns(event.t_s), guidance_event_message(event)
                )
        if sup.skip_leg:
            f.skip_leg()
        return step, sup

    def _current_report(
        self, t_s: float, time_boot_ms: int, supervision: Supervision | None
    ) -> None:
        """NAMED_VALUE_FLOAT CUR_SPD, CUR_DIR (valid estimate) and SMG_LEG, at 1 Hz of vehicle
        time."""
        if t_s < self._next_current_report_s or self.autopilot is None:
            return
        self._next_current_report_s = t_s + CURRENT_REPORT_S
        est = self.currents.estimate
        values: list[tuple[str, float]] = []
        if est.valid:
            values += [("CUR_SPD", est.speed_m_s), ("CUR_DIR", math.degrees(est.direction_rad))]
        if supervision is not None and math.isfinite(supervision.feasibility.measured_smg_m_s):
            values.append(("SMG_LEG", supervision.feasibility.measured_smg_m_s))
        for name, value in values:
            self.link.send(named_value_float_message(name, value, time_boot_ms))

    # --- mission ----------------------------------------------------------------------------------

    def _on_origin(self, origin: GeoOrigin, now: float) -> None:
        if origin.source == "HOME_POSITION":
            self.home = origin
            return
        if self.origin is not None and (self.origin.lat_deg, self.origin.lon_deg) == (
            origin.lat_deg,
            origin.lon_deg,
        ):
            return
        replaced = self.origin is not None
        self.origin = origin
        self._say(
            Level.INFO,
            f"EKF origin {origin.lat_deg:.7f}, {origin.lon_deg:.7f}"
            + (" (changed)" if replaced else ""),
            send=False,
        )
        self._apply_mission(reframed=replaced)

    def _on_mission_current(self, mission_id: int, now: float, *, cleared: bool = False) -> None:
        """MISSION_CURRENT.mission_id: 0 is "none or not supported" and is not a change by
        itself; `total` = UINT16_MAX (`cleared`) says the autopilot has no mission."""
        self.mission_id_seen = mission_id
        if cleared and self.download is None and self.mission is not None and self.mission.items:
            self._say(Level.NOTICE, "mission cleared on the autopilot: downloading")
            self._start_download(now)
            return
        if mission_id == 0 or self.download is not None or self.mission_id is None:
            return
        if mission_id == self.mission_id:
            return
        self._say(Level.NOTICE, f"mission changed on the autopilot (id {mission_id}): downloading")
        self._start_download(now)

    def _start_download(self, now: float) -> None:
        ap = self.autopilot
        assert ap is not None
        self._download_after_s = None
        self.download = MissionDownload(
            own=(self.link.source_system, COMPANION_COMPONENT_ID),
            target=(ap.system_id, ap.component_id),
            config=self.config.mission.transfer(),
            srtt_s=self._download_srtt_s,  # the link's round trip, from the last download
        )
        self._id_at_download = self.mission_id_seen
        self._send_all(self.download.start(now))

    def _download_finished(self, now: float) -> None:
        download = self.download
        assert download is not None
        self.download = None
        self._download_srtt_s = download.srtt_s or self._download_srtt_s
        if download.error is not None:
            self._say(Level.WARNING, f"{download.error}; trying again", key="download")
            self._download_after_s = now + self._download_backoff_s
            self._download_backoff_s = min(2.0 * self._download_backoff_s, DOWNLOAD_RETRY_MAX_S)
            return
        self._download_backoff_s = DOWNLOAD_RETRY_FIRST_S
        self.mission = download.mission
        # The id MISSION_CURRENT streams is the one to compare with later (MISSION_COUNT's
        # opaque_id should be the same on ArduPilot; it is the fallback).
        self.mission_id = self.mission_id_seen or download.opaque_id
        got_the_new_one = download.opaque_id != 0 and download.opaque_id == self.mission_id_seen
        if self.mission_id_seen != self._id_at_download and not got_the_new_one:
            self._start_download(now)  # changed again while downloading
            return
        self._apply_mission()

    def _apply_mission(self, *, reframed: bool = False) -> None:
        """Convert the downloaded mission about the origin and hand it to the follower
        (`reframed`: the same mission about a new origin)."""
        if self.origin is None or self.mission_id is None:
            return  # both are needed; whichever comes second calls again
        if self.mission is None or not self.mission.items:
            self._events(
                self.follower.set_plan(None, why="the autopilot has no mission", level=Level.INFO)
            )
            return
        try:
            plan = MissionPlan.from_mission(self.mission, self.origin.lat_deg, self.origin.lon_deg)
        except MissionError as exc:
            self._events(self.follower.set_plan(None, why=f"refused: {exc}"))
            return
        for warning in plan.warnings:
            self._say(Level.WARNING, warning, send=False)
        why = f"id {self.mission_id}" if self.mission_id else ""
        self._events(self.follower.set_plan(plan, why=why, reframed=reframed))

    # --- engagement and end -----------------------------------------------------------------------

    def _engage_requests(self, now: float) -> None:
        ap = self.autopilot
        if ap is None or self.commands is None or now < self._next_engage_s:
            return
        if not self.follower.wants_engage() or self._stale or self._lost or self.origin is None:
            return
        self._next_engage_s = now + self.config.engage.retry_s
        # Both at once: ArduSub arms in GUIDED, and each request is idempotent.
        wanted = []
        if ap.mode != SubMode.GUIDED:
            wanted.append(set_mode(SubMode.GUIDED))
        if not ap.armed:
            wanted.append(arm(True))
        for command in wanted:
            if not self.commands.pending(command):
                self.link.send(self.commands.submit(command, now))

    def _on_command_ack(self, msg: Any) -> None:
        if self.commands is None:
            return
        outcome = self.commands.on_ack(decode_command_ack(msg))
        if outcome is None:
            return
        if not outcome.accepted:
            self._say(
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

    def _on_complete(self) -> None:
        end = self.config.end
        if end.action is not EndAction.RELEASE or self.commands is None:
            return
        now = self.clock()
        if end.mode is not None:
            self.link.send(self.commands.submit(set_mode(_END_MODES[end.mode]), now))
        if end.disarm:
            self.link.send(self.commands.submit(arm(False), now))

    # --- output -----------------------------------------------------------------------------------

    def _send_all(self, msgs: list[Any]) -> None:
        for msg in msgs:
            self.link.send(msg)

    def _events(self, events: list[Event]) -> None:
        for event in events:
            self._say(event.level, event.text)
        phase = self.follower.phase
        if phase is not self._phase_reported:
            self._phase_reported = phase
            if phase is Phase.COMPLETE:
                self._on_complete()
            if self.status is not None:
                self._progress()

    def _say(self, level: Level, text: str, *, send: bool = True, key: str | None = None) -> None:
        """Report an event on stderr, in the log and (unless `send` is False) as STATUSTEXT;
        with a `key`, at most once per REPEAT_S."""
        if key is not None:
            now = self.clock()
            if now - self._last_said.get(key, -math.inf) < REPEAT_S:
                return
            self._last_said[key] = now
        self.report(f"[{self.t_s:8.2f} s] {level.name.lower()}: {text}")
        if send and self.autopilot is not None:
            self._statustext_id += 1
            for msg in statustext_messages(_SEVERITY[level], f"selos: {text}", self._statustext_id):
                self.link.send(msg)
        if self.log is not None:
            self.log.write(
                "/companion/event",
                self._ns(self.t_s),
                {
                    "t_s": self.t_s,
                    "level": level.name.lower(),
                    "phase": self.follower.phase.value,
                    "text": text,
                },
            )
        if self.status is not None:
            self.status({"event": text, "level": level.name.lower(), **self._progress_fields()})

    def _progress_fields(self) -> dict[str, Any]:
        f = self.follower
        out = self._last_output
        return {
            "t_s": round(self.t_s, 3),
            "phase": f.phase.value,
            "waypoint": min(f.progress + 1, len(f.plan)) if f.plan is not None else None,
            "waypoints": len(f.plan) if f.plan is not None else None,
            "cross_track_m": None if out is None else round(out.cross_track_m, 3),
            "stale": self._stale,
        }

    def _progress(self) -> None:
        if self.status is not None:
            self.status({"event": None, **self._progress_fields()})

    # --- log --------------------------------------------------------------------------------------

    @staticmethod
    def _ns(t_s: float) -> int:
        return max(0, round(t_s * NS_PER_S))

    def _write_info(self) -> None:
        if self.log is None:
            return
        g = self.config.guidance
        self.log.write(
            "/run/info",
            0,
            {
                "scenario": "selos-companion run",
                "law": g.law.value,
                "sideslip": g.sideslip_feedback,
                "guidance_rate_hz": self.config.link.telemetry_rate_hz,
                "link": self.link.url,
                "currents_policy": self.config.currents.policy.value,
                "max_speed_m_s": self.currents.max_speed_m_s,
            },
        )

    def _log_sample(
        self,
        t_s: float,
        time_boot_ms: int,
        down_m: float,
        sample: NavSample,
        out: GuidanceOutput | None,
        route: Route | None,
        supervision: Supervision | None = None,
        depth: DepthOutput | None = None,
    ) -> None:
        log = self.log
        if log is None:
            return
        ns = self._ns(t_s)
        if route is not None:
            origin = self.origin
            log.write(
                "/mission/path",
                ns,
                path_message(
                    route.path.waypoints_ne_m,
                    origin_lat_deg=None if origin is None else origin.lat_deg,
                    origin_lon_deg=None if origin is None else origin.lon_deg,
                ),
            )
        log.write(
            "/vehicle/nav",
            ns,
            {
                "t_s": t_s,
                "time_boot_ms": time_boot_ms,
                "north_m": sample.north_m,
                "east_m": sample.east_m,
                "down_m": down_m,
                "yaw_rad": sample.yaw_rad,
                "vel_north_m_s": sample.vel_north_m_s,
                "vel_east_m_s": sample.vel_east_m_s,
                "water_speed_m_s": sample.water_speed_m_s,
            },
        )
        log.write(
            "/vehicle/pose",
            ns,
            pose_message(t_s, sample.north_m, sample.east_m, down_m, sample.yaw_rad),
        )
        if self.origin is not None:
            try:
                lat, lon = geodetic_from_ned(
                    sample.north_m, sample.east_m, self.origin.lat_deg, self.origin.lon_deg
                )
            except ValueError:
                pass  # a position off the flat earth: no fix to log
            else:
                log.write("/vehicle/location", ns, location_message(t_s, lat, lon, -down_m))
        if out is not None:
            depth_m, depth_cmd_m = (
                (math.nan, math.nan) if depth is None else (depth.depth_m, depth.depth_cmd_m)
            )
            message = guidance_message(
                out, self.law, supervision, depth_m=depth_m, depth_cmd_m=depth_cmd_m
            )
            log.write("/guidance/state", ns, message)

    def log_raw(self, frame: bytes, direction: str) -> None:
        """`Link` raw sink: every frame on `/mavlink/raw`, written by `_flush_raw` (a
        setpoint's frame is sent before its log record is)."""
        if self.log is not None and self.config.log.raw_mavlink:
            self._raw.append((self._ns(self.t_s), frame, direction))

    def _flush_raw(self) -> None:
        if self.log is None or not self._raw:
            return
        for t_ns, frame, direction in self._raw:
            self.log.write_mavlink(t_ns, frame, "in" if direction == "in" else "out", self.link.url)
        self._raw.clear()

    def _write_stats(self) -> None:
        if self.log is None or self.log.closed:
            return
        s = self.stats
        self.log.write(
            "/companion/stats",
            self._ns(self.t_s),
            {
                "setpoints": s.setpoints,
                "latency_median_ms": s.latency_median_ms,
                "latency_p99_ms": s.latency_p99_ms,
                "cpu_percent": s.cpu_percent,
                "wall_s": s.wall_s,
                "bad_frames": s.bad_frames,
                "unsigned_frames": s.unsigned_frames,
                "bad_signature_frames": s.bad_signature_frames,
            },
        )
