"""A minute's outage between the real processes: `selos-bridge serve` and `selos-companion
run` over UDP loopback, with a relay between them (`sim_bridge.mavlink.udp_proxy`) that
drops everything both ways for 60 s of the vehicle's time in the middle of the mission.

The relay reads the vehicle's clock from the telemetry it keeps receiving, so the outage
is in vehicle time whatever the machine's load; the bridge runs at 20x (the minute is 3 s
of wall time). Every port is bound with port 0 by its owner and handed on: the bridge names
its links' ports on stdout, the relay's are its own sockets.
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.logs.reader import read_log
from companion.logs.report import make_report
from sim_bridge.lab.demo import Proc, bridge_command, companion_command
from sim_bridge.mavlink.impair import ImpairSpec, frames, payload_time_boot_ms, time_boot_ms
from sim_bridge.mavlink.udp_proxy import UdpProxy

ROOT = Path(__file__).resolve().parent.parent
OUTAGE_S = 60.0
#: Wall-time deadline of each wait (s): against a hang only, generous for a loaded machine.
DEADLINE_S = 120.0
_BRIDGE_LINK = re.compile(r"link (\d+) \S+ \(bound [\d.]+:(\d+)\)")


def test_frames_and_time_boot_ms_are_read_from_mavlink_2_datagrams() -> None:
    class Sink:
        def write(self, data: bytes) -> None:
            pass

    mav = mavlink.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    attitude = mav.attitude_encode(123_456, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)
    beat = mav.heartbeat_encode(12, 3, 0, 0, 4).pack(mav)
    zero = mav.local_position_ned_encode(0, 0, 0, 0, 0, 0, 0).pack(mav)  # payload trimmed
    setpoint = mav.set_position_target_local_ned_encode(
        987_654, 1, 1, 1, 2503, 0, 0, 0, 0.5, 0.1, 0, 0, 0, 0, 0.3, 0
    ).pack(mav)
    assert [msgid for msgid, _ in frames(beat + attitude + setpoint)] == [0, 30, 84]
    assert payload_time_boot_ms(frames(setpoint)[0][1]) == 987_654
    assert time_boot_ms(beat + attitude + setpoint) == 123_456  # the vehicle's clock only
    assert time_boot_ms(attitude + zero) == 0
    assert time_boot_ms(beat) is None
    assert frames(attitude[:-3]) == []  # a cut frame is no frame


def statuses(proc: Proc, deadline: float) -> Any:
    """The companion's status lines as they come, until the deadline."""
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            pytest.fail("the mission did not complete in time")
        line = proc.wait_line(lambda text: text.startswith("{"), min(remaining, 1.0))
        if line is None:
            if proc.popen.poll() is not None:
                pytest.fail(f"the companion stopped: {proc.last_error()}")
            continue
        yield json.loads(line)


@pytest.mark.integration
def test_a_minute_of_silence_between_the_processes_is_survived(tmp_path: Path) -> None:
    procs: list[Proc] = []
    proxy: UdpProxy | None = None
    events: list[dict[str, Any]] = []
    try:
        bridge = Proc(
            "bridge",
            bridge_command(
                "serve", str(ROOT / "missions" / "paper.yaml"),
                "--link", "udpin:127.0.0.1:0", "--link", "udpin:127.0.0.1:0",
                "--speedup", "20", "--log", str(tmp_path / "bridge.mcap"),
            ),
            tmp_path / "bridge.log",
        )  # fmt: skip
        procs.append(bridge)
        ports: dict[int, int] = {}

        def ready(line: str) -> bool:
            found = _BRIDGE_LINK.search(line)
            if found:
                ports[int(found.group(1))] = int(found.group(2))
            return " ready" in line

        assert bridge.wait_line(ready, DEADLINE_S) is not None, bridge.last_error()
        proxy = UdpProxy(("127.0.0.1", ports[0]), ImpairSpec()).start()
        upload = Proc(
            "upload",
            companion_command(
                "upload", str(ROOT / "missions" / "paper.waypoints"),
                "--connect", f"udpout:127.0.0.1:{ports[1]}", "--timeout", f"{DEADLINE_S:g}",
            ),
            tmp_path / "upload.log",
        )  # fmt: skip
        procs.append(upload)
        assert upload.popen.wait(timeout=DEADLINE_S) == 0, upload.last_error()
        companion = Proc(
            "companion",
            companion_command(
                "run", "--connect", f"udpout:127.0.0.1:{proxy.address[1]}", "--engage",
                "--status-json", "--log", str(tmp_path / "companion.mcap"),
                "--connect-timeout", f"{DEADLINE_S:g}",
            ),
            tmp_path / "companion.log",
        )  # fmt: skip
        procs.append(companion)
        deadline = time.monotonic() + DEADLINE_S
        cut: tuple[float, float] | None = None
        heading_for = None
        for status in statuses(companion, deadline):
            if status["event"] is not None:
                events.append(status)
            if cut is None and status["phase"] == "engaged" and status["waypoint"] == 2:
                # GIVEN the companion on its way to waypoint 2: the link goes silent 2 s on
                cut = (status["t_s"] + 2.0, status["t_s"] + 2.0 + OUTAGE_S)
                heading_for = status["waypoint"]
                proxy.cut(*cut)
            if status["phase"] == "complete":
                break
        assert companion.stop() == 0, companion.last_error()
        assert bridge.stop() == 0, bridge.last_error()
    finally:
        for proc in procs:
            proc.stop(timeout_s=5.0)
        if proxy is not None:
            proxy.stop()
    assert cut is not None and proxy.dropped > 0
    # THEN every setpoint the companion offered during the silence answers a sample from
    # before it (a loaded machine may answer the last ones late), none one from within it,
    # and it steered again after
    during = [answers for t, answers in proxy.offered if cut[0] <= t < cut[1]]
    assert all(answers < cut[0] for answers in during)
    assert max(answers for _, answers in proxy.offered) > cut[1]
    # AND the operator was told, then told it was back and where it was heading
    said = [e["event"] for e in events]
    stale = next(i for i, text in enumerate(said) if text.startswith("telemetry stale"))
    back = next(i for i, text in enumerate(said) if text.startswith("telemetry back after"))
    assert stale < back
    assert float(said[back].split("after ")[1].split(" s")[0]) == pytest.approx(OUTAGE_S, abs=1.0)
    assert f"resumed towards waypoint {heading_for}/5" in said[back:]
    # AND the autopilot held the vehicle's surge over ground at zero from its 3 s timeout
    # (and 3 s for its surge loop) to the end of the silence (the bridge's ground truth)
    truth = read_log(tmp_path / "bridge.mcap").topic("/sim/state")
    held = [m["u_m_s"] for _, m in truth if cut[0] + 6.0 <= m["t_s"] < cut[1]]
    assert len(held) > 100 and max(abs(u) for u in held) < 0.05
    # AND the mission was completed after the outage
    report = make_report(
        [tmp_path / "companion.mcap", tmp_path / "bridge.mcap"], tmp_path, figures=False
    )
    assert report.metrics is not None and report.metrics["completed"], report.problem
