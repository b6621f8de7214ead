"""Path following measured on ArduPilot's real ArduSub SITL: AUTO against the companion.

Issue 9's measurement, as a script (and the opt-in `tests/test_ardusub_sitl.py`). It needs
an ArduSub SITL binary built from ArduPilot's source (`SELOS_ARDUSUB_SITL` names it, or
`--sitl`); nothing of ArduPilot lives in this repository.

One run (`python -m sim_bridge.lab.sitl_ardusub run ...`), always the same ground-station
script whatever flies the mission:

1. a fresh network namespace (`unshare -n`, loopback up: the SITL binds every address),
   `ardusub --model vectored` (a BlueROV2, fully actuated) with ArduPilot's default sub
   parameters, wiped (`-w`), MAVLink on TCP 5760 (this ground station, sysid 255) and 5762
   (the companion);
2. the current: SIM_WIND_T 1 (constant), SIM_WIND_SPD, SIM_WIND_DIR (where it comes FROM:
   270 pushes east, across north-south lanes); WPNAV_SPEED 1 m/s;
3. GUIDED (refused until the EKF has a position, about 40 s), armed, a position target at
   the start point and its first depth until the vehicle is still there;
4. the mission uploaded about the EKF origin (NAV_WAYPOINT, GLOBAL_RELATIVE_ALT_INT, the
   altitude is minus the depth);
5. `auto`: the ground station switches to AUTO, and the run ends at MISSION_ITEM_REACHED of
   the last item; `companion`: `selos-companion run --connect tcp:127.0.0.1:5762 --engage`
   (with `--config`) engages from GUIDED, and the run ends when it says "mission complete";
6. LOCAL_POSITION_NED at 10 Hz on the ground station's link throughout.

Metrics (`track_metrics`), over engagement to completion, the same for every run:
horizontal distance to the polyline (the engagement point, then the waypoints): RMS and
max over the 10 Hz samples; depth error against the depth interpolated along each leg
between the waypoints' depths (what ArduSub's AUTO flies); mission time on the vehicle
clock (`time_boot_ms`).

`table` runs the comparison matrix (AUTO, the companion's default, `course` without
sideslip, `path`; no current, 0.5 and 1.0 m/s across the lanes) and prints it as Markdown.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from companion.logs.metrics import distances_to_polyline
from companion.mavlink.encode import mission_item_int_message
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, MissionItem

ENV_SITL: Final = "SELOS_ARDUSUB_SITL"
_ENV_IN_NETNS: Final = "SELOS_SITL_IN_NETNS"
#: The repository's missions' origin (Girona harbour).
HOME_LAT_DEG: Final = 41.9794
HOME_LON_DEG: Final = 2.8214
GCS_URL: Final = "tcp:127.0.0.1:5760"
COMPANION_URL: Final = "tcp:127.0.0.1:5762"
GCS_SYSID: Final = 255
GCS_COMPID: Final = 190
#: ArduSub custom modes.
MODE_AUTO: Final = 3
MODE_GUIDED: Final = 4
#: Ground-station telemetry rate (Hz).
SAMPLE_RATE_HZ: Final = 10.0
#: type_mask: position only (velocity, acceleration, yaw, yaw_rate ignored).
MASK_POSITION_ONLY: Final = 0b1101_1111_1000
#: Start point held before engagement, local NED (m).
START_NE_M: Final = (0.0, 0.0)
#: The vehicle is "still" at the start within these (m, m/s), for this long (s).
SETTLE_POS_M: Final = 0.15
SETTLE_SPEED_M_S: Final = 0.05
SETTLE_S: Final = 3.0

_T_LINE = re.compile(r"\[\s*(-?[0-9.]+) s\] (\w+): (.*)$")


# --- missions and metrics (pure) --------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SitlMission:
    """Waypoints in local NED about the EKF origin, and the depth (m, positive down) at
    the start point and at each waypoint."""

    name: str
    waypoints_ne_m: tuple[tuple[float, float], ...]
    depths_m: tuple[float, ...]
    start_depth_m: float

    def __post_init__(self) -> None:
        if len(self.depths_m) != len(self.waypoints_ne_m) or not self.waypoints_ne_m:
            raise ValueError("one depth per waypoint, at least one waypoint")


def lawnmower(
    *, lanes: int = 4, length_m: float = 40.0, spacing_m: float = 10.0, depth_m: float = 3.0
) -> SitlMission:
    """`lanes` lanes of `length_m` northwards and back, `spacing_m` apart eastwards,
    from the start point: north, east, south, east, north, ..."""
    points: list[tuple[float, float]] = []
    north = 0.0
    for lane in range(lanes):
        east = lane * spacing_m
        if lane:
            points.append((north, east))
        north = length_m if north == 0.0 else 0.0
        points.append((north, east))
    return SitlMission("lawnmower", tuple(points), (depth_m,) * len(points), depth_m)


def depth_mission() -> SitlMission:
    """Issue 9 item 4: four waypoints at -2, -5, -5, -1 m (a lane, a connector, a lane back,
    a connector), from the start point at 2 m."""
    return SitlMission(
        "depths",
        ((30.0, 0.0), (30.0, 10.0), (0.0, 10.0), (0.0, 20.0)),
        (2.0, 5.0, 5.0, 1.0),
        2.0,
    )


MISSIONS: Final = {"lawnmower": lawnmower, "depths": depth_mission}


@dataclass(frozen=True, slots=True)
class TrackMetrics:
    samples: int
    horizontal_rms_m: float
    horizontal_max_m: float
    depth_rms_m: float
    depth_max_m: float
    mission_time_s: float


def depth_reference(
    north_m: np.ndarray, east_m: np.ndarray, polyline_ne_m: np.ndarray, depths_m: np.ndarray
) -> np.ndarray:
    """The depth at the point of the polyline nearest to each position: linear along each
    segment between its ends' depths (as AUTO descends along a leg)."""
    best = np.full(north_m.shape, np.inf)
    ref = np.zeros(north_m.shape)
    for i in range(len(polyline_ne_m) - 1):
        a = polyline_ne_m[i]
        d = polyline_ne_m[i + 1] - a
        length_sq = float(d @ d)
        pn = north_m - a[0]
        pe = east_m - a[1]
        t = (
            np.zeros(north_m.shape)
            if length_sq <= 0.0
            else np.clip((pn * d[0] + pe * d[1]) / length_sq, 0.0, 1.0)
        )
        dist = np.hypot(pn - t * d[0], pe - t * d[1])
        closer = dist < best
        best = np.where(closer, dist, best)
        ref = np.where(closer, depths_m[i] + t * (depths_m[i + 1] - depths_m[i]), ref)
    return ref


