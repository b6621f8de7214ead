"""A current stronger than the vehicle, over UDP: `selos-bridge serve` and `selos-companion
run --engage` as two processes on loopback (--speedup 5), on
`missions/current_against_leg.yaml` (1.5 m/s against the second leg).

An in-test ground station uploads the mission on the bridge's first link. Every check reads
the logs: the bridge's raw MAVLink (what the companion sent: STATUSTEXT, NAMED_VALUE_FLOAT)
and ground truth, the companion's `/guidance/event`, `/guidance/state` and events. Times are
the vehicle's clock. The two policies' runs are made at the same time.

Why 5x, not 20x: a stall of the machine runs the vehicle open loop, on its last setpoint,
for the stall times the speedup. At 20x with other jobs on both cores (load average 10-14)
one run saw 4.4 s of vehicle time without telemetry and held the line only to 1.03 m and
16 degrees; at 5x under the same load the longest gap was 0.06 s (one lost sample), the
line held to 0.10 m and the heading to 4 degrees, against the bounds of 0.5 m and 15
degrees below.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import traceback
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.logs.reader import read_log
from companion.mavlink.link import Link, wait_for_autopilot
from companion.mavlink.mission_client import MissionUpload, run_transfer
from companion.missions.files import read_mission
from companion.missions.waypoints import waypoints_ned_from_mission
from sim_bridge.lab.demo import (
    START_TIMEOUT_S,
    Proc,
    bridge_command,
    bridge_ready,
    companion_command,
    companion_port,
)
from sim_bridge.sim.scenario import load_scenario

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "missions" / "current_against_leg.yaml"
SPEEDUP = 5.0
#: A deadline against a hang, not a bound: a run takes 15-20 s of wall time at 5x.
WALL_LIMIT_S = 120.0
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
    # both listen on ports the system chose, and hold them: the bridge sends to them
    gcs = Link("udpin:127.0.0.1:0", source_system=255, source_component=190)
    assert gcs.local_address is not None
    procs: list[Proc] = []
    try:
        companion = Proc(
            "companion",
            companion_command(
                "run", "--connect", "udpin:127.0.0.1:0", "--engage",
                "--config", str(config), "--log", str(tmp / "companion.mcap"),
                "--status-json", "--connect-timeout", f"{START_TIMEOUT_S:g}",
            ),
            tmp / "companion.log",
        )  # fmt: skip
        procs.append(companion)
        to_companion = companion_port(companion, START_TIMEOUT_S)
        assert to_companion is not None, companion.last_error()
        bridge = Proc(
            "bridge",
            bridge_command(
                "serve", str(SCENARIO), "--link", f"udpout:127.0.0.1:{gcs.local_address[1]}",
                "--link", f"udpout:127.0.0.1:{to_companion}", "--speedup", f"{SPEEDUP:g}",
                "--log", str(tmp / "bridge.mcap"),
            ),
            tmp / "bridge.log",
        )  # fmt: skip
        procs.append(bridge)
        assert bridge_ready(bridge, START_TIMEOUT_S) is not None, bridge.last_error()
        wait_for_autopilot(gcs, timeout_s=START_TIMEOUT_S)
        run_transfer(gcs, MissionUpload(mission, own=(255, 190), target=(1, 1)))
        deadline = time.monotonic() + WALL_LIMIT_S
        while True:
            assert time.monotonic() < deadline, "out of time"
            for _ in gcs.poll(0.0):  # the ground station reads what the vehicle sends it
                pass
            line = companion.wait_line(lambda s: _status(s) is not None, 0.05)
            if line is None:
                assert companion.popen.poll() is None, companion.last_error()
                continue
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
        "nav_t_s": [m["t_s"] for _, m in log.topic("/vehicle/nav")],
        "sent": _frames_from_companion(tmp / "bridge.mcap"),
        "truth": [m for _, m in read_log(tmp / "bridge.mcap").topic("/sim/state")],
    }


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """Both policies' runs, made at the same time (the module waits for one of them)."""
    plans = {"hold": 75.0, "skip": 90.0}  # vehicle seconds: past the leg, to the end

    def run(policy: str) -> dict[str, Any]:
        try:
            return _run(tmp_path_factory.mktemp(policy), policy, plans[policy])
        except BaseException:  # reported by the test that uses the run
            return {"error": traceback.format_exc()}

    with ThreadPoolExecutor(len(plans)) as pool:
        return dict(zip(plans, pool.map(run, plans), strict=True))


def _done(run: dict[str, Any]) -> dict[str, Any]:
    if "error" in run:
        pytest.fail(run["error"])
    return run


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
def test_hold_over_udp_detects_once_warns_the_gcs_and_holds_the_line(runs) -> None:
    run = _done(runs["hold"])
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
    # the estimate went to the ground station once a second of vehicle time: each report
    # (stamped with its sample's time_boot_ms) with the first sample at least 1 s after the
    # one before, so 1 s apart plus at most the longest gap between two samples (a whole
    # millisecond either way for the stamps' rounding); none missing, whatever the load
    cur = [m for _, m in run["sent"]
           if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CUR_SPD"]  # fmt: skip
    gap_ms = 1e3 * max(b - a for a, b in itertools.pairwise(run["nav_t_s"]))
    steps_ms = [b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(cur)]
    assert len(cur) > 30 and all(999 <= d <= 1001 + gap_ms for d in steps_ms), (gap_ms, steps_ms)
    assert cur[-1].value == pytest.approx(1.5, abs=0.05)
    dirs = [m.value for _, m in run["sent"]
            if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CUR_DIR"]  # fmt: skip
    assert min(dirs[-1], 360.0 - dirs[-1]) < 5.0  # towards north


@pytest.mark.slow
def test_skip_over_udp_gives_up_the_leg_and_completes_the_mission(runs) -> None:
    run = _done(runs["skip"])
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
