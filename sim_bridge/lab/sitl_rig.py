"""The fault drills' rig on the real ArduSub SITL (shell; `sitl_drills` runs the drills):
the ground station that also records modes, MISSION_CURRENT and velocities, the processes
of one drill (SITL, physics, companions), a TCP relay that can go silent, and what is read
back from the companion's logs."""

from __future__ import annotations

import math
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from sim_bridge.lab.sitl_ardusub import RunSpec, sitl_command
from sim_bridge.lab.sitl_gcs import MODE_GUIDED, GroundStation, LineReader, SitlError, stop_process
from sim_bridge.lab.sitl_json import scenario_text, start_physics
from sim_bridge.lab.sitl_missions import mission_items, start_mission
from sim_bridge.lab.sitl_start import hold_start, prepare, progress

COMPANION_PORT: Final = 5762
#: SITL's third MAVLink port (SERIAL2): the second sender of the signing drill.
SECOND_PORT: Final = 5763
MODE_MANUAL: Final = 19
MODE_POSHOLD: Final = 16
#: One cycle: the ground station's telemetry period (the companion's, at 20 Hz, is shorter).
CYCLE_S: Final = 0.1
#: The vehicle holds (the firmware's 3 s timeout zeroed its velocity target) below [m/s].
STILL_M_S: Final = 0.15
#: The companion's line when it heads for waypoint k (`.format(k)`).
WP_LINE: Final = "info: waypoint {}/"
#: The drills' signing key (32 bytes as 64 hex digits) and another.
KEY_HEX: Final = "5e1e05" + "0" * 52 + "d2111a"
WRONG_KEY_HEX: Final = "ba0" + "1" * 61
#: Signing's clock: 10 us units since 2015-01-01 (MAVLink).
SIGNING_EPOCH_S: Final = 1420070400