def track_metrics(
    samples: Sequence[tuple[float, float, float, float]],
    mission: SitlMission,
    *,
    t_start_s: float,
    t_end_s: float,
) -> TrackMetrics:
    """Metrics of the samples (t_s, north_m, east_m, down_m) from `t_start_s` to `t_end_s`
    (module docstring); the first sample is the engagement point."""
    rows = np.asarray([s for s in samples if t_start_s <= s[0] <= t_end_s], dtype=float)
    if len(rows) < 2:
        raise ValueError("fewer than two samples between engagement and completion")
    start = rows[0]
    corners = [(float(start[1]), float(start[2])), *mission.waypoints_ne_m]
    polyline = np.asarray(corners, dtype=float)
    depths = np.asarray([mission.start_depth_m, *mission.depths_m], dtype=float)
    dist = distances_to_polyline(rows[:, 1], rows[:, 2], corners)
    depth_err = rows[:, 3] - depth_reference(rows[:, 1], rows[:, 2], polyline, depths)
    return TrackMetrics(
        samples=len(rows),
        horizontal_rms_m=float(np.sqrt(np.mean(dist * dist))),
        horizontal_max_m=float(dist.max()),
        depth_rms_m=float(np.sqrt(np.mean(depth_err * depth_err))),
        depth_max_m=float(np.abs(depth_err).max()),
        mission_time_s=t_end_s - t_start_s,
    )


