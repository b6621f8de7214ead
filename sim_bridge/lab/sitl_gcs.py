"""The real-SITL harness's ground station and process helpers (shell): one pymavlink TCP link
to ArduSub that heartbeats, records LOCAL_POSITION_NED and drives modes, parameters,
targets and the mission upload; the companion's stderr reader; stopping a child process."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Final

from companion.mavlink.encode import mission_item_int_message  # sets MAVLINK20 first
from companion.missions.model import MissionItem

GCS_URL: Final = "tcp:127.0.0.1:5760"
GCS_SYSID: Final = 255
GCS_COMPID: Final = 190
#: ArduSub custom modes.
MODE_AUTO: Final = 3
MODE_GUIDED: Final = 4
#: type_mask: position only (velocity, acceleration, yaw, yaw_rate ignored).
MASK_POSITION_ONLY: Final = 0b1101_1111_1000
#: type_mask: position and yaw (velocity, acceleration, yaw_rate ignored).
MASK_POSITION_YAW: Final = 0b1001_1111_1000
#: Heartbeats per second of vehicle time (ArduSub's GCS failsafe needs one every few s).
HEARTBEAT_HZ: Final = 1.0
#: EKF_STATUS_REPORT flags: an absolute horizontal position (EKF_POS_HORIZ_ABS), the
#: constant-position mode the EKF is in without one (EKF_CONST_POS_MODE).
EKF_POS_HORIZ_ABS: Final = 16
EKF_CONST_POS_MODE: Final = 128

_T_LINE = re.compile(r"\[\s*(-?[0-9.]+) s\] (\w+): (.*)$")


class SitlError(RuntimeError):
    """The SITL or the ground station did not get to the start of the mission."""


class GroundStation:
    """The ground-station side of a run: one TCP link to the SITL, heartbeats at 1 Hz of
    vehicle time (`speedup` times a second of wall time), and every LOCAL_POSITION_NED
    recorded. Every wait goes through `pump`."""

    def __init__(
        self, url: str = GCS_URL, connect_timeout_s: float = 60.0, speedup: float = 1.0
    ) -> None:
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
        self.yaw_rad: float | None = None
        self.ekf_flags: int | None = None  # the last EKF_STATUS_REPORT's
        self._beat_s = 1.0 / (HEARTBEAT_HZ * speedup)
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
                self._next_beat = now + self._beat_s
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
        elif kind == "ATTITUDE":
            self.yaw_rad = float(msg.yaw)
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
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)

    def wait(self, what: str, condition: Any, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                raise SitlError(f"timed out waiting for {what}")
            self.pump(0.1)

    def position_ok(self) -> bool:
        """Whether the EKF has what ArduSub's GUIDED and AUTO need armed (`Sub::position_ok`):
        an absolute horizontal position, not the constant-position mode."""
        flags = self.ekf_flags
        return flags is not None and ekf_position_ok(flags)

    def command(self, command: int, *params: float) -> None:
        p = (list(params) + [0.0] * 7)[:7]
        self.conn.mav.command_long_send(1, 1, command, 0, *p)

    def set_param(self, name: str, value: float, attempts: int = 30) -> None:
        for _ in range(attempts):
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

    def position_target(
        self, north_m: float, east_m: float, down_m: float, yaw_rad: float | None = None
    ) -> None:
        """A GUIDED position target (LOCAL_NED), with a heading when `yaw_rad` is given."""
        mask = MASK_POSITION_ONLY if yaw_rad is None else MASK_POSITION_YAW
        self.conn.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, mask, north_m, east_m, down_m, 0, 0, 0, 0, 0, 0, yaw_rad or 0.0, 0
        )

    def set_origin(self, lat_deg: float, lon_deg: float, timeout_s: float) -> bool:
        """Ask the EKF to take this origin (SET_GPS_GLOBAL_ORIGIN) until GPS_GLOBAL_ORIGIN
        reports one; whether it is this one (the EKF keeps an origin it set from its GPS)."""
        deadline = time.monotonic() + timeout_s
        lat_e7, lon_e7 = round(lat_deg * 1e7), round(lon_deg * 1e7)
        while self.origin is None:
            if time.monotonic() > deadline:
                raise SitlError("no EKF origin (GPS_GLOBAL_ORIGIN)")
            self.conn.mav.set_gps_global_origin_send(1, lat_e7, lon_e7, 0)
            self.pump(0.3)
            self.command(512, 49)  # REQUEST_MESSAGE GPS_GLOBAL_ORIGIN
            self.pump(0.3)
        lat, lon = self.origin
        return round(lat * 1e7) == lat_e7 and round(lon * 1e7) == lon_e7

    def request_origin(self, timeout_s: float) -> tuple[float, float]:
        deadline = time.monotonic() + timeout_s
        while self.origin is None:
            if time.monotonic() > deadline:
                raise SitlError("no EKF origin (GPS_GLOBAL_ORIGIN)")
            self.command(512, 49)  # REQUEST_MESSAGE GPS_GLOBAL_ORIGIN
            self.pump(0.5)
        return self.origin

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


def ekf_position_ok(flags: int) -> bool:
    """EKF_STATUS_REPORT's flags say an absolute horizontal position, not the
    constant-position mode (ArduSub's test for GUIDED and AUTO once armed)."""
    return bool(flags & EKF_POS_HORIZ_ABS) and not flags & EKF_CONST_POS_MODE


def stop_process(
    proc: subprocess.Popen[Any], sig: int = signal.SIGINT, wait_s: float = 10.0
) -> None:
    """Signal a child and wait; SIGKILL it (by its own handle) if it does not end."""
    if proc.poll() is not None:
        return
    proc.send_signal(sig)
    try:
        proc.wait(wait_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


class LineReader(threading.Thread):
    """A child's output: each line kept (and written to `sink`), and its vehicle time when it
    has one (the companion's `[   12.3 s] state: ...` lines)."""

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
