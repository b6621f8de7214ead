"""The JSON physics' exchange rate (`python -m sim_bridge.lab.bench_physics`): how many of
ArduPilot's frames `selos-bridge physics` answers per second, and what that is in real time
at ArduSub's 400 Hz (docs/MODEL.md §13.4).

1. In process: the median cost of `LockStep.handle` (parse, thrusters, RK4, IMU, the state
   line) over 400 Hz frames of the lawnmower scenario under changing PWM.
2. Over UDP loopback: the physics as its own process and a stand-in for ArduPilot that does
   what SIM_JSON.cpp does (send a frame, wait for its reply, the next), for `--frames`
   frames: frames per second of wall time. ArduSub's own time per frame comes on top in a
   real run (docs/REAL_FIRMWARE.md says what a run sustained).
"""

from __future__ import annotations

import argparse
import re
import signal
import socket
import statistics
import subprocess
import sys
import time
import timeit
from collections.abc import Sequence
from pathlib import Path
from typing import Final

ROOT: Final = Path(__file__).resolve().parents[2]
SCENARIO: Final = ROOT / "missions" / "lawnmower.yaml"
FRAME_RATE_HZ: Final = 400
WAIT_S: Final = 30.0


def _pwm(k: int) -> tuple[int, ...]:
    """A changing command: a slow yaw and dive/climb on top of half ahead."""
    yaw = (k // 800) % 3 - 1
    return (1700 - 100 * yaw, 1700 + 100 * yaw, 1500 + 200 * yaw) + (1500,) * 13


def in_process_us(frames: int = 20000) -> float:
    from sim_bridge.physics.lockstep import LockStep
    from sim_bridge.physics.protocol import servo_packet
    from sim_bridge.physics.shell import PhysicsOptions, physics_config
    from sim_bridge.sim.scenario import load_scenario

    ls = LockStep(physics_config(load_scenario(SCENARIO), PhysicsOptions()))
    packets = iter([servo_packet(FRAME_RATE_HZ, k, _pwm(k)) for k in range(frames * 8)])
    handle = ls.handle
    times = timeit.repeat(lambda: handle(next(packets)), number=frames, repeat=7)
    return statistics.median(times) / frames * 1e6


def over_udp_fps(frames: int) -> float:
    from sim_bridge.physics.protocol import servo_packet

    cmd = [sys.executable, "-m", "sim_bridge.cli", "physics", str(SCENARIO), "--port", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        m = re.search(r"on udp ([\d.]+):(\d+)", line)
        if m is None:
            raise RuntimeError(f"the physics did not start: {line!r}")
        address = (m.group(1), int(m.group(2)))
        packets = [servo_packet(FRAME_RATE_HZ, k, _pwm(k)) for k in range(frames)]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.bind(("127.0.0.1", 0))
            sock.settimeout(WAIT_S)
            for packet in packets[:400]:  # warm-up: the first second
                sock.sendto(packet, address)
                sock.recvfrom(4096)
            started = time.perf_counter()
            for packet in packets[400:]:
                sock.sendto(packet, address)
                sock.recvfrom(4096)
            wall = time.perf_counter() - started
        return (frames - 400) / wall
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(WAIT_S)
        if proc.stdout is not None:
            proc.stdout.close()


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sim_bridge.lab.bench_physics")
    parser.add_argument("--frames", type=int, default=40000, help="frames over UDP")
    args = parser.parse_args(argv)
    us = in_process_us()
    fps = over_udp_fps(args.frames)
    print("| measured | value |")
    print("|---|---|")
    print(f"| LockStep.handle, in process (median) | {us:.1f} us/frame |")
    print(f"|   as real time at {FRAME_RATE_HZ} Hz | {1e6 / us / FRAME_RATE_HZ:.0f}x |")
    print(f"| over UDP loopback, lock-step | {fps:.0f} frames/s |")
    print(f"|   as real time at {FRAME_RATE_HZ} Hz | {fps / FRAME_RATE_HZ:.1f}x |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