# --- one run (shell) --------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class RunSpec:
    sitl: str
    mode: str  # auto | companion
    current_m_s: float
    mission: str = "lawnmower"
    config: str | None = None  # companion YAML
    label: str = ""
    speedup: float = 1.0
    current_from_deg: float = 270.0
    defaults: str | None = None


@dataclass(slots=True)
class RunResult:
    label: str
    mode: str
    mission: str
    current_m_s: float
    completed: bool
    metrics: dict[str, float] | None
    notes: list[str] = field(default_factory=list)


class SitlError(RuntimeError):
    """The SITL or the ground station did not get to the start of the mission."""


def default_params_file(sitl: str) -> Path:
    """ArduPilot's sub.parm beside a `build/sitl/bin/ardusub` binary."""
    root = Path(sitl).resolve().parents[3]
    return root / "Tools" / "autotest" / "default_params" / "sub.parm"


class GroundStation:
    """The ground-station side of a run: one TCP link to the SITL, heartbeats at 1 Hz, and
    every LOCAL_POSITION_NED recorded. Every wait goes through `pump`."""

    def __init__(self, url: str = GCS_URL, connect_timeout_s: float = 60.0) -> None:
        from pymavlink import mavutil

        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self.conn = mavutil.mavlink_connection(
                    url, source_system=GCS_SYSID, source_component=GCS_COMPID
                )
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise SitlError(f"no SITL listening on {url}") from None
                time.sleep(0.5)
        self.samples: list[tuple[float, float, float, float]] = []
        self.mode: int | None = None
        self.armed = False
        self.texts: list[tuple[float, str]] = []
        self.reached: list[tuple[float, int]] = []
        self.origin: tuple[float, float] | None = None
        self.params: dict[str, float] = {}
        self.acks: list[tuple[float, int, int]] = []  # (t_s, command, result)
        self._next_beat = 0.0

    @property
    def t_s(self) -> float:
        return self.samples[-1][0] if self.samples else 0.0

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            now = time.monotonic()
            if now >= self._next_beat:
                self.conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # GCS, INVALID autopilot, ACTIVE
                self._next_beat = now + 1.0
            if now >= end:
                return
            msg = self.conn.recv_match(blocking=True, timeout=min(0.05, end - now))
            while msg is not None:
                self._handle(msg)
                msg = self.conn.recv_match(blocking=False)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "LOCAL_POSITION_NED":
            self.samples.append((msg.time_boot_ms / 1000.0, msg.x, msg.y, msg.z))
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != 6:
            self.mode = msg.custom_mode
            self.armed = bool(msg.base_mode & 128)
        elif kind == "STATUSTEXT":
            self.texts.append((self.t_s, msg.text))
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append((self.t_s, msg.seq))
        elif kind == "GPS_GLOBAL_ORIGIN":
            self.origin = (msg.latitude * 1e-7, msg.longitude * 1e-7)
        elif kind == "PARAM_VALUE":
            self.params[msg.param_id] = msg.param_value
        elif kind == "COMMAND_ACK":
            self.acks.append((self.t_s, msg.command, msg.result))

    def wait(self, what: str, condition: Any, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise SitlError(f"timed out waiting for {what}")
            self.pump(0.1)

    def command(self, command: int, *params: float) -> None:
        p = (list(params) + [0.0] * 7)[:7]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)

    def set_param(self, name: str, value: float) -> None:
        for _ in range(10):
            self.conn.mav.param_set_send(1, 1, name.encode(), value, 9)
            self.pump(0.3)
            got = self.params.get(name)
            if got is not None and math.isclose(got, value, rel_tol=1e-5, abs_tol=1e-6):
                return
        raise SitlError(f"parameter {name} not set to {value}")

    def set_mode(self, mode: int, timeout_s: float) -> float:
        """Ask for `mode` until the autopilot is in it; the vehicle time of the accepting
        COMMAND_ACK (the heartbeat that confirms it comes up to a second later)."""
        deadline = time.monotonic() + timeout_s
        accepted: float | None = None
        while self.mode != mode:
            if time.monotonic() > deadline:
                raise SitlError(f"mode {mode} refused (last texts: {self.texts[-3:]})")
            seen = len(self.acks)
            self.command(176, 1, mode)  # DO_SET_MODE, custom mode enabled
            for _ in range(10):
                self.pump(0.1)
                ok = [t for t, cmd, res in self.acks[seen:] if cmd == 176 and res == 0]
                if ok:
                    accepted = ok[0] if accepted is None else accepted
                    break
            self.pump(0.2)
        return accepted if accepted is not None else self.t_s

    def arm(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.armed:
            if time.monotonic() > deadline:
                raise SitlError(f"arming refused (last texts: {self.texts[-3:]})")
            self.command(400, 1)
            self.pump(1.0)

    def position_target(self, north_m: float, east_m: float, down_m: float) -> None:
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, MASK_POSITION_ONLY, north_m, east_m, down_m, 0, 0, 0, 0, 0, 0, 0, 0
        )

    def upload(self, items: Sequence[MissionItem], timeout_s: float = 20.0) -> None:
        conn = self.conn
        conn.mav.mission_count_send(1, 1, len(items), 0)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            msg = conn.recv_match(
                type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                blocking=True,
                timeout=0.5,
            )
            self.pump(0.0)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != 0:  # MAV_MISSION_ACCEPTED
                    raise SitlError(f"mission upload refused: MISSION_ACK type {msg.type}")
                return
            conn.mav.send(mission_item_int_message(1, 1, items[msg.seq]))
        raise SitlError("mission upload timed out")

    def close(self) -> None:
        self.conn.close()


