"""The UDP figures of `make bench`: the companion's telemetry-in to setpoint-out latency
and CPU at 20 Hz, in real time, against the bridge over loopback.

The run is `make demo`'s loop (`sim_bridge.lab.demo.run_demo`) at `--speedup 1`: the paper
mission, about 60 s of wall time. The companion measures itself (perf_counter from the
receipt of each LOCAL_POSITION_NED datagram to the send of its setpoint; process CPU time
over wall time) and logs it on `/companion/stats`.

Baseline, measured in the same run: the bare MAVLink work of one cycle with pymavlink
(parse the LOCAL_POSITION_NED frame, pack and send the SET_POSITION_TARGET_LOCAL_NED
datagram on a loopback socket), with no guidance, no bookkeeping and no log: the floor any
pymavlink companion pays.
"""

from __future__ import annotations

import contextlib
import os
import socket
import statistics
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")


def _baseline_cycle_s(samples: int = 2000) -> float:
    """Median wall time of parse-one-frame + pack-and-send-one-setpoint (s)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    class _Sink:
        def write(self, _data: bytes) -> None:
            pass

    vehicle = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=1)
    frame = vehicle.local_position_ned_encode(1234, 1.0, 2.0, 0.0, 0.5, 0.5, 0.0).pack(vehicle)
    parser = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=191)
    out = mavlink.MAVLink(_Sink(), srcSystem=1, srcComponent=191)
    sender = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sink.bind(("127.0.0.1", 0))
        addr = sink.getsockname()
        sink.setblocking(False)
        times = []
        for _ in range(samples):
            t0 = time.perf_counter()
            msgs = parser.parse_buffer(frame)
            assert msgs
            setpoint = out.set_position_target_local_ned_encode(
                1234, 1, 1, 1, 2503, 0, 0, 0, 0.5, 0.5, 0, 0, 0, 0, 0.3, 0
            ).pack(out)
            sender.sendto(setpoint, addr)
            times.append(time.perf_counter() - t0)
            with contextlib.suppress(BlockingIOError):
                sink.recv(512)
        return statistics.median(times)
    finally:
        sender.close()
        sink.close()


def bridge_speedup(requested: float = 20.0, wall_s: float = 6.0, setpoint_hz: float = 0.0) -> float:
    """The vehicle time / wall time a `serve --speedup X` achieves, from time_boot_ms as a
    ground station sees it (median-free: first and last ATTITUDE over `wall_s`).

    With `setpoint_hz` > 0 the client also puts the vehicle in GUIDED, arms it and streams
    velocity setpoints at that wall rate (what `tests/test_bridge_integration.py` checks
    for correctness under load; the rate it achieves is measured here, not there)."""
    from pymavlink import mavutil

    from sim_bridge.lab.demo import MISSIONS, START_TIMEOUT_S, Proc, bridge_command, bridge_ready

    proc = Proc(
        "bridge",
        bridge_command(
            "serve", str(MISSIONS / "paper.yaml"), "--link", "udpin:127.0.0.1:0",
            "--speedup", f"{requested:g}",
        ),
        None,
    )  # fmt: skip
    try:
        ports = bridge_ready(proc, START_TIMEOUT_S)
        if ports is None:
            raise RuntimeError(f"the bridge did not start: {proc.last_error()}")
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{ports[0]}", source_system=255)
        try:
            return _speedup_seen(gcs, wall_s, setpoint_hz)
        finally:
            gcs.close()
    finally:
        proc.stop()


def _speedup_seen(gcs: Any, wall_s: float, setpoint_hz: float) -> float:
    """`bridge_speedup`'s measurement, through the ground station connection `gcs`."""
    deadline = time.monotonic() + 20.0
    first = None
    while first is None and time.monotonic() < deadline:
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
        first = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
    if first is None:
        raise RuntimeError("the bridge did not answer")
    if setpoint_hz > 0:
        gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # GUIDED
        gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)  # arm
        first = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=5.0) or first
    t0 = time.monotonic()
    last = first
    beat = t0
    n = 0
    while time.monotonic() - t0 < wall_s:
        if setpoint_hz > 0:
            gcs.mav.set_position_target_local_ned_send(
                0, 1, 1, 1, 2503, 0, 0, 0, 0.8, 0, 0, 0, 0, 0, 0.3, 0
            )
            n += 1
            while (msg := gcs.recv_match(blocking=False)) is not None:
                if msg.get_type() == "ATTITUDE":
                    last = msg
            time.sleep(max(0.0, t0 + n / setpoint_hz - time.monotonic()))
        else:
            msg = gcs.recv_match(type="ATTITUDE", blocking=True, timeout=0.5)
            if msg is not None:
                last = msg
        if time.monotonic() - beat >= 0.5:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
            beat = time.monotonic()
    wall = time.monotonic() - t0
    return float((last.time_boot_ms - first.time_boot_ms) / 1000.0 / wall)


def udp_figures(out_dir: Path) -> list[dict[str, Any]]:
    """Run the real-time loop and return the benchmark rows."""
    from companion.logs.reader import read_log
    from sim_bridge.lab.demo import run_demo

    baseline_s = _baseline_cycle_s()
    result = run_demo(out_dir, speedup=1.0, timeout_s=150.0, figures=False)
    stats = read_log(out_dir / "companion.mcap").topic("/companion/stats")
    if not stats:
        raise RuntimeError(f"{out_dir / 'companion.mcap'}: no /companion/stats message")
    final = stats[-1][1]
    median_ms = float(final["latency_median_ms"])
    p99_ms = float(final["latency_p99_ms"])
    cpu = float(final["cpu_percent"])
    completed = bool((result.metrics or {}).get("completed"))
    achieved = bridge_speedup(20.0)
    loaded = bridge_speedup(20.0, setpoint_hz=200.0)
    return [
        {
            "figure": "bridge --speedup 20, achieved",
            "value": achieved,
            "unit": "x (vehicle time / wall time, from time_boot_ms)",
            "target": ">= 20x",
            "baseline": 20.0,
            "ratio": 20.0 / achieved,
        },
        {
            "figure": "bridge --speedup 20 in GUIDED, 200 Hz (wall) of setpoints",
            "value": loaded,
            "unit": "x (vehicle time / wall time, from time_boot_ms)",
            "target": ">= 19x (within 5 %)",
            "baseline": 20.0,
            "ratio": 20.0 / loaded,
        },
        {
            "figure": "companion latency at 20 Hz, real time (median)",
            "value": median_ms * 1e3,
            "unit": f"µs (p99 {p99_ms * 1e3:.0f} µs; {final['setpoints']} setpoints)",
            "target": "< 1000 µs",
            "baseline": baseline_s * 1e6,
            "ratio": baseline_s * 1e3 / median_ms,
        },
        {
            "figure": "companion CPU at 20 Hz, real time",
            "value": cpu,
            "unit": "% of one core" + ("" if completed else " (mission NOT completed)"),
            "target": "< 5 %",
            "baseline": 100.0 * baseline_s * 20.0,
            "ratio": 100.0 * baseline_s * 20.0 / cpu if cpu > 0 else float("nan"),
        },
    ]
