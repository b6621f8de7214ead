"""MAVProxy's `param` commands against the companion's component, through the bridge.

Real processes over UDP loopback, as in the field: `selos-bridge serve` (two links, ports
the OS assigns), `selos-companion run` on one, MAVProxy (its default modules, MAVFTP
included) on the other. MAVProxy addresses a component other than the autopilot by its
target component: `set target_component 191` (docs/MAVLINK.md "Parameters"); the bridge
routes its requests to the companion's link and the companion's PARAM_VALUEs (no target)
back to every link. Then the companion is restarted: what was set is still set.
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sim_bridge.lab.demo import Proc, bridge_command, companion_command

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"


class MavProxy:
    """MAVProxy as a child process: commands on stdin, its lines read by a thread."""

    def __init__(self, port: int, home: Path) -> None:
        script = Path(sys.executable).with_name("mavproxy.py")
        assert script.is_file(), f"MAVProxy's script is not next to {sys.executable}"
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        self.popen = subprocess.Popen(
            [
                sys.executable, str(script), f"--master=udpout:127.0.0.1:{port}",
                f"--state-basedir={home}", "--source-system=255",
            ],
            cwd=home,
            env={**os.environ, "HOME": str(home)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip
        self._reader = threading.Thread(target=self._pump, daemon=True)
        self._reader.start()

    def _pump(self) -> None:
        assert self.popen.stdout is not None
        for line in self.popen.stdout:
            self.lines.put(line.rstrip("\n"))

    def send(self, command: str) -> None:
        assert self.popen.stdin is not None
        self.popen.stdin.write(command + "\n")
        self.popen.stdin.flush()

    def expect(self, pattern: str, timeout_s: float = 15.0) -> str:
        """The first line (from now on) matching `pattern`; AssertionError at the deadline."""
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                tail = "\n".join(self.seen[-15:])
                raise AssertionError(f"MAVProxy said no {pattern!r} in {timeout_s} s:\n{tail}")
            try:
                line = self.lines.get(timeout=min(remaining, 0.2))
            except queue.Empty:
                continue
            self.seen.append(line)
            if re.search(pattern, line):
                return line

    def close(self) -> None:
        if self.popen.stdin is not None:
            self.popen.stdin.close()
        try:
            self.popen.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
        self._reader.join(timeout=5)
        if self.popen.stdout is not None:
            self.popen.stdout.close()


def bound_ports(bridge: Proc, count: int) -> list[int]:
    """The UDP ports the bridge's `udpin:127.0.0.1:0` links were given (its first lines)."""
    ports = []
    while len(ports) < count:
        line = bridge.wait_line(lambda text: "bound 127.0.0.1:" in text, 20.0)
        assert line is not None, bridge.last_error()
        ports.append(int(line.rsplit(":", 1)[1].rstrip(")")))
    return ports


@pytest.mark.integration
@pytest.mark.slow
def test_mavproxy_lists_reads_sets_and_the_values_survive_a_restart(tmp_path: Path) -> None:
    pytest.importorskip("MAVProxy")
    config = tmp_path / "companion.yaml"
    config.write_text("guidance: {speed_m_s: 1.2}\n")  # the configuration's default
    params = tmp_path / "companion.params.yaml"  # beside it
    bridge = Proc(
        "bridge",
        bridge_command(
            "serve", str(PAPER_YAML), "--link", "udpin:127.0.0.1:0",
            "--link", "udpin:127.0.0.1:0", "--speedup", "1",
        ),
        tmp_path / "bridge.log",
    )  # fmt: skip
    companion: Proc | None = None
    mavproxy: MavProxy | None = None

    def start_companion(name: str) -> Proc:
        return Proc(
            name,
            companion_command("run", "--connect", f"udpout:127.0.0.1:{ports[1]}",
                              "--config", str(config)),
            tmp_path / f"{name}.log",
        )  # fmt: skip

    try:
        ports = bound_ports(bridge, 2)
        assert bridge.wait_line(lambda line: "ready" in line, 20.0), bridge.last_error()
        companion = start_companion("companion")
        mavproxy = MavProxy(ports[0], tmp_path)
        mavproxy.expect(r"Detected vehicle 1:1\b", 30.0)
        mavproxy.expect(r"Detected vehicle 1:191\b", 15.0)  # the companion's heartbeat
        mavproxy.send("set target_component 191")
        mavproxy.send("param fetch")
        # MAVFTP first (the companion NAKs it), then PARAM_REQUEST_LIST: its 18 parameters
        mavproxy.expect(r"Received 18 parameters", 15.0)
        mavproxy.send("param show SEL_SPEED")
        mavproxy.expect(r"^(\S+> )*SEL_SPEED\s+1\.2")  # the configuration's value
        mavproxy.send("param set SEL_SPEED 0.8")
        mavproxy.expect(r"selos: SEL_SPEED = 0\.8 \(guidance\.speed_m_s\): at once")
        mavproxy.send("param fetch SEL_SPEED")
        mavproxy.expect(r"SEL_SPEED = 0\.8000000")
        mavproxy.send("param set SEL_SPEED 25")  # refused: the file's bound, 20 m/s
        mavproxy.expect(r"selos: SEL_SPEED: guidance: speed_m_s must be at most 20 m/s")
        mavproxy.expect(r"Failed to set SEL_SPEED to 25 \(invalid returned value 0\.8")
        mavproxy.send("param set SEL_CUR_POL 1")  # skip
        mavproxy.expect(r"selos: SEL_CUR_POL = 1 skip \(currents\.policy\)")
        # the autopilot's own parameters are still the autopilot's
        mavproxy.send("set target_component 1")
        mavproxy.send("param fetch WPNAV_SPEED")
        mavproxy.expect(r"WPNAV_SPEED = 100\.0")
        assert companion.stop() == 0
        text = params.read_text()
        assert "  speed_m_s: 0.8  # SEL_SPEED" in text and '  policy: "skip"' in text
        companion = start_companion("companion-again")
        mavproxy.send("set target_component 191")
        deadline = time.monotonic() + 30.0
        while True:  # asked again until the new process answers (it starts in a second or so)
            mavproxy.send("param fetch SEL_SPEED")
            try:
                mavproxy.expect(r"SEL_SPEED = ", 2.0)
                break
            except AssertionError:
                if time.monotonic() > deadline:
                    raise
        assert mavproxy.seen[-1].endswith("SEL_SPEED = 0.8000000"), mavproxy.seen[-1]
        mavproxy.send("param fetch SEL_CUR_POL")
        mavproxy.expect(r"SEL_CUR_POL = 1")
    finally:
        if mavproxy is not None:
            mavproxy.close()
        if companion is not None:
            companion.stop()
        bridge.stop()