def mission_items(mission: SitlMission, origin: tuple[float, float]) -> list[MissionItem]:
    lat0, lon0 = origin
    items = [MissionItem.global_position(seq=0, lat_deg=lat0, lon_deg=lon0, alt_m=0.0, frame=0)]
    for seq, ((n, e), depth) in enumerate(
        zip(mission.waypoints_ne_m, mission.depths_m, strict=True), start=1
    ):
        lat, lon = geodetic_from_ned(n, e, lat0, lon0)
        items.append(
            MissionItem.global_position(
                seq=seq,
                lat_deg=lat,
                lon_deg=lon,
                alt_m=-depth,
                frame=MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
            )
        )
    return items


def _stop(proc: subprocess.Popen[Any], sig: int = signal.SIGINT, wait_s: float = 10.0) -> None:
    if proc.poll() is not None:
        return
    proc.send_signal(sig)
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class _LineReader(threading.Thread):
    """The companion's stderr: each line kept, and its vehicle time when it has one."""

    def __init__(self, stream: Any, sink: Path) -> None:
        super().__init__(daemon=True)
        self.stream = stream
        self.sink = sink
        self.lines: list[tuple[float | None, str]] = []

    def run(self) -> None:
        with self.sink.open("w") as out:
            for raw in self.stream:
                line = raw.rstrip("\n")
                out.write(line + "\n")
                out.flush()
                m = _T_LINE.search(line)
                self.lines.append((float(m.group(1)) if m else None, line))

    def find(self, text: str) -> float | None:
        for t, line in list(self.lines):
            if text in line and t is not None:
                return t
        return None


def _progress(out_dir: Path, text: str) -> None:
    print(f"sitl_ardusub: {out_dir.name}: {text}", file=sys.stderr, flush=True)


