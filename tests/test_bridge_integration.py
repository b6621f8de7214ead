"""`selos-bridge serve` as a process on loopback UDP, against real clients: a pymavlink ground
station, a second (companion) link, MAVProxy driven on stdin, MAVSDK's MissionRaw, a fuzzer.

Every test starts its own bridge (`python -m sim_bridge.cli serve ...`) on ports the system
chooses (its `udpin:127.0.0.1:0` links, or a client's socket bound to port 0 that it sends
to), bounds every wait in wall time, and stops the process with a signal.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

os.environ["MAVLINK20"] = "1"
from bridge_harness import (
    BridgeProcess,
    LineReader,
    assert_same_mission,
    command,
    connect,
    download,
    listen,
    set_param,
    upload,
    wait,
)
from pymavlink import mavutil

from companion.logs.reader import read_log
from companion.missions.files import read_mission
from companion.missions.model import MissionItem
from sim_bridge.mavlink.codec import mission_current_ids
from sim_bridge.mavlink.serve import MAX_LAG_S, MAX_LAG_VEHICLE_S

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parent.parent
PAPER_YAML = ROOT / "missions" / "paper.yaml"
PAPER_WPL = ROOT / "missions" / "paper.waypoints"
mavlink = mavutil.mavlink
MASK_VELOCITY_YAW = 2503


@pytest.fixture
def start_bridge() -> Iterator[Callable[..., BridgeProcess]]:
    started: list[BridgeProcess] = []

    def start(links: list[str], *args: str, **kwargs: Any) -> BridgeProcess:
        bridge = BridgeProcess(links, *args, **kwargs)
        started.append(bridge)
        return bridge

    yield start
    for bridge in started:
        bridge.stop()


@pytest.fixture
def connections() -> Iterator[list[Any]]:
    """pymavlink connections to close after the test (sockets must not leak)."""
    opened: list[Any] = []
    yield opened
    for conn in opened:
        conn.close()



# --- the ground station acceptance ------------------------------------------------------------


def test_pymavlink_ground_station_upload_download_guided(start_bridge, connections) -> None:
    gcs, port = listen(connections)
    bridge = start_bridge([f"udpout:127.0.0.1:{port}"], "--speedup", "5")
    hb = connect(gcs)
    assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
    assert (hb.type, hb.autopilot, hb.base_mode, hb.custom_mode) == (12, 3, 81, 19)

    # upload the QGC WPL 110 file and download it back identical
    paper = read_mission(PAPER_WPL)
    assert upload(gcs, paper) == mavlink.MAV_MISSION_ACCEPTED
    assert_same_mission(download(gcs), paper, e7_tolerance=0)

    # still water, GUIDED, armed
    assert set_param(gcs, "SIM_CURRENT_SPD", 0.0) == 0.0
    assert command(gcs, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert command(gcs, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    hb = wait(gcs, "HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 1 and m.custom_mode == 4)
    assert hb.base_mode & 128 and hb.base_mode & 8 and hb.system_status == 4

    # stream velocity (0.6, 0.3) m/s with the yaw of that course, as a companion does
    vel = (0.6, 0.3)
    yaw = math.atan2(vel[1], vel[0])
    start = wait(gcs, "LOCAL_POSITION_NED")
    # 20 s of vehicle time (4 s of wall at 5x), and on until the last 5 s of it had
    # setpoints at most 1 s apart: a stall of this process longer than the vehicle's 3 s
    # timeout stops the vehicle, and the checks below are of a vehicle under setpoints
    t_end_ms = start.time_boot_ms + 20_000
    hang_guard = time.monotonic() + 120.0  # a deadline against a hang
    moving = start
    att = None
    sent_ms: list[int] = []  # the vehicle time last seen when each setpoint was sent

    def streamed() -> bool:
        recent = [t for t in sent_ms if t >= moving.time_boot_ms - 5_000]
        gaps = [b - a for a, b in itertools.pairwise(recent)]
        return moving.time_boot_ms >= t_end_ms and bool(recent) and max(gaps, default=0) < 1_000

    while not streamed():
        assert time.monotonic() < hang_guard, "the vehicle clock stopped"
        gcs.mav.set_position_target_local_ned_send(
            0, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, MASK_VELOCITY_YAW, 0, 0, 0, *vel, 0, 0, 0, 0,
            yaw, 0,
        )  # fmt: skip
        sent_ms.append(moving.time_boot_ms)
        deadline = time.monotonic() + 0.04
        while (
            m := gcs.recv_match(
                type=["LOCAL_POSITION_NED", "ATTITUDE"], blocking=True, timeout=0.04
            )
        ) is not None:
            if m.get_type() == "ATTITUDE":
                att = m
            else:
                moving = m
            if time.monotonic() > deadline:
                break
    # The last setpoint reached the vehicle at a vehicle time between the last sample seen
    # before it was sent (not after: the loop reads on after sending) and the first sample
    # after the answer to a command sent behind it (one socket each way: the vehicle reads
    # them in order, and answers in order).
    t_last_setpoint_s = sent_ms[-1] / 1000.0
    assert command(gcs, 512, 148) == mavlink.MAV_RESULT_ACCEPTED  # REQUEST_MESSAGE: harmless
    t_last_setpoint_latest_s = wait(gcs, "LOCAL_POSITION_NED").time_boot_ms / 1000.0
    assert att is not None
    assert (moving.vx, moving.vy) == pytest.approx(vel, abs=0.05)
    assert att.yaw == pytest.approx(yaw, abs=math.radians(1.5))
    # the displacement's direction includes the first turn from north to 26.6 deg, longer in
    # vehicle time when a loaded machine delays the first setpoints: a looser bound than
    # the velocity's, which is checked exactly above
    course = math.atan2(moving.y - start.y, moving.x - start.x)
    assert course == pytest.approx(yaw, abs=math.radians(6.0))
    assert math.hypot(moving.x - start.x, moving.y - start.y) > 10.0

    # the setpoints stop: still moving 2.5 s after the earliest the last one can have
    # arrived, stopped 2 s after the 3 s timeout counted from the latest
    before = wait(
        gcs, "LOCAL_POSITION_NED", 5.0, lambda m: m.time_boot_ms >= (t_last_setpoint_s + 2.5) * 1000
    )
    assert math.hypot(before.vx, before.vy) > 0.5
    after = wait(
        gcs,
        "LOCAL_POSITION_NED",
        5.0,
        lambda m: m.time_boot_ms >= (t_last_setpoint_latest_s + 5.0) * 1000,
    )
    assert math.hypot(after.vx, after.vy) < 0.05
    rc, out, err = bridge.stop()
    assert rc == 0, err
    assert "0 setpoints dropped" in out


# --- AUTO -------------------------------------------------------------------------------------


def test_auto_runs_the_paper_mission_to_the_end(start_bridge, connections, tmp_path: Path) -> None:
    gcs, port = listen(connections)
    log = tmp_path / "auto.mcap"
    bridge = start_bridge([f"udpout:127.0.0.1:{port}"], "--speedup", "20", "--log", str(log))
    connect(gcs)
    paper = read_mission(PAPER_WPL)
    assert upload(gcs, paper) == mavlink.MAV_MISSION_ACCEPTED
    current = wait(gcs, "MISSION_CURRENT")
    mission_id = mission_current_ids(current)[0]
    assert (current.seq, current.total, current.mission_state) == (1, 5, 2)  # NOT_STARTED
    assert mission_id != 0
    assert command(gcs, 176, 1, 3) == mavlink.MAV_RESULT_ACCEPTED  # AUTO
    assert command(gcs, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    reached: list[int] = []
    seqs: list[int] = []
    # the mission takes about 60 s of vehicle time, 3 s of wall; a deadline against a hang
    deadline = time.monotonic() + 120.0
    state = 0
    while state != 5 and time.monotonic() < deadline:
        msg = gcs.recv_match(
            type=["MISSION_ITEM_REACHED", "MISSION_CURRENT"], blocking=True, timeout=1
        )
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ITEM_REACHED":
            reached.append(msg.seq)
        else:
            seqs.append(msg.seq)
            state = msg.mission_state
            assert mission_current_ids(msg)[0] == mission_id
    assert state == 5, "MISSION_STATE_COMPLETE"
    assert reached == [1, 2, 3, 4, 5], "one MISSION_ITEM_REACHED per item"
    assert seqs == sorted(seqs) and seqs[-1] == 5
    rc, _, err = bridge.stop(signal.SIGTERM)
    assert rc == 0, err
    run = read_log(log)
    assert run.complete
    paths = [m["waypoints_ned_m"] for _, m in run.topic("/mission/path")]
    assert len(paths[-1]) == 6 and len(paths[0]) == 5  # uploaded; followed (vehicle first)
    assert [c for p in paths[-1][1:] for c in p] == pytest.approx([c for p in paths[0] for c in p])
    followed = run.topic("/guidance/state")
    assert followed and followed[-1][1]["finished"] and {m["law"] for _, m in followed} == {"llos"}


def test_a_stalled_upload_is_rerequested_and_cancelled_on_the_wall_clock(
    start_bridge, connections
) -> None:
    # at 20x, transfer timeouts still follow the client's clock: re-requests every 0.25 s
    # (mavlink.io's item timeout), the cancel after 8 s
    gcs, port = listen(connections)
    other, other_port = listen(connections, compid=230)
    start_bridge([f"udpout:127.0.0.1:{port}", f"udpout:127.0.0.1:{other_port}"], "--speedup", "20")
    connect(gcs)
    other.wait_heartbeat(timeout=10)
    paper = read_mission(PAPER_WPL)
    assert upload(gcs, paper) == mavlink.MAV_MISSION_ACCEPTED
    gcs.mav.mission_count_send(1, 1, 3, 0)
    wait(gcs, "MISSION_REQUEST_INT", 3.0, lambda m: m.seq == 0)
    home = paper.home
    gcs.mav.mission_item_int_send(
        1, 1, 0, home.frame, home.command, 0, 1, 0, 0, 0, 0, home.x, home.y, 0, 0
    )
    t0 = time.monotonic()
    wait(gcs, "MISSION_REQUEST_INT", 3.0, lambda m: m.seq == 1)
    other.mav.mission_count_send(1, 1, 2, 0)  # another client mid-upload
    assert wait(other, "MISSION_ACK", 3.0).type == mavlink.MAV_MISSION_DENIED
    stamps = []
    while True:
        msg = wait(gcs, ["MISSION_REQUEST_INT", "MISSION_ACK"], 12.0)
        if msg.get_type() == "MISSION_ACK":
            break
        assert msg.seq == 1
        stamps.append(time.monotonic() - t0)
    cancelled_s = time.monotonic() - t0
    assert msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    # Re-requests at most every 0.25 s for 8 s, then the cancel. A timer never fires early,
    # so only bounds a loaded machine cannot break are checked on the wall clock: at most
    # 8 / 0.25 = 32 re-requests (single gaps can look shorter, when one request is received
    # late and the next on time), and the cancel not before 7.5 s. On the vehicle's clock,
    # 20x faster, the gaps would be 0.0125 s.
    assert 1 <= len(stamps) <= 32, stamps
    assert cancelled_s > 7.5
    assert_same_mission(download(gcs), paper, e7_tolerance=0)


# --- several links ------------------------------------------------------------------------------


def test_two_links_route_like_ardupilot(start_bridge, connections) -> None:
    gcs, gcs_port = listen(connections)
    comp, comp_port = listen(connections, sysid=1, compid=191)
    start_bridge(
        [f"udpout:127.0.0.1:{gcs_port}", f"udpout:127.0.0.1:{comp_port}"], "--speedup", "2"
    )
    connect(gcs)
    comp.wait_heartbeat(timeout=10)
    # the companion's heartbeat reaches the ground station through the vehicle
    comp.mav.heartbeat_send(18, 8, 0, 0, 4)
    hb = wait(gcs, "HEARTBEAT", 3.0, lambda m: m.get_srcComponent() == 191)
    assert (hb.get_srcSystem(), hb.type, hb.autopilot) == (1, 18, 8)
    # a command to the companion is forwarded to it, and not acknowledged by the vehicle
    gcs.mav.command_long_send(1, 191, 31000, 0, 1, 2, 3, 4, 5, 6, 7)
    fwd = wait(comp, "COMMAND_LONG", 3.0)
    assert (fwd.command, fwd.get_srcSystem(), fwd.get_srcComponent()) == (31000, 255, 190)
    assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5) is None
    # the companion's commands are answered on its own link
    assert command(comp, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5) is None
    # a broadcast STATUSTEXT from the companion reaches the ground station
    comp.mav.statustext_send(6, b"selos companion up")
    text = wait(gcs, "STATUSTEXT", 3.0, lambda m: m.get_srcComponent() == 191)
    assert text.text == "selos companion up"
    # rates are per link: LOCAL_POSITION_NED at 20 Hz (vehicle time) on the GCS link only
    assert command(gcs, 511, 32, 50_000) == mavlink.MAV_RESULT_ACCEPTED
    gcs.mav.command_long_send(1, 1, 510, 0, 32, 0, 0, 0, 0, 0, 0)
    assert wait(gcs, "MESSAGE_INTERVAL", 3.0).interval_us == 50_000

    def rate(conn: Any) -> float:
        stamps = []
        first = wait(conn, "LOCAL_POSITION_NED").time_boot_ms
        while not stamps or stamps[-1] - first < 5000:
            stamps.append(wait(conn, "LOCAL_POSITION_NED").time_boot_ms)
        return (len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1000.0)

    assert rate(gcs) == pytest.approx(20.0, rel=0.15)
    assert rate(comp) == pytest.approx(3.0, rel=0.15)


# --- robustness ---------------------------------------------------------------------------------


def _fuzz_frames(rng: random.Random) -> list[bytes]:
    """Random bytes, mutated valid frames, misaddressed and unknown messages."""
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    seeds = [
        mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
        mavlink.MAVLink_ping_message(1, 2, 0, 0),
        mavlink.MAVLink_param_request_read_message(1, 1, b"WPNAV_RADIUS", -1),
        mavlink.MAVLink_command_long_message(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0),
        mavlink.MAVLink_mission_request_int_message(1, 1, 2, 0),
        mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 2503, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0
        ),
    ]
    frames = [bytes(m.pack(mav)) for m in seeds]
    out = []
    for _ in range(1500):
        out.append(rng.randbytes(rng.randint(0, 300)))
    for _ in range(1500):
        buf = bytearray(rng.choice(frames))
        for _ in range(rng.randint(1, 3)):
            if not buf:
                break
            op = rng.randrange(4)
            if op == 0:
                buf[rng.randrange(len(buf))] ^= 1 << rng.randrange(8)
            elif op == 1:
                del buf[rng.randrange(len(buf)) :]
            elif op == 2:
                buf.insert(rng.randrange(len(buf) + 1), rng.randrange(256))
            else:
                buf += rng.choice(frames)[: rng.randrange(30)]
        out.append(bytes(buf))
    # valid frames the vehicle must ignore: misaddressed, unknown id, MAVLink 1
    out.append(
        bytes(mavlink.MAVLink_command_long_message(42, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(mav))
    )
    out.append(bytes(mavlink.MAVLink_mission_clear_all_message(1, 77, 0).pack(mav)))
    unknown = bytearray(frames[0])
    unknown[7:10] = b"\x39\x30\x00"
    out.append(bytes(unknown))
    out.append(bytes(seeds[0].pack(mav, force_mavlink1=True)))
    out.append(b"\xfd" * 70000)  # larger than any UDP datagram: refused by the OS, harmless
    return out


def test_fuzzed_links_keep_the_vehicle_answering_and_the_mission_intact(
    start_bridge, connections
) -> None:
    bridge = start_bridge(["udpin:127.0.0.1:0", "udpin:127.0.0.1:0"], "--speedup", "5")
    gcs = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{bridge.ports[0]}",
        source_system=255,
        source_component=190,
        dialect="ardupilotmega",
    )
    connections.append(gcs)
    gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
    connect(gcs)
    paper = read_mission(PAPER_WPL)
    assert upload(gcs, paper) == mavlink.MAV_MISSION_ACCEPTED
    rng = random.Random(20240607)
    sent = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        for i, data in enumerate(_fuzz_frames(rng)):
            for sock, port in ((gcs.port, bridge.ports[0]), (other, bridge.ports[1])):
                try:
                    sock.sendto(data, ("127.0.0.1", port))
                    sent += 1
                except OSError:  # EMSGSIZE for the oversized datagram
                    pass
            if i % 20 == 19:
                time.sleep(0.002)  # paced, so that the kernel does not drop them unread
    assert bridge.alive()
    while gcs.recv_match(blocking=False) is not None:  # what the valid fuzz frames caused
        pass
    # still answering: PING, a command, the mission. The PING waits behind the fuzz the
    # bridge has not read yet, or is lost if that filled its socket's buffer: resent each
    # second, as a client does, until answered (a deadline, against a hang).
    deadline = time.monotonic() + 60.0
    while True:
        gcs.mav.ping_send(123456, 9, 0, 0)
        try:
            pong = wait(gcs, "PING", 1.0, lambda m: m.seq == 9 and m.target_system == 255)
            break
        except TimeoutError:
            assert time.monotonic() < deadline, "the vehicle stopped answering"
    assert pong.time_usec == 123456
    assert command(gcs, 512, 148) == mavlink.MAV_RESULT_ACCEPTED
    assert_same_mission(download(gcs), paper, e7_tolerance=0)
    rc, out, err = bridge.stop()
    assert rc == 0, err
    bad = int(re.search(r"(\d+) bad frames ignored", out).group(1))  # type: ignore[union-attr]
    assert bad > sent // 2, f"{bad} of {sent} datagrams counted as bad frames"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_log_is_complete_after_a_signal(
    start_bridge, connections, tmp_path: Path, sig: int
) -> None:
    gcs, port = listen(connections)
    log = tmp_path / "run.mcap"
    bridge = start_bridge([f"udpout:127.0.0.1:{port}"], "--speedup", "10", "--log", str(log))
    connect(gcs)
    assert command(gcs, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    wait(gcs, "ATTITUDE", 3.0, lambda m: m.time_boot_ms > 10_000)
    rc, _, err = bridge.stop(sig)
    assert rc == 0 and "Traceback" not in err, err
    run = read_log(log)
    assert run.complete
    states = run.topic("/sim/state")
    assert len(states) > 400
    steps = {round((b[0] - a[0]) / 1e6) for a, b in itertools.pairwise(states)}
    assert steps == {20}, "50 Hz of vehicle time"
    assert run.topic("/vehicle/pose") and run.topic("/vehicle/location") and run.topic("/run/info")
    directions = {f.direction for f in run.mavlink}
    assert directions == {"in", "out"}
    parser = mavlink.MAVLink(None)
    kinds = {
        parser.decode(bytearray(f.data)).get_type() for f in run.mavlink if f.direction == "in"
    }
    assert {"HEARTBEAT", "COMMAND_LONG"} <= kinds
    stats = run.topic("/bridge/stats")[-1][1]
    # the achieved rate is a `make bench` figure; here: reported, and never ahead of 10x
    assert stats["speedup_target"] == 10.0 and 0.0 < stats["speedup_achieved"] <= 10.1
    assert stats["t_s"] == pytest.approx(states[-1][1]["t_s"], abs=0.05)


def test_speedup_20_holds_under_load(start_bridge, connections) -> None:
    # GIVEN a ground station and a companion streaming setpoints at 10 Hz of vehicle time
    # (200 Hz wall) with the default telemetry on both links, WHEN run for 4 s of wall time
    # THEN every setpoint is taken and the vehicle clock never runs ahead of 20x. (The rate
    # achieved under this load is a benchmark figure: `make bench` measures it.)
    gcs, gcs_port = listen(connections)
    comp, comp_port = listen(connections, sysid=1, compid=191)
    bridge = start_bridge(
        [f"udpout:127.0.0.1:{gcs_port}", f"udpout:127.0.0.1:{comp_port}"], "--speedup", "20"
    )
    connect(gcs)
    comp.wait_heartbeat(timeout=10)
    assert command(comp, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert command(comp, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    first = wait(gcs, "ATTITUDE")
    while (m := gcs.recv_match(type="ATTITUDE", blocking=False)) is not None:
        first = m  # the newest: what was queued while the commands were answered is older
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 4.0:
        comp.mav.set_position_target_local_ned_send(
            0, 1, 1, 1, MASK_VELOCITY_YAW, 0, 0, 0, 0.8, 0, 0, 0, 0, 0, 0.3, 0
        )
        n += 1
        while comp.recv_match(blocking=False) is not None:
            pass
        while gcs.recv_match(blocking=False) is not None:
            pass
        time.sleep(max(0.0, t0 + n * 0.005 - time.monotonic()))
    last = wait(gcs, "ATTITUDE")
    wall = time.monotonic() - t0
    vehicle_s = (last.time_boot_ms - first.time_boot_ms) / 1000.0
    print(f"speedup 20: {vehicle_s:.1f} s of vehicle time in {wall:.1f} s of wall, {n} setpoints")
    # Never ahead of the pacing clock: over the wall time from `first` to `last` (at least
    # `wall`, since `first` was sent before it was read) the vehicle runs 20 times that,
    # plus at most the backlog the bridge had when it sent `first`, which it then catches
    # up (serve.MAX_LAG_S of wall time, at most serve.MAX_LAG_VEHICLE_S of vehicle time).
    backlog_s = min(MAX_LAG_S * 20.0, MAX_LAG_VEHICLE_S)
    assert 0.0 < vehicle_s <= 20.0 * wall + backlog_s + 0.05  # 0.05: one ATTITUDE period
    rc, out, _ = bridge.stop()
    assert rc == 0 and "0 setpoints dropped" in out


def test_signed_links_answer_only_signed_messages(start_bridge, connections) -> None:
    gcs, port = listen(connections)
    start_bridge([f"udpout:127.0.0.1:{port}"], "--signing-key", "correct horse battery staple")
    key = hashlib.sha256(b"correct horse battery staple").digest()
    hb = gcs.wait_heartbeat(timeout=10)
    assert hb.get_header().incompat_flags & 1, "the vehicle signs what it sends"
    gcs.mav.command_long_send(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)  # unsigned: ignored
    assert gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.7) is None
    gcs.setup_signing(key, sign_outgoing=True)
    assert command(gcs, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--link", "tcp:127.0.0.1:5760"], "--link 'tcp:127.0.0.1:5760': expected udpin"),
        (["--speedup", "0"], "--speedup"),
        (["--log", "/nonexistent/dir/run.mcap"], "--log: /nonexistent/dir/run.mcap: cannot create"),
        (["--signing-key", " "], "--signing-key"),
    ],
)
def test_bad_options_exit_2_with_one_line(args: list[str], match: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "serve", str(PAPER_YAML), *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 2
    assert match in result.stderr and len(result.stderr.strip().splitlines()) == 1


# --- third-party clients ----------------------------------------------------------------------


def test_mavproxy_uploads_and_downloads_the_mission(start_bridge, tmp_path: Path) -> None:
    pytest.importorskip("MAVProxy")
    script = Path(sys.executable).with_name("mavproxy.py")
    assert script.is_file(), f"MAVProxy's script is not next to {sys.executable}"
    port = start_bridge(["udpin:127.0.0.1:0"], "--speedup", "2").ports[0]
    proc = subprocess.Popen(
        [
            sys.executable, str(script), f"--master=udpout:127.0.0.1:{port}",
            "--streamrate=-1", f"--state-basedir={tmp_path}", "--source-system=255",
            "--default-modules=wp,param,mode,arm,cmdlong",
        ],
        cwd=tmp_path,
        env={**os.environ, "HOME": str(tmp_path)},
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )  # fmt: skip
    out = LineReader(proc)

    def send(line: str) -> None:
        assert proc.stdin is not None
        proc.stdin.write(line + "\n")
        proc.stdin.flush()

    try:
        out.expect(r"Detected vehicle 1:1", 20.0)
        out.expect(r"Received (\d+) parameters", 20.0)  # the parameter protocol, no MAVFTP
        send(f"wp load {PAPER_WPL}")
        out.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 15.0)
        send("wp list")
        out.expect(r"Requesting 6 waypoints", 10.0)
        listed = []
        item = r"^(\d+) (\d+) (-?\d+\.\d+) (-?\d+\.\d+) (-?\d+\.\d+) p1="
        for _ in range(6):
            m = out.expect(item, 10.0)
            listed.append((int(m.group(1)), int(m.group(2)), float(m.group(3)), float(m.group(4))))
        paper = read_mission(PAPER_WPL)
        for (cmd, frame, lat, lon), want in zip(listed, paper.all_items(), strict=True):
            assert (cmd, frame) == (want.command, want.frame)
            # MAVProxy truncates (int(x * 1e7)) on upload: within 1e-7 degree
            assert abs(lat - want.lat_deg) <= 1.01e-7 and abs(lon - want.lon_deg) <= 1.01e-7
        saved = tmp_path / "saved.waypoints"
        send(f"wp save {saved}")
        out.expect(r"Saved 6 waypoints to " + re.escape(str(saved)), 10.0)
        # MAVProxy writes 6 decimals (MAVLINK.md "Files"): 5e-7 degree, plus its truncation
        got = read_mission(saved)
        for g, w in zip(got.all_items(), paper.all_items(), strict=True):
            assert abs(g.x - w.x) <= 6 and abs(g.y - w.y) <= 6 and g.command == w.command
        send("param set SIM_CURRENT_SPD 0.25")
        for _ in range(20):  # MAVProxy shows its cache, updated when PARAM_VALUE comes back
            send("param show SIM_CURRENT_SPD")
            value = out.expect(r"SIM_CURRENT_SPD\s+(\S+)", 5.0).group(1)
            if float(value) == 0.25:
                break
            time.sleep(0.25)
        assert float(value) == 0.25
        assert proc.stdin is not None
        proc.stdin.close()  # EOF on its console: MAVProxy stops ('exit' needs requireexit)
        proc.wait(timeout=15)
    finally:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=15)
        if proc.stdin is not None and not proc.stdin.closed:
            proc.stdin.close()
        out.join()
        if proc.stdout is not None:
            proc.stdout.close()


def test_mavsdk_mission_raw_uploads_and_downloads_the_mission(start_bridge) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw.mission_raw import MissionItem as RawItem
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    # the bridge listens on a port it chose; MAVSDK sends to it (its heartbeat first)
    port = start_bridge(["udpin:127.0.0.1:0"], "--speedup", "2").ports[0]
    config = mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    sdk = mavsdk.Mavsdk(config)
    try:
        assert (
            sdk.add_any_connection(f"udpout://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        )
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK saw no autopilot (compid 1)"
        mission = MissionRaw(system)
        paper = read_mission(PAPER_WPL)
        # seq 0 = home ourselves (ArduPilot counts it); MAVSDK's own WPL importer adds a
        # home of its own in front of the file's, so the items are built here. MAVSDK
        # refuses an upload unless exactly one item is current (CURRENT_INVALID): home.
        items = [
            RawItem(
                seq=it.seq, frame=it.frame, command=it.command, current=int(it.seq == 0),
                autocontinue=it.autocontinue, param1=it.param1, param2=it.param2,
                param3=it.param3, param4=it.param4, x=it.x, y=it.y, z=it.z, mission_type=0,
            )
            for it in paper.all_items()
        ]  # fmt: skip
        mission.upload_mission(items)  # raises MissionRawError unless SUCCESS
        down = mission.download_mission()
        got = [
            MissionItem(
                seq=d.seq, frame=d.frame, command=d.command, current=d.current,
                autocontinue=d.autocontinue, param1=d.param1, param2=d.param2,
                param3=d.param3, param4=d.param4, x=d.x, y=d.y, z=d.z,
            )
            for d in down
        ]  # fmt: skip
        assert_same_mission(got, paper, e7_tolerance=0)
    finally:
        sdk.destroy()


def test_a_busy_port_is_bad_input() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        result = subprocess.run(
            [sys.executable, "-m", "sim_bridge.cli", "serve", str(PAPER_YAML),
             "--link", f"udpin:127.0.0.1:{port}"],
            cwd=ROOT,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            capture_output=True,
            text=True,
            timeout=30,
        )  # fmt: skip
    assert result.returncode == 2
    assert f"--link udpin:127.0.0.1:{port}: cannot open: Address already in use" in result.stderr


def test_duration_stops_the_bridge_by_itself(tmp_path: Path) -> None:
    log = tmp_path / "short.mcap"
    result = subprocess.run(
        [sys.executable, "-m", "sim_bridge.cli", "serve", str(PAPER_YAML), "--link",
         "udpin:127.0.0.1:0", "--speedup", "100", "--duration", "30", "--log", str(log)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        capture_output=True,
        text=True,
        timeout=30,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    assert "30.0 s of vehicle time" in result.stdout
    states = read_log(log).topic("/sim/state")
    assert states[-1][1]["t_s"] == pytest.approx(29.98)
    # nobody connected: the vehicle drifted with the paper's current (1 m/s towards NE)
    assert states[-1][1]["north_m"] - states[0][1]["north_m"] == pytest.approx(
        30 / 2**0.5, rel=0.01
    )
