"""The bridge as a child process, and a pymavlink ground station's side of the protocol:
what `tests/test_bridge_integration.py` drives the bridge with (every wait bounded in wall
time, every port one the system chose)."""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from companion.missions.model import Mission, MissionItem

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"
mavlink = mavutil.mavlink
E7_TOLERANCE = 1  # 1e-7 degree


class BridgeProcess:
    """The bridge as a child process; stdout is read by a thread (never blocks the bridge)."""

    last: BridgeProcess | None = None  # the one started last (for failure messages)

    def __init__(self, links: list[str], *args: str, scenario: Path = PAPER_YAML) -> None:
        BridgeProcess.last = self
        cmd = [sys.executable, "-m", "sim_bridge.cli", "serve", str(scenario)]
        for link in links:
            cmd += ["--link", link]
        cmd += list(args)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "MAVLINK20": "1"}
        self.proc = subprocess.Popen(
            cmd,
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._err_reader = threading.Thread(target=self._read_err, daemon=True)
        self._err_reader.start()
        self.ports: dict[int, int] = {}
        deadline = time.monotonic() + 30.0  # against a hang: it starts in a second or two
        while True:
            if time.monotonic() > deadline:
                raise TimeoutError(f"bridge did not get ready: {''.join(self.stdout)!r}")
            line = self._next_line(deadline)
            m = re.search(r"link (\d+) \S+ \((?:bound|from) [\d.]+:(\d+)\)", line)
            if m:
                self.ports[int(m.group(1))] = int(m.group(2))
            if " ready" in line:
                break

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)
            self.stdout.append(line)

    def _read_err(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr.append(line)

    def _next_line(self, deadline: float) -> str:
        while True:
            try:
                return self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None:
                    self._err_reader.join(timeout=5)
                    err = "".join(self.stderr)
                    raise RuntimeError(f"bridge exited ({self.proc.returncode}): {err}") from None
                if time.monotonic() > deadline:
                    raise TimeoutError("bridge did not get ready") from None

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig: int = signal.SIGINT) -> tuple[int, str, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=15)
        self._reader.join(timeout=5)
        self._err_reader.join(timeout=5)
        for pipe in (self.proc.stdout, self.proc.stderr):
            if pipe is not None:
                pipe.close()
        return self.proc.returncode, "".join(self.stdout), "".join(self.stderr)



def listen(opened: list[Any], *, sysid: int = 255, compid: int = 190) -> tuple[Any, int]:
    """A pymavlink endpoint bound to a free port (the bridge sends to it with udpout)."""
    conn = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=sysid, source_component=compid, dialect="ardupilotmega"
    )
    opened.append(conn)
    return conn, int(conn.port.getsockname()[1])


def wait(
    conn: Any,
    kind: str | list[str],
    timeout: float = 5.0,
    cond: Callable[[Any], bool] | None = None,
) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(
            type=kind, blocking=True, timeout=max(0.01, deadline - time.monotonic())
        )
        if msg is not None and (cond is None or cond(msg)):
            return msg
    raise TimeoutError(f"no {kind} within {timeout} s")


def command(conn: Any, cmd: int, *params: float, target: tuple[int, int] = (1, 1)) -> int:
    p = (list(params) + [0.0] * 7)[:7]
    conn.mav.command_long_send(target[0], target[1], cmd, 0, *p)
    ack = wait(conn, "COMMAND_ACK", 3.0, lambda m: m.command == cmd)
    return int(ack.result)


def upload(conn: Any, mission: Mission) -> int:
    """A pymavlink ground station's mission upload (answers the vehicle's requests)."""
    items = mission.all_items()
    conn.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        msg = wait(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5.0)
        if msg.get_type() == "MISSION_ACK":
            return int(msg.type)
        assert (msg.target_system, msg.target_component) == (255, 190)
        it = items[msg.seq]
        conn.mav.mission_item_int_send(
            1, 1, it.seq, it.frame, it.command, it.current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, 0,
        )  # fmt: skip


def download(conn: Any) -> list[MissionItem]:
    conn.mav.mission_request_list_send(1, 1, 0)
    count = wait(conn, "MISSION_COUNT").count
    items = []
    for seq in range(count):
        conn.mav.mission_request_int_send(1, 1, seq, 0)
        m = wait(conn, "MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s)
        items.append(
            MissionItem(
                seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                param3=m.param3, param4=m.param4, x=m.x, y=m.y, z=m.z,
            )
        )  # fmt: skip
    conn.mav.mission_ack_send(1, 1, 0, 0)
    return items


def assert_same_mission(
    got: list[MissionItem], expected: Mission, e7_tolerance: int = E7_TOLERANCE
) -> None:
    want = expected.all_items()
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        assert (g.seq, g.frame, g.command, g.autocontinue) == (
            w.seq,
            w.frame,
            w.command,
            w.autocontinue,
        )
        assert abs(g.x - w.x) <= e7_tolerance and abs(g.y - w.y) <= e7_tolerance
        for a, b in [(g.param1, w.param1), (g.param2, w.param2), (g.param4, w.param4), (g.z, w.z)]:
            assert a == pytest.approx(b, rel=1e-6, abs=1e-6)


def set_param(conn: Any, name: str, value: float) -> float:
    conn.mav.param_set_send(1, 1, name.encode(), value, mavlink.MAV_PARAM_TYPE_REAL32)
    return float(wait(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == name).param_value)


def connect(conn: Any) -> Any:
    hb = conn.wait_heartbeat(timeout=10)
    if hb is None:  # say what the bridge was doing (seen once in five runs under load)
        bridge = BridgeProcess.last
        state = "no bridge" if bridge is None else (
            f"bridge alive: {bridge.alive()}, stdout: {''.join(bridge.stdout)!r}, "
            f"stderr: {''.join(bridge.stderr)!r}"
        )  # fmt: skip
        raise AssertionError(f"no heartbeat from the bridge within 10 s ({state})")
    conn.mav.heartbeat_send(6, 8, 0, 0, 4)  # a GCS heartbeat
    return hb


class LineReader:
    """Lines of a child's stdout, read by a thread; `expect` waits for a pattern."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def expect(self, pattern: str, timeout: float) -> re.Match[str]:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                continue
            self.seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        raise TimeoutError(
            f"no {pattern!r} within {timeout} s; output:\n" + "\n".join(self.seen[-30:])
        )

    def join(self) -> None:
        self._thread.join(timeout=5)