def run_once(spec: RunSpec, out_dir: Path) -> RunResult:
    """One run in the current network namespace (module docstring)."""
    mission = MISSIONS[spec.mission]()
    out_dir.mkdir(parents=True, exist_ok=True)
    defaults = spec.defaults or str(default_params_file(spec.sitl))
    home = f"{HOME_LAT_DEG},{HOME_LON_DEG},0,0"
    sitl_cmd = [
        spec.sitl,
        "--model",
        "vectored",
        "--speedup",
        f"{spec.speedup:g}",
        "--defaults",
        defaults,
        "--sim-address=127.0.0.1",
        "-I0",
        "--home",
        home,
        "-w",
    ]
    notes: list[str] = []
    with (out_dir / "sitl.log").open("w") as sitl_log:
        sitl = subprocess.Popen(sitl_cmd, cwd=out_dir, stdout=sitl_log, stderr=subprocess.STDOUT)
    companion: subprocess.Popen[str] | None = None
    gcs: GroundStation | None = None
    try:
        gcs = GroundStation()
        _progress(out_dir, "connected")
        gcs.pump(1.0)
        for name, value in (
            ("SIM_WIND_T", 1.0),
            ("SIM_WIND_SPD", spec.current_m_s),
            ("SIM_WIND_DIR", spec.current_from_deg),
            ("SIM_WIND_TURB", 0.0),
            ("WPNAV_SPEED", 100.0),
        ):
            gcs.set_param(name, value)
        _progress(out_dir, "parameters set")
        gcs.command(511, 32, 1e6 / SAMPLE_RATE_HZ)  # SET_MESSAGE_INTERVAL LOCAL_POSITION_NED
        gcs.wait("LOCAL_POSITION_NED", lambda: bool(gcs and gcs.samples), 120.0)
        _progress(out_dir, "position telemetry")
        gcs.set_mode(MODE_GUIDED, 180.0)  # refused until the EKF has a position
        _progress(out_dir, f"GUIDED at {gcs.t_s:.1f} s")
        gcs.arm(60.0)
        _progress(out_dir, "armed")
        while gcs.origin is None:
            gcs.command(512, 49)  # REQUEST_MESSAGE GPS_GLOBAL_ORIGIN
            gcs.pump(0.5)
        # hold the start point at the first depth until still there (sent once: each
        # position target restarts ArduSub's trajectory from rest)
        _progress(out_dir, f"EKF origin {gcs.origin}")
        still_since: float | None = None
        deadline = time.monotonic() + 180.0 / spec.speedup
        gcs.position_target(*START_NE_M, mission.start_depth_m)
        while True:
            gcs.pump(0.2)
            t, n, e, d = gcs.samples[-1]
            if len(gcs.samples) >= 2:
                t0, n0, e0, _ = gcs.samples[-2]
                speed = math.hypot(n - n0, e - e0) / max(t - t0, 1e-3)
            else:
                speed = math.inf
            on_spot = (
                math.hypot(n - START_NE_M[0], e - START_NE_M[1]) < SETTLE_POS_M
                and abs(d - mission.start_depth_m) < SETTLE_POS_M
                and speed < SETTLE_SPEED_M_S
            )
            still_since = (still_since if still_since is not None else t) if on_spot else None
            if still_since is not None and t - still_since >= SETTLE_S:
                break
            if time.monotonic() > deadline:
                raise SitlError("the vehicle did not settle at the start point")
        _progress(out_dir, f"still at the start at {gcs.t_s:.1f} s")
        gcs.upload(mission_items(mission, gcs.origin))
        _progress(out_dir, "mission uploaded")
        budget_s = 3.0 * _nominal_time_s(mission) / spec.speedup + 60.0
        if spec.mode == "auto":
            t_start = gcs.set_mode(MODE_AUTO, 10.0)
            last = len(mission.waypoints_ne_m)
            deadline = time.monotonic() + budget_s
            while not any(seq == last for _, seq in gcs.reached):
                if time.monotonic() > deadline:
                    break
                gcs.pump(0.2)
            done = [t for t, seq in gcs.reached if seq == last]
            t_end = done[0] if done else gcs.t_s
            completed = bool(done)
        else:
            cmd = [sys.executable, "-m", "companion.cli", "run", "--connect", COMPANION_URL]
            cmd += ["--engage", "--log", str(out_dir / "companion.mcap")]
            if spec.config:
                cmd += ["--config", spec.config]
            companion = subprocess.Popen(
                cmd,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                cwd=out_dir,
            )
            reader = _LineReader(companion.stderr, out_dir / "companion.log")
            reader.start()
            deadline = time.monotonic() + budget_s
            while reader.find("mission complete") is None:
                if time.monotonic() > deadline or companion.poll() is not None:
                    break
                gcs.pump(0.2)
            engaged = reader.find("engaged:")
            finished = reader.find("mission complete")
            if engaged is None:
                raise SitlError("the companion never engaged (see companion.log)")
            t_start = engaged
            completed = finished is not None
            t_end = finished if finished is not None else gcs.t_s
        _progress(out_dir, f"{'completed' if completed else 'NOT completed'} at {t_end:.1f} s")
        gcs.pump(1.0)
        metrics = track_metrics(gcs.samples, mission, t_start_s=t_start, t_end_s=t_end)
        if not completed:
            notes.append("did not complete within the time budget")
        with (out_dir / "samples.json").open("w") as f:
            json.dump({"t_start_s": t_start, "t_end_s": t_end, "samples": gcs.samples}, f)
        return RunResult(
            spec.label or spec.mode,
            spec.mode,
            spec.mission,
            spec.current_m_s,
            completed,
            asdict(metrics),
            notes,
        )
    finally:
        if companion is not None:
            _stop(companion)
        if gcs is not None:
            gcs.close()
        _stop(sitl, signal.SIGTERM)


