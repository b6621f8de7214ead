"""Mission transfer over real UDP through a bad radio, between the real processes.

Issue 10's radio: 30 % of the datagrams lost, 5 % duplicated, 5 % held back 20-80 ms, both
ways. One round trip each here (about 5-15 s of wall time each, on the wall clock because
the transfer protocol's timeouts are wall-clock ones); the 10-round-trip figure is measured
by `make bench` (`sim_bridge.lab.bench_transfer`).
"""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from companion.missions.files import read_mission, write_mission
from sim_bridge.lab.bench_transfer import (
    BAD_RADIO,
    round_trips,
    start_bridge,
    stop_bridge,
    waypoint_mission,
)
from sim_bridge.lab.demo import child_env
from sim_bridge.mavlink.udp_proxy import UdpProxy

pytestmark = [pytest.mark.integration, pytest.mark.slow]
RADIO = "loss=0.3&dup=0.05&reorder=0.05"


def companion(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "companion.cli", *args],
        capture_output=True, text=True, env=child_env(), timeout=timeout_s, check=False,
    )  # fmt: skip


def test_upload_and_download_commands_get_through_the_bridges_bad_radio(tmp_path) -> None:
    # GIVEN a bridge whose only link is behind docs/BRIDGE.md's bad radio (30 % loss, 5 % dup,
    # 5 % reorder), and a 24-waypoint mission
    mission = waypoint_mission()
    path = tmp_path / "m.waypoints"
    write_mission(path, mission)
    proc, port = start_bridge(f"udpin:127.0.0.1:0?{RADIO}&seed=11")
    try:
        # WHEN the ground-station commands upload it and download it again
        url = f"udpout:127.0.0.1:{port}"
        up = companion("upload", str(path), "--connect", url)
        down = companion("download", str(tmp_path / "back.plan"), "--connect", url)
    finally:
        summary = stop_bridge(proc)
    # THEN both succeed and the file read back holds exactly the uploaded waypoints
    assert up.returncode == 0, up.stderr
    assert down.returncode == 0, down.stderr
    assert "uploaded 25 items" in up.stderr and "downloaded 25 items" in down.stderr
    assert read_mission(tmp_path / "back.plan").items == mission.items
    assert "0 bad frames ignored" in summary


def test_a_round_trip_through_the_lossy_proxy(tmp_path) -> None:
    # The harness of the benchmark: a plain bridge, the radio in a proxy in between.
    proc, port = start_bridge()
    try:
        with UdpProxy(("127.0.0.1", port), BAD_RADIO) as proxy:
            (trip,) = round_trips(proxy.address[1], 1)
            up, down = proxy.up.counters, proxy.down.counters
    finally:
        stop_bridge(proc)
    assert trip.error is None, trip.error
    # the radio really was bad both ways (the down side carries the telemetry too)
    assert up["dropped"] > 0.1 * up["offered"] and down["dropped"] > 0.1 * down["offered"]
    assert up["duplicated"] + down["duplicated"] > 0 and up["held"] + down["held"] > 0


def test_a_hopeless_radio_gives_up_at_the_deadline_with_one_line(tmp_path) -> None:
    # GIVEN a radio that loses half the datagrams each way and a 2 s deadline
    path = tmp_path / "m.waypoints"
    write_mission(path, waypoint_mission())
    proc, port = start_bridge("udpin:127.0.0.1:0?loss=0.5&seed=3")
    try:
        up = companion(
            "upload", str(path), "--connect", f"udpout:127.0.0.1:{port}", "--timeout", "60",
            "--deadline", "2",
        )  # fmt: skip
    finally:
        stop_bridge(proc)
    # THEN exit 1 and one line naming the item waited for and the time spent: at least the
    # 2 s deadline (a timer never fires early), more on a loaded machine, and far from the
    # 60 s default deadline that a lost option would leave (10x the 2 s: a margin for a
    # process starved of the processor, not a measurement)
    assert up.returncode == 1
    last = up.stderr.strip().splitlines()[-1]
    gave_up = re.fullmatch(
        r"selos-companion: error: mission upload: gave up after (\d+\.\d) s \(deadline 2 s\) "
        r"waiting for .* of 25.*items sent.*",
        last,
    )
    assert gave_up is not None, last
    assert 2.0 <= float(gave_up.group(1)) < 20.0, last
