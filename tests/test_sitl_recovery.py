"""The companion against the bridge over UDP, broken on purpose (processes, --speedup 20).

An in-test ground station (sysid 255) uploads missions and switches modes on the bridge's
first link; the companion runs `--engage` on the second. For the telemetry pause a relay in
the test process sits between the bridge and the companion and drops everything for a while.
Every check reads the logs: the bridge's ground truth and raw MAVLink, the companion's events.
"""

from __future__ import annotations

import itertools
import json
import select
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.logs.reader import read_log
from companion.logs.report import compute, load_runs
from companion.mavlink.commands import Command, set_mode
from companion.mavlink.enums import SubMode
from companion.mavlink.link import Link, wait_for_autopilot
from companion.mavlink.mission_client import MissionUpload, run_transfer
from companion.missions.files import read_mission
from companion.missions.geodesy import geodetic_from_ned
from companion.missions.model import MAV_CMD_NAV_LOITER_UNLIM, Mission, MissionItem
from sim_bridge.lab.demo import (
    START_TIMEOUT_S,
    Proc,
    bridge_command,
    bridge_ready,
    companion_command,
    companion_port,
)

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"
PAPER_WPL = ROOT / "missions" / "paper.waypoints"
LAT0, LON0 = 41.9794, 2.8214
SPEEDUP = 20.0
#: A deadline against a hang, not a bound: a test here takes 5-15 s of wall time on an idle
#: machine, and was seen to take 57 s with other jobs on both cores (load average 9).
WALL_LIMIT_S = 300.0


def status(line: str) -> dict[str, Any] | None:
    try:
        value = json.loads(line)
    except ValueError:
        return None
    return value if isinstance(value, dict) else None


class Relay:
    """UDP between the bridge (udpout to `port`) and the companion (udpin at `target`)."""

    def __init__(self, target_port: int) -> None:
        self.outer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.outer.bind(("127.0.0.1", 0))
        self.port = self.outer.getsockname()[1]
        self.inner = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.inner.bind(("127.0.0.1", 0))
        self.target = ("127.0.0.1", target_port)
        self.bridge_addr: tuple[str, int] | None = None
        self.paused = threading.Event()
        self.dropped = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.outer, self.inner], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue  # ICMP port unreachable from a peer that is gone
                if self.paused.is_set():
                    self.dropped += 1
                    continue
                try:
                    if sock is self.outer:
                        self.bridge_addr = addr
                        self.inner.sendto(data, self.target)
                    elif self.bridge_addr is not None:
                        self.outer.sendto(data, self.bridge_addr)
                except OSError:
                    self.dropped += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.outer.close()
        self.inner.close()