def _nominal_time_s(mission: SitlMission) -> float:
    pts = np.asarray([START_NE_M, *mission.waypoints_ne_m])
    return float(np.hypot(*np.diff(pts, axis=0).T).sum())  # at 1 m/s


# --- command line -----------------------------------------------------------------------------

#: The companion configurations of the comparison (None: the defaults).
COMPANION_VARIANTS: Final[dict[str, dict[str, Any] | None]] = {
    "companion default": None,
    "companion course, no sideslip": {
        "guidance": {"velocity_setpoint": "course", "sideslip": False}
    },
    "companion path": {"guidance": {"velocity_setpoint": "path"}},
}


def _in_netns(argv: Sequence[str]) -> int:
    """Run this module again with `argv` in a new network namespace with loopback up."""
    if os.environ.get(_ENV_IN_NETNS) == "1":
        raise SitlError("already in a network namespace")
    if shutil.which("unshare") is None:
        raise SitlError("unshare not found (util-linux)")
    env = dict(os.environ, **{_ENV_IN_NETNS: "1"})
    cmd = [
        "unshare",
        "-n",
        "sh",
        "-c",
        'ip link set lo up && exec "$0" "$@"',
        sys.executable,
        "-m",
        "sim_bridge.lab.sitl_ardusub",
        *argv,
    ]
    return subprocess.run(cmd, env=env, check=False).returncode


def run_isolated(spec: RunSpec, out_dir: Path) -> RunResult:
    """`run_once` in its own network namespace (so that runs can overlap); the result is
    read back from the run's `result.json`."""
    argv = [
        "run",
        "--sitl",
        spec.sitl,
        "--mode",
        spec.mode,
        "--current",
        f"{spec.current_m_s:g}",
        "--mission",
        spec.mission,
        "--speedup",
        f"{spec.speedup:g}",
        "--label",
        spec.label or spec.mode,
        "--out",
        str(out_dir),
    ]
    if spec.config:
        argv += ["--config", spec.config]
    if spec.defaults:
        argv += ["--defaults", spec.defaults]
    rc = _in_netns(argv)
    result_file = out_dir / "result.json"
    if not result_file.exists():
        return RunResult(
            spec.label, spec.mode, spec.mission, spec.current_m_s, False, None, [f"exit {rc}"]
        )
    data = json.loads(result_file.read_text())
    return RunResult(**data)


def variant_specs(
    sitl: str,
    out: Path,
    *,
    currents: Sequence[float],
    mission: str = "lawnmower",
    speedup: float = 1.0,
    variants: Sequence[str] | None = None,
) -> list[tuple[RunSpec, Path]]:
    """The comparison runs: AUTO and each companion variant at each current."""
    out.mkdir(parents=True, exist_ok=True)
    names = list(variants) if variants is not None else ["auto", *COMPANION_VARIANTS]
    specs = []
    for current in currents:
        for name in names:
            config = None
            if name != "auto":
                body = COMPANION_VARIANTS[name]
                if body is not None:
                    slug = name.replace(" ", "_").replace(",", "")
                    cfg = out / f"{slug}.yaml"
                    cfg.write_text(json.dumps(body) + "\n")  # JSON is YAML
                    config = str(cfg)
            slug = f"{mission}_{current:g}_{name}".replace(" ", "_").replace(",", "")
            specs.append(
                (
                    RunSpec(
                        sitl=sitl,
                        mode="auto" if name == "auto" else "companion",
                        current_m_s=current,
                        mission=mission,
                        config=config,
                        label=name,
                        speedup=speedup,
                    ),
                    out / slug,
                )
            )
    return specs