class DrillStation(GroundStation):
    """The ground station of a drill: also every mode change, MISSION_CURRENT and the
    velocity in LOCAL_POSITION_NED, on the vehicle clock."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.modes: list[tuple[float, int, bool]] = []  # (t_s, custom_mode, armed) on change
        self.current_seq: list[tuple[float, int]] = []
        self.speeds: list[tuple[float, float]] = []  # (t_s, horizontal speed m/s)
        self.east_m: list[tuple[float, float]] = []  # (t_s, east_m)
        self.yaws: list[tuple[float, float]] = []
        self._boot_s = 0.0

    @property
    def t_s(self) -> float:
        """The vehicle clock: the newest `time_boot_ms` of any message (ArduSub stops
        LOCAL_POSITION_NED while its EKF has no position; ATTITUDE goes on)."""
        return self._boot_s

    def _handle(self, msg: Any) -> None:
        boot_ms = getattr(msg, "time_boot_ms", None)
        if isinstance(boot_ms, int) and msg.get_srcComponent() == 1:
            self._boot_s = max(self._boot_s, boot_ms / 1000.0)
        super()._handle(msg)
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != 6:
            state = (int(msg.custom_mode), bool(msg.base_mode & 128))
            if not self.modes or self.modes[-1][1:] != state:
                self.modes.append((self.t_s, *state))
        elif kind == "LOCAL_POSITION_NED":
            self.speeds.append((msg.time_boot_ms / 1000.0, math.hypot(msg.vx, msg.vy)))
            self.east_m.append((msg.time_boot_ms / 1000.0, float(msg.y)))
        elif kind == "MISSION_CURRENT":
            if not self.current_seq or self.current_seq[-1][1] != msg.seq:
                self.current_seq.append((self.t_s, int(msg.seq)))
        elif kind == "ATTITUDE" and self.samples:
            self.yaws.append((self.t_s, float(msg.yaw)))

    def wait_vehicle_s(self, seconds: float, speedup: float) -> None:
        """Pump for `seconds` of vehicle time (a wall-clock deadline against a hang)."""
        end = self.t_s + seconds
        self.wait(f"{seconds:g} s of vehicle time", lambda: self.t_s >= end, 10 * seconds + 60)
        del speedup

    def mode_at(self, t_s: float) -> tuple[int, bool] | None:
        last = None
        for t, mode, armed in self.modes:
            if t > t_s:
                break
            last = (mode, armed)
        return last


@dataclass(slots=True)
class Companion:
    proc: subprocess.Popen[str]
    reader: LineReader

    def find(self, text: str) -> float | None:
        return self.reader.find(text)

    def lines(self) -> list[str]:
        return [line for _, line in self.reader.lines]


@dataclass(frozen=True, slots=True)
class DrillSpec:
    sitl: str
    drill: str
    model: str = "vectored"
    speedup: float = 1.0
    current_m_s: float = 0.0


@dataclass(slots=True)
class DrillResult:
    drill: str
    model: str
    speedup: float
    measured: dict[str, float | int | str | None] = field(default_factory=dict)
    checks: dict[str, bool] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(self.checks.values())


class Rig:
    """One drill's processes in the current network namespace: the SITL (and with `json`
    the physics), the ground station, the companions (each `--log-dir logs`, so that a
    restart with the same command line keeps the first log)."""

    def __init__(self, spec: DrillSpec, out_dir: Path) -> None:
        self.spec = spec
        self.out = out_dir
        self.run_spec = RunSpec(
            sitl=spec.sitl, mode="companion", current_m_s=spec.current_m_s,
            speedup=spec.speedup, model=spec.model,
        )  # fmt: skip
        self.mission = start_mission("lawnmower")
        self.sitl: subprocess.Popen[bytes] | None = None
        self.physics: subprocess.Popen[bytes] | None = None
        self.gcs: DrillStation | None = None
        self.companions: list[Companion] = []
        self.result = DrillResult(spec.drill, spec.model, spec.speedup)

    # --- processes ----------------------------------------------------------------------------

    def start_sitl(self, *, wipe: bool = True) -> None:
        cmd = sitl_command(self.run_spec)
        if not wipe:
            cmd.remove("-w")
        if self.spec.model == "json" and self.physics is None:
            scenario = self.out / "scenario.yaml"
            scenario.write_text(
                scenario_text(
                    self.mission,
                    current_m_s=self.spec.current_m_s,
                    current_from_deg=270.0,
                    noise_seed=None,
                )
            )
            self.physics = start_physics(scenario, self.out)
        with (self.out / "sitl.log").open("a") as log:
            self.sitl = subprocess.Popen(cmd, cwd=self.out, stdout=log, stderr=subprocess.STDOUT)

    def kill_sitl(self) -> None:
        # ArduSub waiting for its physics ignores SIGTERM: SIGKILL, our own child by its PID
        if self.sitl is not None:
            stop_process(self.sitl, signal.SIGKILL)

    def connect(self) -> DrillStation:
        if self.gcs is not None:
            self.gcs.close()
        self.gcs = DrillStation(speedup=self.spec.speedup)
        return self.gcs

    def companion_cmd(self, url: str, extra: Sequence[str] = ()) -> list[str]:
        cmd = [sys.executable, "-m", "companion.cli", "run", "--connect", url, "--engage"]
        # no --config at any speed-up: the link-delay lead is on the autopilot's clock
        cmd += ["--log-dir", str(self.out / "logs"), *extra]
        return cmd

    def start_companion(self, cmd: list[str]) -> Companion:
        n = len(self.companions) + 1
        proc = subprocess.Popen(
            cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=self.out
        )
        reader = LineReader(proc.stderr, self.out / f"companion{n}.log")
        reader.start()
        companion = Companion(proc, reader)
        self.companions.append(companion)
        return companion

    def close(self) -> None:
        for c in self.companions:
            stop_process(c.proc)
            c.reader.join(10.0)
        if self.gcs is not None:
            self.gcs.close()
        self.kill_sitl()
        if self.physics is not None:
            stop_process(self.physics)

    # --- the flight ---------------------------------------------------------------------------

    def hold_and_upload(self, before_arming: Callable[[DrillStation], None] | None = None) -> None:
        """The hold start (`sitl_start`), then the mission uploaded about the EKF origin."""
        gcs = self.connect()
        gcs.pump(1.0)
        prepare(gcs, self.run_spec, self.out)
        gcs.command(511, 42, 1e6)  # SET_MESSAGE_INTERVAL MISSION_CURRENT 1 Hz
        if before_arming is not None:
            before_arming(gcs)
        gcs.set_mode(MODE_GUIDED, 180.0)
        progress(self.out, f"GUIDED at {gcs.t_s:.1f} s")
        gcs.arm(60.0)
        gcs.request_origin(60.0)
        start_ne = hold_start(gcs, self.run_spec, self.mission)
        self.mission = self.mission.moved(*start_ne)
        assert gcs.origin is not None
        gcs.upload(mission_items(self.mission, gcs.origin))
        progress(self.out, f"mission uploaded at {gcs.t_s:.1f} s")

    def wait_line(self, companion: Companion, text: str, vehicle_s: float) -> float:
        """Pump until the companion says `text`; its vehicle time."""
        assert self.gcs is not None
        deadline = time.monotonic() + vehicle_s / self.spec.speedup * 3 + 60.0
        while (t := companion.find(text)) is None:
            if time.monotonic() > deadline or companion.proc.poll() is not None:
                raise SitlError(f"the companion never said {text!r} (see its log)")
            self.gcs.pump(0.1)
        return t

    def wait_line_after(
        self, companion: Companion, text: str, after_s: float, vehicle_s: float
    ) -> float:
        """Pump until the companion says `text` at or after `after_s` (vehicle s)."""
        assert self.gcs is not None
        deadline = time.monotonic() + vehicle_s / self.spec.speedup * 3 + 60.0
        while True:
            got = [t for t, line in list(companion.reader.lines) if text in line and t is not None]
            late = [t for t in got if t >= after_s - CYCLE_S]
            if late:
                return late[0]
            if time.monotonic() > deadline or companion.proc.poll() is not None:
                raise SitlError(f"the companion never said {text!r} after {after_s:.1f} s")
            self.gcs.pump(0.1)

    def wait_s(self, seconds: float) -> None:
        assert self.gcs is not None
        self.gcs.wait_vehicle_s(seconds, self.spec.speedup)

    def read(self, fn: Callable[..., Any], *args: Any) -> Any:
        """`fn(*args)` (a read of the companion's logs, seconds of wall time) in a thread
        while the ground station pumps: a lapse of its heartbeat would set off ArduSub's GCS
        failsafe (FS_GCS_ENABLE: disarm), the more so sped up."""
        assert self.gcs is not None
        box: list[Any] = []
        worker = threading.Thread(target=lambda: box.append(fn(*args)), daemon=True)
        worker.start()
        deadline = time.monotonic() + 300.0  # against a hang
        while worker.is_alive():
            if time.monotonic() > deadline:
                raise SitlError(f"{getattr(fn, '__name__', fn)} did not return")
            self.gcs.pump(0.1)
        if not box:
            raise SitlError(f"{getattr(fn, '__name__', fn)} failed (see its traceback)")
        return box[0]

    def logs(self) -> list[Path]:
        return sorted((self.out / "logs").glob("*.mcap"))


# --- reading the companion's logs ------------------------------------------------------------


def setpoint_times(logs: Sequence[Path]) -> list[float]:
    """The log times (vehicle s) of every setpoint the companion logged as sent."""
    from companion.logs.reader import read_log

    out: list[float] = []
    for log in logs:
        out += [t_ns / 1e9 for t_ns, _ in read_log(log).topic("/companion/setpoint")]
    return sorted(out)


def events(logs: Sequence[Path]) -> list[tuple[float, str]]:
    from companion.logs.reader import read_log

    out: list[tuple[float, str]] = []
    for log in logs:
        out += [(t_ns / 1e9, str(m["text"])) for t_ns, m in read_log(log).topic("/companion/event")]
    return sorted(out)


def setpoints_outside_guided(logs: Sequence[Path]) -> tuple[int, int]:
    """(setpoints sent, those sent while the autopilot's last HEARTBEAT the companion had
    received said it was not GUIDED and armed, with no accepted COMMAND_ACK since): from
    the companion's raw MAVLink frames, in the order it logged them."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    from companion.logs.reader import read_log

    sent = outside = 0
    for log in logs:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        ok: bool | None = None
        for frame in read_log(log).mavlink:
            for msg in parser.parse_buffer(bytearray(frame.data)) or []:
                kind = msg.get_type()
                if frame.direction == "in" and msg.get_srcComponent() == 1:
                    if kind == "HEARTBEAT" and msg.type not in (6, 18):
                        ok = msg.custom_mode == MODE_GUIDED and bool(msg.base_mode & 128)
                    elif kind == "COMMAND_ACK" and msg.result == 0 and msg.command in (176, 400):
                        ok = True  # ArduPilot acks a mode change or arming after it acted
                elif frame.direction == "out" and kind == "SET_POSITION_TARGET_LOCAL_NED":
                    sent += 1
                    outside += ok is not True
    return sent, outside


def first_event(evs: Sequence[tuple[float, str]], text: str, after_s: float) -> float | None:
    return next((t for t, e in evs if t >= after_s and text in e), None)


def report_reads(logs: Sequence[Path], out_dir: Path) -> tuple[bool, str]:
    """`selos-companion report` on each log: whether every one was read without a traceback
    (exit 0 with metrics, or 1 when a log has none), and the first problem."""
    for i, log in enumerate(logs):
        cmd = [sys.executable, "-m", "companion.cli", "report", str(log), "--no-figures"]
        cmd += ["--out", str(out_dir / f"report{i + 1}")]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
        if "Traceback" in done.stderr or done.returncode not in (0, 1):
            return False, f"{log.name}: exit {done.returncode}: {done.stderr.strip()[-300:]}"
    return True, ""


def speed_below_after(
    speeds: Sequence[tuple[float, float]], t_s: float, limit_m_s: float, hold_s: float = 1.0
) -> float | None:
    """The first time after `t_s` from which the speed stays below `limit_m_s` for `hold_s`."""
    since: float | None = None
    for t, v in speeds:
        if t < t_s:
            continue
        since = (since if since is not None else t) if v < limit_m_s else None
        if since is not None and t - since >= hold_s:
            return since
    return None


def heading_wp(line: str) -> int | None:
    """The waypoint k of a companion line `... waypoint k/M ...`."""
    head, sep, _ = line.partition("/")
    if not sep:
        return None
    word = head.rsplit(" ", 1)[-1]
    return int(word) if word.isdigit() else None


def finish(rig: Rig, result: DrillResult) -> DrillResult:
    """The checks every drill has: no traceback from any companion, every log read by
    `report`."""
    logs = rig.logs()
    text = "\n".join(line for c in rig.companions for line in c.lines())
    result.checks["no traceback in the companion's output"] = "Traceback" not in text
    sent, outside = setpoints_outside_guided(logs)
    result.measured["setpoints sent, outside GUIDED and armed"] = f"{sent}, {outside}"
    result.checks["no setpoint into a vehicle not GUIDED and armed"] = sent > 0 and outside == 0
    ok, problem = report_reads(logs, rig.out)
    result.checks[f"report reads all {len(logs)} logs"] = ok and bool(logs)
    if problem:
        result.notes.append(problem)
    assert rig.gcs is not None
    result.notes += [f"autopilot at {t:.1f} s: {m}" for t, m in rig.gcs.texts if "selos" not in m]
    return result


class Relay(threading.Thread):
    """A TCP relay between the companion and the SITL's port: every byte passed on, or, while
    `blackhole` is set, read and discarded both ways (a link that goes silent; the TCP
    connections stay open). The SET_POSITION_TARGET_LOCAL_NED frames the companion sends
    are counted, passed on and discarded."""

    def __init__(self, upstream_port: int) -> None:
        super().__init__(daemon=True)
        self.upstream_port = upstream_port
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = int(self.server.getsockname()[1])
        self.blackhole = threading.Event()
        self.stop = threading.Event()
        self.setpoints_passed = 0
        self.setpoints_dropped = 0

    def run(self) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mavlink

        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        self.server.settimeout(1.0)
        while not self.stop.is_set():
            try:
                client, _ = self.server.accept()
                break
            except TimeoutError:
                continue
        else:
            return
        upstream = socket.create_connection(("127.0.0.1", self.upstream_port), timeout=10.0)
        peers = {client: upstream, upstream: client}
        with client, upstream:
            while not self.stop.is_set():
                ready, _, _ = select.select(list(peers), [], [], 0.2)
                for sock in ready:
                    data = sock.recv(65536)
                    if not data:
                        return
                    if sock is client:
                        n = sum(
                            1
                            for m in parser.parse_buffer(data) or []
                            if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
                        )
                        if self.blackhole.is_set():
                            self.setpoints_dropped += n
                        else:
                            self.setpoints_passed += n
                    if not self.blackhole.is_set():
                        peers[sock].sendall(data)
