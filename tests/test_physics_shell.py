"""`selos-bridge physics` as a process on loopback UDP: frames in, state lines out, garbage
counted, SIGTERM ends it with a complete log that `report` reads, bad input is one line.

The ArduPilot side here is a stand-in socket sending `protocol.servo_packet`s
(`ArduPilotStandIn`: what SIM_JSON.cpp does, send a frame, wait for the reply, resend it
after a second of silence), so a stall of the loaded machine costs a resend, not the test;
the opt-in tests in test_ardusub_json.py fly the real firmware against the same process.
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
from collections.abc import Callable
from pathlib import Path

import pytest

from companion.logs.reader import read_log
from companion.logs.report import load_runs
from sim_bridge.physics.protocol import servo_packet

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "missions" / "paper.yaml"
WAIT_S = 30.0
#: SIM_JSON resends its last servo packet after this long without a reply (s).
RESEND_S = 1.0
#: The bound on a test's frames, resends included (s): generous for a loaded machine (the
#: 2,000 frames take a second or two), only there so that a physics that never answers
#: fails the test instead of hanging it.
FRAMES_DEADLINE_S = 120.0
#: How long a datagram that must get no reply is listened after (s): a reply coming later
#: would pass unseen, none can fail the test.
QUIET_S = 1.0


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


class ArduPilotStandIn:
    """ArduPilot's side of the JSON link as SIM_JSON.cpp plays it: a servo packet sent, its
    reply awaited, the same packet sent again after each `RESEND_S` of silence, until the
    deadline. The physics answers a resent frame with the reply it gave (no step), so a late
    reply to a resend is that same line again: it is dropped, as SIM_JSON keeps only the
    newest line it has read."""

    def __init__(self, sock: socket.socket, backend: PhysicsProcess) -> None:
        self.sock = sock
        self.backend = backend
        self.resent = 0  # packets sent again: after a silence, or by `resend`
        self.reply: bytes | None = None  # the last reply read
        self._packet = b""  # the last servo packet sent
        self._owed = 0  # servo packets sent whose replies have not been read

    def _send(self, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", self.backend.port))

    def _recv(self, timeout_s: float) -> bytes | None:
        ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        if not ready:
            return None
        data, _ = self.sock.recvfrom(4096)
        return data

    def frame(
        self,
        frame_count: int,
        pwm: tuple[int, ...],
        deadline: float,
        on_silence: Callable[[], None] = lambda: None,
    ) -> bytes:
        """The reply to one frame; fails the test if the physics exits or the deadline
        passes first. `on_silence` runs after each resend."""
        self._packet = servo_packet(400, frame_count, pwm)
        self._send(self._packet)
        self._owed += 1
        while True:
            reply = self._recv(min(RESEND_S, deadline - time.monotonic()))
            if reply is None:
                proc = self.backend.proc
                assert proc.poll() is None, f"the physics exited: {proc.returncode}"
                if time.monotonic() >= deadline:
                    pytest.fail(f"no reply to frame {frame_count} ({self.resent} resent)")
                self._send(self._packet)
                self._owed += 1
                self.resent += 1
                on_silence()
                continue
            self._owed -= 1
            if reply != self.reply:  # else: late, for a resend of the frame before
                self.reply = reply
                return reply

    def resend(self, deadline: float) -> list[bytes]:
        """The last packet again, as after a silence: the replies still owed (every one a
        repeat of the last frame's reply, if the physics does what it says)."""
        self._send(self._packet)
        self._owed += 1
        self.resent += 1
        replies = []
        while self._owed:
            reply = self._recv(deadline - time.monotonic())
            if reply is None:
                pytest.fail(f"{self._owed} replies still owed at the deadline")
            self._owed -= 1
            replies.append(reply)
        return replies

    def quiet(self, data: bytes) -> bytes | None:
        """A datagram that must get no reply: what came back within `QUIET_S` (None)."""
        self._send(data)
        return self._recv(QUIET_S)


@pytest.fixture
def sock() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock  # type: ignore[misc]
    sock.close()


def test_lock_step_over_udp_with_a_log_report_reads(tmp_path: Path, sock: socket.socket) -> None:
    log = tmp_path / "physics.mcap"
    backend = PhysicsProcess("--log", str(log))
    ardupilot = ArduPilotStandIn(sock, backend)
    deadline = time.monotonic() + FRAMES_DEADLINE_S
    try:
        pwm = (1900, 1900, 1700) + (1500,) * 13
        replies = []
        for k in range(2000):  # 5 s at 400 Hz
            if k == 1000:
                # a stall (SIGSTOP): nothing can come back until the stand-in has resent the
                # frame; then the physics wakes to the frame twice and answers both
                backend.proc.send_signal(signal.SIGSTOP)
                cont = lambda: backend.proc.send_signal(signal.SIGCONT)  # noqa: E731
                replies.append(ardupilot.frame(k, pwm, deadline, on_silence=cont))
                assert ardupilot.resent >= 1  # more if the woken physics is slow to answer
            else:
                replies.append(ardupilot.frame(k, pwm, deadline))
        # every frame stepped once, whatever was resent: the times run on by 1/400 s and
        # the 1 ns a frame of `lockstep.TIMESTAMP_BIAS_S`
        times = [json.loads(r)["timestamp"] for r in replies]
        assert times == pytest.approx([(k + 1) * (1 / 400 + 1e-9) for k in range(2000)], abs=1e-9)
        # a resend gets the same line; garbage gets nothing and is counted
        again = ardupilot.resend(deadline)
        assert again and set(again) == {replies[-1]}
        assert ardupilot.quiet(b"not a servo packet") is None
        assert ardupilot.quiet(b"\x1a") is None
        last = json.loads(replies[-1])
        assert last["timestamp"] == pytest.approx(5.0)
        assert last["position"][0] > 4.0 + 3.0  # from (4, 5), full ahead for 5 s
        assert last["position"][2] > 0.0  # the vertical thruster pushed it down
    finally:
        backend.proc.send_signal(signal.SIGCONT)  # if it failed stalled
        rc, err = backend.stop()
    assert rc == 0, err
    # every resend was seen as one (the stall's and the last frame's at least)
    resent = ardupilot.resent
    assert resent >= 2
    summary = backend.lines[-1]
    assert re.search(
        r"5\.0 s of physics time, 2000 frames \(\d+ frames/s, [\d.]+x real time\); "
        rf"{resent} resent, 0 restarts, 2 datagrams ignored$",
        summary,
    ), summary
    run = read_log(log)
    states = [m for _, m in run.topic("/sim/state")]
    assert len(states) == pytest.approx(250, abs=2)  # 50 Hz over 5 s
    assert states[0]["north_m"] == 4.0 and states[-1]["tau_x_n"] > 300.0
    thrusters = [m for _, m in run.topic("/physics/thrusters")]
    assert thrusters[-1]["pwm_us"] == [1900, 1900, 1700]
    stats = [m for _, m in run.topic("/physics/stats")][-1]
    assert stats["frames"] == 2000 and stats["repeated"] == resent and stats["bad_magic"] == 1
    assert stats["short"] == 1
    info = run.topic("/run/info")[0][1]
    assert info["tau_x_max_n"] == 350.0 and info["origin_lat_deg"] == 41.9794
    data = load_runs([log])
    assert len(data.sim_states) == len(states)  # `report` takes it as ground truth


def test_a_restarted_ardupilot_restarts_the_vehicle(sock: socket.socket) -> None:
    backend = PhysicsProcess()
    ardupilot = ArduPilotStandIn(sock, backend)
    deadline = time.monotonic() + FRAMES_DEADLINE_S
    try:
        pwm = (1900, 1900, 1500) + (1500,) * 13
        for k in range(400):
            ardupilot.frame(k, pwm, deadline)
        line = json.loads(ardupilot.frame(0, pwm, deadline))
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