def run_many(specs: Sequence[tuple[RunSpec, Path]], jobs: int) -> list[RunResult]:
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        return list(pool.map(lambda sp: run_isolated(*sp), specs))


def markdown_table(results: Sequence[RunResult]) -> str:
    lines = [
        "| current (m/s) | who | completed | horizontal RMS (m) | max (m) | depth RMS (m) "
        "| mission time (s) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in results:
        m = r.metrics
        if m is None:
            lines.append(f"| {r.current_m_s:g} | {r.label} | no run | | | | |")
            continue
        lines.append(
            f"| {r.current_m_s:g} | {r.label} | {'yes' if r.completed else 'NO'} "
            f"| {m['horizontal_rms_m']:.3f} | {m['horizontal_max_m']:.3f} "
            f"| {m['depth_rms_m']:.3f} | {m['mission_time_s']:.1f} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m sim_bridge.lab.sitl_ardusub", description=__doc__
    )
    sub = parser.add_subparsers(dest="command", required=True)
    one = sub.add_parser("run", help="one run (in a new network namespace)")
    one.add_argument("--sitl", default=os.environ.get(ENV_SITL))
    one.add_argument("--mode", choices=("auto", "companion"), required=True)
    one.add_argument("--config", default=None, help="the companion's YAML")
    one.add_argument("--current", type=float, default=0.5, help="m/s, across the lanes")
    one.add_argument("--mission", choices=sorted(MISSIONS), default="lawnmower")
    one.add_argument("--speedup", type=float, default=1.0)
    one.add_argument("--defaults", default=None, help="ArduPilot parameter file")
    one.add_argument("--label", default="")
    one.add_argument("--out", required=True)
    table = sub.add_parser("table", help="the comparison matrix")
    table.add_argument("--sitl", default=os.environ.get(ENV_SITL))
    table.add_argument("--out", required=True)
    table.add_argument("--currents", default="0,0.5,1.0")
    table.add_argument("--mission", choices=sorted(MISSIONS), default="lawnmower")
    table.add_argument("--variants", default=None, help="comma-separated (default: all)")
    table.add_argument("--jobs", type=int, default=2)
    table.add_argument("--speedup", type=float, default=1.0)
    args = parser.parse_args(argv)
    if not args.sitl or not Path(args.sitl).is_file():
        parser.error(f"--sitl (or {ENV_SITL}) must name the ardusub binary, got {args.sitl!r}")
    if args.command == "run":
        out = Path(args.out).resolve()
        if os.environ.get(_ENV_IN_NETNS) != "1":
            return _in_netns(sys.argv[1:] if argv is None else list(argv))
        spec = RunSpec(
            sitl=str(Path(args.sitl).resolve()),
            mode=args.mode,
            current_m_s=args.current,
            mission=args.mission,
            config=str(Path(args.config).resolve()) if args.config else None,
            label=args.label or args.mode,
            speedup=args.speedup,
            defaults=args.defaults,
        )
        try:
            result = run_once(spec, out)
        except SitlError as exc:
            print(f"sitl_ardusub: {exc}", file=sys.stderr)
            return 1
        (out / "result.json").write_text(json.dumps(asdict(result), indent=1) + "\n")
        print(json.dumps(asdict(result)))
        return 0
    variants = args.variants.split(",") if args.variants else None
    specs = variant_specs(
        str(Path(args.sitl).resolve()),
        Path(args.out).resolve(),
        currents=[float(c) for c in args.currents.split(",")],
        mission=args.mission,
        speedup=args.speedup,
        variants=variants,
    )
    results = run_many(specs, args.jobs)
    print(markdown_table(results))
    return 0 if all(r.metrics is not None for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