class Sitl:
    """The bridge, the companion and a ground station, cleaned up by `close()`."""

    def __init__(self, tmp: Path, *, relay: bool = False) -> None:
        self.tmp = tmp
        self.procs: list[Proc] = []
        self.bridges = 0
        # every port is one the system chose, held by its owner for the whole test (the
        # bridge restarts, sending to the same two)
        self.gcs = Link("udpin:127.0.0.1:0", source_system=255, source_component=190)
        assert self.gcs.local_address is not None
        self.gcs_port = self.gcs.local_address[1]
        self.vehicle_s = 0.0  # the bridge's clock, as last heard on the ground station's link
        self.acks: list[Any] = []
        self.relay: Relay | None = None
        self.companion = self._spawn(
            "companion",
            companion_command(
                "run", "--connect", "udpin:127.0.0.1:0", "--engage",
                "--log", str(tmp / "companion.mcap"), "--status-json",
                "--connect-timeout", f"{START_TIMEOUT_S:g}",
            ),
        )  # fmt: skip
        port = companion_port(self.companion, START_TIMEOUT_S)
        assert port is not None, self.companion.last_error()
        self.companion_port = port
        if relay:
            self.relay = Relay(self.companion_port)
        self.start_bridge()
        self.deadline = time.monotonic() + WALL_LIMIT_S

    def _spawn(self, name: str, args: list[str]) -> Proc:
        proc = Proc(name, args, self.tmp / f"{name}.log")
        self.procs.append(proc)
        return proc

    def start_bridge(self) -> None:
        self.bridges += 1
        to_companion = self.relay.port if self.relay else self.companion_port
        self.bridge = self._spawn(
            f"bridge{self.bridges}",
            bridge_command(
                "serve", str(PAPER_YAML), "--link", f"udpout:127.0.0.1:{self.gcs_port}",
                "--link", f"udpout:127.0.0.1:{to_companion}", "--speedup", f"{SPEEDUP:g}",
                "--log", str(self.tmp / f"bridge{self.bridges}.mcap"),
            ),
        )  # fmt: skip
        assert bridge_ready(self.bridge, START_TIMEOUT_S) is not None, self.bridge.last_error()

    def stop_bridge(self) -> None:
        assert self.bridge.stop() == 0

    def drain(self, timeout_s: float = 0.0) -> None:
        """Read everything waiting on the ground station's socket (at 20x the bridge's
        telemetry fills a kernel buffer in about a second of wall time, after which it
        drops what comes next, a COMMAND_ACK included): keep the vehicle clock and the
        acknowledgements."""
        for msg, _ in self.gcs.poll(timeout_s):
            if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                continue
            if hasattr(msg, "time_boot_ms"):
                self.vehicle_s = msg.time_boot_ms / 1000.0
            if msg.get_type() == "COMMAND_ACK":
                self.acks.append(msg)

    def until(self, predicate: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
        """The first companion status for which `predicate` holds (fails at the deadline);
        the ground station's socket is read all the while."""
        while True:
            remaining = self.deadline - time.monotonic()
            assert remaining > 0, "out of time"
            self.drain()
            line = self.companion.wait_line(lambda s: status(s) is not None, min(remaining, 0.05))
            if line is None:
                assert self.companion.popen.poll() is None, self.companion.last_error()
                continue
            st = status(line)
            assert st is not None
            if predicate(st):
                return st

    def wait_vehicle_time(self, seconds: float) -> None:
        """Let `seconds` of the vehicle's clock (time_boot_ms on the ground station's link)
        pass, however fast the loaded machine lets the bridge run."""
        self.drain()
        start = self.vehicle_s
        while self.vehicle_s < start + seconds:
            assert time.monotonic() < self.deadline, "out of time"
            self.drain(0.05)

    def upload(self, mission: Mission) -> None:
        # a udpin link answers whoever spoke last: hear the bridge first
        wait_for_autopilot(self.gcs, timeout_s=START_TIMEOUT_S)
        run_transfer(self.gcs, MissionUpload(mission, own=(255, 190), target=(1, 1)))

    def command(self, command: Command) -> int:
        """Send a COMMAND_LONG as the ground station (resent after 1 s without an answer, as a
        ground station does); the COMMAND_ACK's result."""
        self.drain()
        self.acks.clear()
        end = time.monotonic() + 20.0  # against a hang: answered within a resend or two
        while time.monotonic() < end:
            self.gcs.send(command.message(1, 1, 0))
            resend = time.monotonic() + 1.0
            while time.monotonic() < min(resend, end):
                self.drain(0.05)
                for ack in self.acks:
                    if ack.command == command.command:
                        return int(ack.result)
        raise AssertionError(f"no COMMAND_ACK for {command.label}")

    def finish(self) -> None:
        """Stop the processes (SIGINT: logs closed) and check they exited cleanly."""
        assert self.companion.stop() == 0, self.companion.last_error()
        assert self.bridge.stop() == 0, self.bridge.last_error()

    def events(self) -> list[str]:
        return [
            m["text"] for _, m in read_log(self.tmp / "companion.mcap").topic("/companion/event")
        ]

    def close(self) -> None:
        for proc in self.procs:
            proc.stop(timeout_s=3.0)
        self.gcs.close()
        if self.relay is not None:
            self.relay.close()


@pytest.fixture
def sitl(tmp_path: Path) -> Iterator[Callable[..., Sitl]]:
    made: list[Sitl] = []

    def make(**kwargs: Any) -> Sitl:
        made.append(Sitl(tmp_path, **kwargs))
        return made[-1]

    try:
        yield make
    finally:
        for s in made:
            s.close()


def raw_frames(log_path: Path, direction: str) -> list[tuple[float, Any]]:
    """(vehicle time, message) of the logged frames in one direction."""
    parser = mavlink.MAVLink(None)
    out = []
    for frame in read_log(log_path).mavlink:
        if frame.direction != direction:
            continue
        msgs = parser.parse_buffer(bytearray(frame.data)) or []
        out.extend((frame.log_time_ns / 1e9, m) for m in msgs)
    return out


def wp(status_: dict[str, Any], n: int) -> bool:
    return status_.get("waypoint") is not None and status_["waypoint"] >= n


def complete(status_: dict[str, Any]) -> bool:
    return status_.get("phase") == "complete"


def paper() -> Mission:
    return read_mission(PAPER_WPL)


# --- the tests ---------------------------------------------------------------------------------


def test_pilot_takeover_stops_setpoints_and_return_to_guided_resumes(sitl) -> None:
    s = sitl()
    s.upload(paper())
    s.until(lambda st: wp(st, 2) and st["phase"] == "engaged")
    assert s.command(set_mode(SubMode.MANUAL)) == 0
    s.until(lambda st: st["phase"] == "suspended")
    s.wait_vehicle_time(6.0)  # under the pilot
    assert s.command(set_mode(SubMode.GUIDED)) == 0
    s.until(complete)
    s.finish()

    log = read_log(s.tmp / "companion.mcap")
    events = [(m["t_s"], m["text"]) for _, m in log.topic("/companion/event")]
    (t_off,) = [t for t, e in events if e.startswith("pilot has control (mode MANUAL)")]
    (t_on,) = [t for t, e in events if e.startswith("resumed towards waypoint")]
    assert t_on - t_off > 3.0  # the pilot had it for seconds of vehicle time
    # From the heartbeat that said MANUAL to the return to GUIDED, not one setpoint; the
    # same sample that saw GUIDED again got the first one (vehicle time, the companion's log).
    sent = [m["t_s"] for _, m in log.topic("/companion/setpoint")]
    assert [t for t in sent if t_off < t < t_on] == []  # t_off: the sample before the beat
    assert t_on in sent
    # ... and the companion never asked for GUIDED itself (the bridge's raw log)
    frames_in = raw_frames(s.tmp / "bridge1.mcap", "in")
    (t_manual, _), _ = [
        (t, int(m.param2))
        for t, m in frames_in
        if m.get_type() == "COMMAND_LONG" and m.command == 176 and m.get_srcSystem() == 255
    ]
    asked = [t for t, m in frames_in if m.get_type() == "COMMAND_LONG" and m.command == 176
             and m.get_srcComponent() == 191 and t > t_manual]  # fmt: skip
    assert asked == []
    metrics, _, _ = compute(load_runs([s.tmp / "companion.mcap"]))
    assert metrics is not None and metrics["completed"]


def test_autopilot_restart_mid_mission(sitl) -> None:
    s = sitl()
    s.upload(paper())
    s.until(lambda st: wp(st, 3))
    s.stop_bridge()
    s.start_bridge()  # a new boot: clock from 0, MANUAL, disarmed, no mission, at the start
    s.upload(paper())  # what a real ArduSub keeps in its storage
    s.until(complete)
    s.finish()

    events = s.events()
    assert "autopilot restarted (its clock went back)" in events
    resumed = [e for e in events if e.startswith("resumed towards waypoint")]
    assert resumed and int(resumed[-1].split()[3].split("/")[0]) >= 3  # progress kept
    assert events[-1].startswith("mission complete")
    log = read_log(s.tmp / "companion.mcap")
    times = [m["t_s"] for _, m in log.topic("/guidance/state")]
    assert times == sorted(times)  # the companion's clock went on across the restart
    # the new boot was asked for its streams and armed by --engage
    frames_in = raw_frames(s.tmp / "bridge2.mcap", "in")
    intervals = {int(m.param1) for _, m in frames_in
                 if m.get_type() == "COMMAND_LONG" and m.command == 511}  # fmt: skip
    assert {30, 32} <= intervals
    assert any(m.get_type() == "COMMAND_LONG" and m.command == 400 for _, m in frames_in)


def test_a_telemetry_pause_stops_the_setpoints_and_the_vehicle(sitl) -> None:
    s = sitl(relay=True)
    s.upload(paper())
    s.until(lambda st: wp(st, 2) and st["phase"] == "engaged")
    assert s.relay is not None
    s.relay.paused.set()
    s.until(lambda st: st.get("stale") is True)
    s.wait_vehicle_time(8.0)  # with the stale detection, about 10 s: past the 3 s timeout
    s.relay.paused.clear()
    s.until(lambda st: st.get("stale") is False and st["phase"] == "engaged")
    s.until(complete)
    s.finish()

    events = s.events()
    stale = events.index(
        "telemetry stale: no setpoints until it returns (the autopilot's timeout stops the vehicle)"
    )
    assert events[stale + 1].startswith("telemetry back")
    # the bridge, without setpoints for over 3 s, zeroed the velocity: the vehicle stopped
    # (over ground in surge; the underactuated Girona 500 drifts sideways with the current)
    frames_in = raw_frames(s.tmp / "bridge1.mcap", "in")
    sp_times = [t for t, m in frames_in if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED"]
    gap_start, gap_end = max(itertools.pairwise(sp_times), key=lambda pair: pair[1] - pair[0])
    assert gap_end - gap_start > 5.0
    truth = [m for _, m in read_log(s.tmp / "bridge1.mcap").topic("/sim/state")]
    timed_out = [m for m in truth if gap_start + 4.0 < m["t_s"] < gap_end]
    assert timed_out
    assert max(abs(m["u_m_s"]) for m in timed_out) < 0.05


def test_a_new_mission_uploaded_mid_run_is_followed(sitl) -> None:
    s = sitl()
    s.upload(paper())
    s.until(lambda st: wp(st, 2) and st["phase"] == "engaged")
    detour = [(20.0, 0.0), (30.0, 0.0)]
    home = MissionItem.global_position(seq=0, lat_deg=LAT0, lon_deg=LON0, alt_m=0.0, frame=0)
    items = tuple(
        MissionItem.global_position(seq=i, lat_deg=lat, lon_deg=lon, alt_m=0.0)
        for i, (lat, lon) in enumerate((geodetic_from_ned(n, e, LAT0, LON0) for n, e in detour), 1)
    )
    s.upload(Mission(home=home, items=items))
    s.until(lambda st: st["waypoints"] == 2)
    s.until(complete)
    s.finish()

    events = s.events()
    assert any(e.startswith("mission changed on the autopilot (id") for e in events)
    assert any(e.startswith("new mission of 2 waypoints") for e in events)
    metrics, problem, segments = compute(load_runs([s.tmp / "companion.mcap"]))
    assert problem is None and segments == 2 and metrics is not None and metrics["completed"]
    paths = [m["waypoints_ned_m"] for _, m in read_log(s.tmp / "companion.mcap").topic(
        "/mission/path")]  # fmt: skip
    followed = [c for point in paths[-1][1:] for c in point]
    assert followed == pytest.approx([20.0, 0.0, 30.0, 0.0], abs=0.01)


def with_loiter(mission: Mission, index: int) -> Mission:
    """`mission` with its item `index` (1-based) turned into NAV_LOITER_UNLIM."""
    items = list(mission.items)
    old = items[index - 1]
    items[index - 1] = MissionItem(**{**{f: getattr(old, f) for f in old.__slots__},
                                      "command": MAV_CMD_NAV_LOITER_UNLIM})  # fmt: skip
    return Mission(home=mission.home, items=tuple(items))


def test_a_mission_with_an_unsupported_navigation_command_is_refused(sitl) -> None:
    s = sitl()
    s.upload(with_loiter(paper(), 3))
    refused = s.until(lambda st: "item 3" in (st.get("event") or ""))
    assert refused["event"] == (
        "no mission to follow: refused: mission: item 3: navigation command 17 "
        "(NAV_LOITER_UNLIM) is not supported, only NAV_WAYPOINT (16)"
    )
    s.wait_vehicle_time(6.0)  # time for a setpoint or a mode request, if there were one
    s.finish()
    frames_in = raw_frames(s.tmp / "bridge1.mcap", "in")
    from_companion = [m for _, m in frames_in if m.get_srcComponent() == 191]
    kinds = {m.get_type() for m in from_companion}
    assert "SET_POSITION_TARGET_LOCAL_NED" not in kinds
    assert not [m for m in from_companion if m.get_type() == "COMMAND_LONG" and m.command == 176]
    texts = [m.text for m in from_companion if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("selos: no mission to follow: refused") for t in texts)


def run_tool(args: list[str], log: Path) -> int | None:
    """Run a command-line tool to its end (killed after 60 s, against a hang); its exit
    code."""
    tool = Proc(Path(log).stem, args, log)
    try:
        return tool.popen.wait(timeout=60)
    finally:
        tool.stop(timeout_s=1.0)


def test_upload_then_download_through_the_command_line(tmp_path) -> None:
    bridge = Proc("bridge", bridge_command(
        "serve", str(PAPER_YAML), "--link", "udpin:127.0.0.1:0", "--speedup", "20",
    ), tmp_path / "bridge.log")  # fmt: skip
    try:
        ports = bridge_ready(bridge, START_TIMEOUT_S)
        assert ports is not None, bridge.last_error()
        url = f"udpout:127.0.0.1:{ports[0]}"
        for args in (
            ["upload", str(PAPER_WPL), "--connect", url],
            ["download", str(tmp_path / "back.plan"), "--connect", url],
            ["download", str(tmp_path / "back.waypoints"), "--connect", url],
        ):
            code = run_tool(companion_command(*args), tmp_path / f"{args[0]}.log")
            assert code == 0, (tmp_path / f"{args[0]}.log").read_text()
        assert "uploaded 6 items from" in (tmp_path / "upload.log").read_text()
        assert "downloaded 6 items to" in (tmp_path / "download.log").read_text()
    finally:
        bridge.stop()
    sent = read_mission(PAPER_WPL)
    for name in ("back.plan", "back.waypoints"):
        back = read_mission(tmp_path / name)
        assert [(i.command, i.x, i.y) for i in back.items] == [
            (i.command, i.x, i.y) for i in sent.items
        ]
        assert [i.param2 for i in back.items] == pytest.approx([i.param2 for i in sent.items])


def test_signed_links_need_the_same_key(tmp_path) -> None:
    bridge = Proc("bridge", bridge_command(
        "serve", str(PAPER_YAML), "--link", "udpin:127.0.0.1:0", "--speedup", "20",
        "--signing-key", "correct horse battery staple",
    ), tmp_path / "bridge.log")  # fmt: skip
    try:
        ports = bridge_ready(bridge, START_TIMEOUT_S)
        assert ports is not None, bridge.last_error()
        url = f"udpout:127.0.0.1:{ports[0]}"
        codes = {}
        # the right key is answered at once (20 s: a deadline against a hang); the wrong
        # one is never answered and waits its whole 1 s
        for key, wait_s in (("correct horse battery staple", "20"), ("wrong", "1")):
            codes[key] = run_tool(companion_command(
                "upload", str(PAPER_WPL), "--connect", url, "--timeout", wait_s,
                "--signing-key", key,
            ), tmp_path / "upload.log")  # fmt: skip
            if key == "wrong":
                assert "no autopilot heartbeat" in (tmp_path / "upload.log").read_text()
    finally:
        bridge.stop()
    assert codes == {"correct horse battery staple": 0, "wrong": 1}
