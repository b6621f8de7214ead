"""A current stronger than the vehicle, over UDP: `selos-bridge serve` and `selos-companion
run --engage` as two processes on loopback (--speedup 20), on
`missions/current_against_leg.yaml` (1.5 m/s against the second leg).

An in-test ground station uploads the mission on the bridge's first link. Every check reads
the logs: the bridge's raw MAVLink (what the companion sent: STATUSTEXT, NAMED_VALUE_FLOAT)
and ground truth, the companion's `/guidance/event`, `/guidance/state` and events. Times are
the vehicle's clock.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.logs.reader import read_log
from companion.mavlink.link import Link, wait_for_autopilot
from companion.mavlink.mission_client import MissionUpload, run_transfer
from companion.missions.files import read_mission
from companion.missions.waypoints import waypoints_ned_from_mission
from sim_bridge.lab.demo import Proc, bridge_command, companion_command, free_udp_ports
from sim_bridge.sim.scenario import load_scenario

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "missions" / "current_against_leg.yaml"
SPEEDUP = 20.0
#: The leg against the current is detected within this much vehicle time of its start.
DETECT_WITHIN_S = 4.0


def _status(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


def _frames_from_companion(bridge_log: Path) -> list[tuple[float, Any]]:
    """(vehicle time, message) of every frame the bridge received (the companion's)."""
    parser = mavlink.MAVLink(None)
    out = []
    for frame in read_log(bridge_log).mavlink:
        if frame.direction == "in":
            for msg in parser.parse_buffer(bytearray(frame.data)) or []:
                out.append((frame.log_time_ns / 1e9, msg))
    return out


def _statustexts(sent: list[tuple[float, Any]]) -> list[tuple[int, str]]:
    """(severity, text) of each STATUSTEXT, MAVLink 2 chunks (same id) joined."""
    texts: list[tuple[int, str]] = []
    chunked: dict[int, int] = {}  # id -> index in texts
    for _, m in sent:
        if m.get_type() != "STATUSTEXT":
            continue
        text = m.text.rstrip("\x00") if isinstance(m.text, str) else m.text.decode()
        if m.id and m.id in chunked:
            sev, so_far = texts[chunked[m.id]]
            texts[chunked[m.id]] = (sev, so_far + text)
            continue
        if m.id:
            chunked[m.id] = len(texts)
        texts.append((int(m.severity), text))
    return texts


def _run(tmp: Path, policy: str, stop_after_s: float) -> dict[str, Any]:
    """Run the loop until the companion's vehicle clock passes `stop_after_s` or the
    mission completes; returns what the logs say."""
    config = tmp / "companion.yaml"
    config.write_text(f"currents: {{policy: {policy}}}\n", encoding="utf-8")
    mission = read_mission(SCENARIO.with_suffix(".waypoints"))  # what a user uploads
    gcs_port, companion_port = free_udp_ports(2)
    gcs = Link(f"udpin:127.0.0.1:{gcs_port}", source_system=255, source_component=190)
    procs: list[Proc] = []
    try:
        companion = Proc(
            "companion",
            companion_command(
                "run", "--connect", f"udpin:127.0.0.1:{companion_port}", "--engage",
                "--config", str(config), "--log", str(tmp / "companion.mcap"),
                "--status-json", "--connect-timeout", "20",
            ),
            tmp / "companion.log",
        )  # fmt: skip
        procs.append(companion)
        assert companion.wait_line(lambda s: _status(s) is not None, 20.0), "no companion"
        bridge = Proc(
            "bridge",
            bridge_command(
                "serve", str(SCENARIO), "--link", f"udpout:127.0.0.1:{gcs_port}",
                "--link", f"udpout:127.0.0.1:{companion_port}", "--speedup", f"{SPEEDUP:g}",
                "--log", str(tmp / "bridge.mcap"),
            ),
            tmp / "bridge.log",
        )  # fmt: skip
        procs.append(bridge)
        assert bridge.wait_line(lambda s: "ready" in s, 20.0), bridge.last_error()
        wait_for_autopilot(gcs, timeout_s=5.0)
        run_transfer(gcs, MissionUpload(mission, own=(255, 190), target=(1, 1)))
        deadline = time.monotonic() + 30.0
        while True:
            remaining = deadline - time.monotonic()
            assert remaining > 0, "out of time"
            line = companion.wait_line(lambda s: _status(s) is not None, remaining)
            assert line is not None, companion.last_error()
            st = _status(line)
            assert st is not None
            if st.get("phase") == "complete" or st.get("t_s", 0.0) > stop_after_s:
                break
        assert companion.stop() == 0, companion.last_error()
        assert bridge.stop() == 0, bridge.last_error()
    finally:
        for proc in procs:
            proc.stop(timeout_s=3.0)
        gcs.close()
    log = read_log(tmp / "companion.mcap")
    return {
        "events": [m for _, m in log.topic("/companion/event")],
        "guidance_events": [m for _, m in log.topic("/guidance/event")],
        "guidance": [m for _, m in log.topic("/guidance/state")],
        "sent": _frames_from_companion(tmp / "bridge.mcap"),
        "truth": [m for _, m in read_log(tmp / "bridge.mcap").topic("/sim/state")],
    }


def test_the_shipped_mission_file_is_the_scenario_s_waypoints() -> None:
    scenario = load_scenario(SCENARIO)
    legs, _ = waypoints_ned_from_mission(
        read_mission(SCENARIO.with_suffix(".waypoints")),
        scenario.origin_lat_deg,
        scenario.origin_lon_deg,
    )
    got = [c for n, e, _, _ in legs for c in (n, e)]
    want = [c for point in scenario.waypoints.points_ne_m for c in point]
    assert got == pytest.approx(want, abs=0.02)  # 1e-7 degree rounding


def _leg_start(events: list[dict[str, Any]], waypoint: str) -> float:
    (t,) = [e["t_s"] for e in events if e["text"].startswith(f"waypoint {waypoint} ")]
    return float(t)


@pytest.mark.slow
def test_hold_over_udp_detects_once_warns_the_gcs_and_holds_the_line(tmp_path: Path) -> None:
    run = _run(tmp_path, "hold", stop_after_s=75.0)
    t_leg = _leg_start(run["events"], "2/3")
    (event,) = run["guidance_events"]  # said once, never flapping
    assert event["kind"] == "infeasible" and event["policy"] == "hold"
    assert event["leg_label"] == "to waypoint 2/3"
    assert 0.0 < event["t_s"] - t_leg <= DETECT_WITHIN_S
    assert event["current_speed_m_s"] == pytest.approx(1.5, abs=0.15)  # 2 s into the leg
    assert event["speed_made_good_m_s"] < 0.1
    # the operator saw it: one STATUSTEXT, severity WARNING, naming the leg and the current
    warnings = [(sev, text) for sev, text in _statustexts(run["sent"]) if "too strong" in text]
    assert len(warnings) == 1
    severity, text = warnings[0]
    assert text == "selos: " + event["text"]
    assert severity == mavlink.MAV_SEVERITY_WARNING
    # hold: on the line (cross-track small), heading against the current, not flapping
    held = [m for m in run["guidance"] if m["holding"]]
    assert held and held[0]["t_s"] == pytest.approx(event["t_s"], abs=0.11)
    late = [m for m in held if m["t_s"] > event["t_s"] + 10.0]
    assert late and max(abs(m["cross_track_m"]) for m in late) < 0.5
    assert all(abs(abs(m["heading_cmd_rad"]) - math.pi) < math.radians(15) for m in late)
    assert all(m["leg"] == held[0]["leg"] for m in held)  # keeps trying the same leg
    # the estimate reached the ground station at 1 Hz of vehicle time
    cur = [(t, m.value) for t, m in run["sent"]
           if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CUR_SPD"]  # fmt: skip
    times = [t for t, _ in cur]
    span = times[-1] - times[0]
    assert len(cur) == pytest.approx(span + 1, abs=2)
    assert cur[-1][1] == pytest.approx(1.5, abs=0.05)
    dirs = [m.value for _, m in run["sent"]
            if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CUR_DIR"]  # fmt: skip
    assert min(dirs[-1], 360.0 - dirs[-1]) < 5.0  # towards north


@pytest.mark.slow
def test_skip_over_udp_gives_up_the_leg_and_completes_the_mission(tmp_path: Path) -> None:
    run = _run(tmp_path, "skip", stop_after_s=90.0)
    texts = [e["text"] for e in run["events"]]
    t_leg = _leg_start(run["events"], "2/3")
    (event,) = run["guidance_events"]
    assert event["kind"] == "infeasible" and event["policy"] == "skip"
    assert 0.0 < event["t_s"] - t_leg <= DETECT_WITHIN_S
    assert any(t.startswith("waypoint 3/3") for t in texts)
    assert _leg_start(run["events"], "3/3") >= event["t_s"]
    assert texts[-1].startswith("mission complete")
    # on its way back from waypoint 1 the vehicle never reached waypoint 2 (10, 0): it was
    # skipped, not made good
    back = [s for s in run["truth"] if s["t_s"] >= t_leg]
    assert min(math.hypot(s["north_m"] - 10.0, s["east_m"]) for s in back) > 5.0
