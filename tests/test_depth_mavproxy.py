"""MAVProxy's `position 3 0 1` against `selos-bridge serve`: the vehicle ends 1 m deeper.

Real processes over UDP loopback: the bridge (--speedup 5), MAVProxy as the ground station
(`mode GUIDED`, `arm throttle`, `position 3 0 1`: SET_POSITION_TARGET_LOCAL_NED in BODY_NED,
type_mask 3576, position only), and a pymavlink listener on the bridge's second link that
reads the depth the way a ground station does (LOCAL_POSITION_NED z, GLOBAL_POSITION_INT
relative_alt, SCALED_PRESSURE2) on the vehicle's clock (time_boot_ms).
"""

from __future__ import annotations

import contextlib
import os
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from sim_bridge.lab.demo import START_TIMEOUT_S, Proc, bridge_command, bridge_ready

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"


def wait_for(conn: Any, kind: str, timeout_s: float, cond: Any = None) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and (cond is None or cond(msg)):
            return msg
    raise TimeoutError(f"no {kind} within {timeout_s} s")


@pytest.mark.integration
@pytest.mark.slow
def test_mavproxy_position_3_0_1_ends_one_metre_deeper(tmp_path: Path) -> None:
    pytest.importorskip("MAVProxy")
    script = Path(sys.executable).with_name("mavproxy.py")
    assert script.is_file(), f"MAVProxy's script is not next to {sys.executable}"
    listener = mavutil.mavlink_connection(
        "udpin:127.0.0.1:0", source_system=254, source_component=190, dialect="ardupilotmega"
    )
    listen_port = int(listener.port.getsockname()[1])
    bridge = Proc(
        "bridge",
        bridge_command(
            "serve", str(PAPER_YAML), "--link", "udpin:127.0.0.1:0",
            "--link", f"udpout:127.0.0.1:{listen_port}", "--speedup", "5",
        ),
        tmp_path / "bridge.log",
    )  # fmt: skip
    mavproxy = None
    lines: queue.Queue[str] = queue.Queue()
    reader = None
    try:
        ports = bridge_ready(bridge, START_TIMEOUT_S)
        assert ports is not None, bridge.last_error()
        gcs_port = ports[0]  # the port the bridge bound for MAVProxy
        mavproxy = subprocess.Popen(
            [
                sys.executable, str(script), f"--master=udpout:127.0.0.1:{gcs_port}",
                f"--state-basedir={tmp_path}", "--source-system=255",
                "--default-modules=mode,arm,cmdlong",
            ],
            cwd=tmp_path,
            env={**os.environ, "HOME": str(tmp_path)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip

        def pump() -> None:
            assert mavproxy is not None and mavproxy.stdout is not None
            for line in mavproxy.stdout:
                lines.put(line)

        reader = threading.Thread(target=pump, daemon=True)
        reader.start()

        def send(line: str) -> None:
            assert mavproxy is not None and mavproxy.stdin is not None
            mavproxy.stdin.write(line + "\n")
            mavproxy.stdin.flush()

        deadline = time.monotonic() + 30.0  # against a hang: MAVProxy starts in seconds
        seen: list[str] = []
        while not seen or "Detected vehicle 1:1" not in seen[-1]:
            assert time.monotonic() < deadline, f"MAVProxy saw no vehicle: {seen[-20:]}"
            with contextlib.suppress(queue.Empty):
                seen.append(lines.get(timeout=0.1))
            while listener.recv_msg() is not None:  # read as it comes, so none pile up
                pass
        assert listener.wait_heartbeat(timeout=10) is not None  # its replies need an address
        listener.mav.param_set_send(1, 1, b"SIM_CURRENT_SPD", 0.0, 9)  # still water
        wait_for(listener, "PARAM_VALUE", 5.0, lambda m: m.param_id == "SIM_CURRENT_SPD")
        send("mode GUIDED")
        send("arm throttle")
        wait_for(listener, "HEARTBEAT", 15.0, lambda m: m.custom_mode == 4 and m.base_mode & 128)
        start = wait_for(listener, "LOCAL_POSITION_NED", 5.0)
        assert abs(start.z) < 1e-6  # at the surface
        send("position 3 0 1")
        deepest = 0.0
        shallowest = 0.0
        last = start
        hang_guard = time.monotonic() + 120.0  # 6 s of wall time at 5x; a deadline, no bound
        while last.time_boot_ms < start.time_boot_ms + 30_000:  # 30 s of vehicle time
            assert time.monotonic() < hang_guard, "the vehicle clock stopped"
            last = wait_for(listener, "LOCAL_POSITION_NED", 10.0)
            deepest = max(deepest, last.z)
            shallowest = min(shallowest, last.z)
        assert last.z == pytest.approx(1.0, abs=0.05)
        assert deepest < 1.1 and shallowest >= 0.0
        assert abs(last.x - start.x) == pytest.approx(3.0, abs=1.0)  # 3 m ahead (heading north)
        gpi = wait_for(listener, "GLOBAL_POSITION_INT", 5.0)
        assert gpi.relative_alt == pytest.approx(-1000, abs=60)  # mm, -depth
        listener.mav.command_long_send(1, 1, 511, 0, 137, 100_000, 0, 0, 0, 0, 0)  # 10 Hz
        press = wait_for(listener, "SCALED_PRESSURE2", 10.0)
        # 1013.25 hPa + 1024 kg/m3 * 9.80665 m/s2 * 1 m / 100 = 1013.25 + 100.42 = 1113.67 hPa
        assert press.press_abs == pytest.approx(1113.67, abs=5.5)  # 5.5 hPa: 0.05 m of depth
    finally:
        if mavproxy is not None:
            if mavproxy.stdin is not None:
                mavproxy.stdin.close()
            try:
                mavproxy.wait(timeout=15)
            except subprocess.TimeoutExpired:
                mavproxy.kill()
                mavproxy.wait(timeout=15)
            if reader is not None:
                reader.join(timeout=5)
            if mavproxy.stdout is not None:
                mavproxy.stdout.close()
        bridge.stop()
        listener.close()
