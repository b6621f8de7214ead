"""`selos-bridge physics` as a process on loopback UDP: frames in, state lines out, garbage
counted, SIGTERM ends it with a complete log that `report` reads, bad input is one line.

The ArduPilot side here is a stand-in socket sending `protocol.servo_packet`s (it does what
SIM_JSON.cpp does: send a frame, wait for the reply, resend after a silence); the opt-in
tests in test_ardusub_json.py fly the real firmware against the same process.
"""

from __future__ import annotations

import json
import re
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from companion.logs.reader import read_log
from companion.logs.report import load_runs
from sim_bridge.physics.protocol import servo_packet

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper.yaml"
WAIT_S = 30.0


class PhysicsProcess:
    """The backend as a child process on a port the OS picks; stdout read by a thread."""

    def __init__(self, *args: str, scenario: Path = PAPER) -> None:
        cmd = [sys.executable, "-m", "sim_bridge.cli", "physics", str(scenario), "--port", "0"]
        self.proc = subprocess.Popen(
            [*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        deadline = time.monotonic() + WAIT_S
        self.port = 0
        while not self.port:
            assert time.monotonic() < deadline, f"no port announced: {self.lines}"
            assert self.proc.poll() is None, self.proc.stderr.read() if self.proc.stderr else ""
            for line in list(self.lines):
                m = re.search(r"on udp 127\.0\.0\.1:(\d+)", line)
                if m:
                    self.port = int(m.group(1))
            time.sleep(0.02)

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def stop(self) -> tuple[int, str]:
        self.proc.send_signal(signal.SIGTERM)
        rc = self.proc.wait(WAIT_S)
        self._reader.join(WAIT_S)
        assert self.proc.stdout is not None and self.proc.stderr is not None
        err = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()
        return rc, err


def _exchange(sock: socket.socket, port: int, data: bytes) -> bytes | None:
    """Send one datagram and wait (bounded) for one reply; None if none comes."""
    sock.sendto(data, ("127.0.0.1", port))
    ready, _, _ = select.select([sock], [], [], 2.0)
    if not ready:
        return None
    reply, _ = sock.recvfrom(4096)
    return reply


@pytest.fixture
def ardupilot() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock  # type: ignore[misc]
    sock.close()


def test_lock_step_over_udp_with_a_log_report_reads(
    tmp_path: Path, ardupilot: socket.socket
) -> None:
    log = tmp_path / "physics.mcap"
    backend = PhysicsProcess("--log", str(log))
    try:
        pwm = (1900, 1900, 1700) + (1500,) * 13
        replies = []
        for k in range(2000):  # 5 s at 400 Hz
            reply = _exchange(ardupilot, backend.port, servo_packet(400, k, pwm))
            assert reply is not None, f"no reply to frame {k}"
            replies.append(reply)
        # a resend gets the same line; garbage gets nothing and is counted
        assert _exchange(ardupilot, backend.port, servo_packet(400, 1999, pwm)) == replies[-1]
        assert _exchange(ardupilot, backend.port, b"not a servo packet") is None
        assert _exchange(ardupilot, backend.port, b"\x1a") is None
        last = json.loads(replies[-1])
        assert last["timestamp"] == pytest.approx(5.0)
        assert last["position"][0] > 4.0 + 3.0  # from (4, 5), full ahead for 5 s
        assert last["position"][2] > 0.0  # the vertical thruster pushed it down
    finally:
        rc, err = backend.stop()
    assert rc == 0, err
    summary = backend.lines[-1]
    assert re.search(r"5\.0 s of physics time, 2000 frames \(\d+ frames/s, [\d.]+x real time\); "
                     r"1 resent, 0 restarts, 2 datagrams ignored$", summary), summary  # fmt: skip
    run = read_log(log)
    states = [m for _, m in run.topic("/sim/state")]
    assert len(states) == pytest.approx(250, abs=2)  # 50 Hz over 5 s
    assert states[0]["north_m"] == 4.0 and states[-1]["tau_x_n"] > 300.0
    thrusters = [m for _, m in run.topic("/physics/thrusters")]
    assert thrusters[-1]["pwm_us"] == [1900, 1900, 1700]
    stats = [m for _, m in run.topic("/physics/stats")][-1]
    assert stats["frames"] == 2000 and stats["repeated"] == 1 and stats["bad_magic"] == 1
    assert stats["short"] == 1
    info = run.topic("/run/info")[0][1]
    assert info["tau_x_max_n"] == 350.0 and info["origin_lat_deg"] == 41.9794
    data = load_runs([log])
    assert len(data.sim_states) == len(states)  # `report` takes it as ground truth


def test_a_restarted_ardupilot_restarts_the_vehicle(ardupilot: socket.socket) -> None:
    backend = PhysicsProcess()
    try:
        pwm = (1900, 1900, 1500) + (1500,) * 13
        for k in range(400):
            assert _exchange(ardupilot, backend.port, servo_packet(400, k, pwm)) is not None
        again = _exchange(ardupilot, backend.port, servo_packet(400, 0, pwm))
        assert again is not None
        line = json.loads(again)
        assert line["timestamp"] == pytest.approx(0.0025, abs=1e-8) and line["position"][
            :2
        ] == pytest.approx([4.0, 5.0], abs=0.01)
    finally:
        rc, err = backend.stop()
    assert rc == 0, err
    assert "1 restarts" in backend.lines[-1]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--port", "70000"], r"--port: expected an integer in \[0, 65535\], got 70000"),
        (["--noise-seed", "-1"], r"--noise-seed: expected an integer in \[0, 2\^63\), got -1"),
        (["--log", "/nonexistent/dir/x.mcap"], r"--log: .*cannot create log"),
    ],
)
def test_bad_options_are_one_line_and_exit_2(args: list[str], message: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "physics", str(PAPER), "--port", "0", *args],
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and re.search(message, lines[0]), proc.stderr


def test_a_port_in_use_is_one_line(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "sim_bridge.cli", "physics", str(PAPER), "--port", str(port)],
            capture_output=True,
            text=True,
            timeout=WAIT_S,
        )
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"selos-bridge: error: --port: cannot bind 127.0.0.1:{port}: Address already in use"
    )


def test_a_bad_scenario_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\n")
    proc = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "physics", str(bad)],
        capture_output=True,
        text=True,
        timeout=WAIT_S,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"selos-bridge: error: {bad}: origin: missing required key"
    ]
