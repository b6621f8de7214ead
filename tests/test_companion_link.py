"""companion.mavlink.link: wire <-> domain translation, the watchdogs and the command tracker."""

from __future__ import annotations

import math
import socket
import struct
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.generator import mavcrc

from companion.errors import ConfigError, MissionError
from companion.mavlink.commands import CommandTracker, set_message_interval, set_mode
from companion.mavlink.encode import (
    heartbeat_message,
    mission_item_int_message,
    setpoint_message,
    statustext_messages,
)
from companion.mavlink.enums import Severity, SubMode
from companion.mavlink.link import Link, PeerWatch, TelemetryWatchdog, check_url
from companion.mavlink.messages import (
    MAV_STATE_ACTIVE,
    VELOCITY_YAW_TYPE_MASK,
    CommandAck,
    GeoOrigin,
    LocalPosition,
    MissionCurrent,
    PeerMessageError,
    decode_attitude,
    decode_heartbeat,
    decode_local_position,
    decode_mission_current,
    decode_origin,
    decode_statustext,
    mission_ack_opaque_id,
    mission_count_opaque_id,
    mission_item_from_message,
)
from companion.missions.model import MissionItem


def wire(msg, src=(1, 1)):
    """`msg` as a peer would receive it: packed by (sysid, compid), parsed back."""
    sender = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    frame = msg.pack(sender)
    parsed = mavlink.MAVLink(None).parse_buffer(frame)
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


def frame_with_payload(msg_id: int, crc_extra: int, payload: bytes, src=(1, 1)):
    """A MAVLink 2 frame of `payload` (extension fields included), parsed by pymavlink."""
    header = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, 0, src[0], src[1],
                         msg_id & 0xFFFF, msg_id >> 16)  # fmt: skip
    crc = mavcrc.x25crc(header[1:] + payload)
    crc.accumulate([crc_extra])
    frame = header + payload + struct.pack("<H", crc.crc)
    parsed = mavlink.MAVLink(None).parse_buffer(bytearray(frame))
    assert parsed is not None and len(parsed) == 1
    return parsed[0]


# --- setpoint ---------------------------------------------------------------------------------


def test_setpoint_is_velocity_and_yaw_in_local_ned_with_mask_2503() -> None:
    msg = wire(
        setpoint_message(
            target_system=1,
            target_component=1,
            time_boot_ms=12_345,
            vel_north_m_s=0.6,
            vel_east_m_s=-0.8,
            yaw_rad=3.5,  # wrapped on the way out
        ),
        src=(1, 191),
    )
    assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    assert (msg.coordinate_frame, msg.type_mask) == (1, 2503)
    assert VELOCITY_YAW_TYPE_MASK == 2503
    # mask bits: position (0-2), acceleration (6-8), yaw_rate (11) ignored; velocity, yaw used
    used = [bit for bit in range(12) if not msg.type_mask & (1 << bit)]
    assert used == [3, 4, 5, 9, 10]  # vx vy vz, force flag (off), yaw
    assert (msg.target_system, msg.target_component, msg.time_boot_ms) == (1, 1, 12_345)
    assert msg.vx == pytest.approx(0.6) and msg.vy == pytest.approx(-0.8) and msg.vz == 0.0
    assert msg.yaw == pytest.approx(3.5 - 2 * math.pi, abs=1e-6)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_setpoint_is_never_encoded(bad: float) -> None:
    with pytest.raises(ValueError, match="non-finite setpoint"):
        setpoint_message(
            target_system=1, target_component=1, time_boot_ms=0,
            vel_north_m_s=0.0, vel_east_m_s=bad, yaw_rad=0.0,
        )  # fmt: skip


# --- telemetry decoding -----------------------------------------------------------------------


def test_local_position_and_attitude_decode_to_si_records() -> None:
    pos = decode_local_position(
        wire(mavlink.MAVLink_local_position_ned_message(1500, 4.0, 5.0, -1.0, 0.7, 0.7, 0.0))
    )
    assert pos == LocalPosition(1500, 4.0, 5.0, -1.0, pytest.approx(0.7), pytest.approx(0.7), 0.0)
    att = decode_attitude(wire(mavlink.MAVLink_attitude_message(1500, 0, 0, -3.5, 0, 0, 0.25)))
    assert att.time_boot_ms == 1500
    assert att.yaw_rad == pytest.approx(2 * math.pi - 3.5, abs=1e-6)  # into (-pi, pi]
    assert att.yaw_rate_rad_s == pytest.approx(0.25)


def test_a_nan_position_is_a_peer_error() -> None:
    msg = wire(mavlink.MAVLink_local_position_ned_message(10, math.nan, 0, 0, 0, 0, 0))
    with pytest.raises(PeerMessageError, match="x is not finite"):
        decode_local_position(msg)


def test_heartbeat_tells_autopilot_mode_and_arming() -> None:
    beat = decode_heartbeat(wire(mavlink.MAVLink_heartbeat_message(12, 3, 81 + 8 + 128, 4, 4, 3)))
    assert beat.is_autopilot and beat.armed and beat.mode == SubMode.GUIDED
    assert beat.guided_and_armed
    gcs = decode_heartbeat(wire(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), (255, 190)))
    assert not gcs.is_autopilot
    own = decode_heartbeat(wire(heartbeat_message(active=True), (1, 191)))
    assert not own.is_autopilot  # the companion: onboard controller, autopilot INVALID
    assert (own.mav_type, own.autopilot, own.system_status) == (18, 8, MAV_STATE_ACTIVE)


def test_mission_current_mission_id_is_read_from_the_extension_bytes() -> None:
    # seq 3, total 6, state 3, mode 1, mission_id 0xDEADBEEF (pymavlink 2.4.50 has no field)
    payload = struct.pack("<HHBBIII", 3, 6, 3, 1, 0xDEADBEEF, 0, 0).rstrip(b"\0")
    msg = frame_with_payload(42, mavlink.MAVLink_mission_current_message.crc_extra, payload)
    current = decode_mission_current(msg)
    assert current == MissionCurrent(seq=3, total=6, mission_id=0xDEADBEEF)
    # truncated by MAVLink 2 (no extensions sent): id 0, "not supported"
    plain = wire(mavlink.MAVLink_mission_current_message(2))
    assert decode_mission_current(plain).mission_id == 0


def test_opaque_ids_of_mission_count_and_ack() -> None:
    count = frame_with_payload(
        44, mavlink.MAVLink_mission_count_message.crc_extra, struct.pack("<HBBBI", 6, 1, 191, 0, 77)
    )
    assert (count.count, mission_count_opaque_id(count)) == (6, 77)
    ack = frame_with_payload(
        47, mavlink.MAVLink_mission_ack_message.crc_extra, struct.pack("<BBBBI", 1, 191, 0, 0, 99)
    )
    assert mission_ack_opaque_id(ack) == 99


def test_origin_in_degrees_and_metres_and_refused_when_unset() -> None:
    origin = decode_origin(
        wire(mavlink.MAVLink_gps_global_origin_message(419_794_000, 28_214_000, -5_000))
    )
    assert origin == GeoOrigin(41.9794, 2.8214, -5.0, "GPS_GLOBAL_ORIGIN")
    with pytest.raises(PeerMessageError, match="no usable origin"):
        decode_origin(wire(mavlink.MAVLink_gps_global_origin_message(0, 0, 0)))


def test_mission_items_int_and_legacy_float_degrees_decode_alike() -> None:
    item = MissionItem.global_position(seq=2, lat_deg=41.9795898, lon_deg=2.8214604, alt_m=-3.0,
                                       param2=0.8)  # fmt: skip
    back = mission_item_from_message(wire(mission_item_int_message(1, 191, item)))
    assert (back.x, back.y, back.command, back.frame) == (item.x, item.y, 16, 3)
    assert back.param2 == pytest.approx(0.8) and back.z == -3.0  # float32 on the wire
    legacy = mavlink.MAVLink_mission_item_message(
        1, 191, 2, 3, 16, 0, 1, 0.0, 0.8, 0.0, 0.0, 41.9795898, 2.8214604, -3.0
    )
    back_legacy = mission_item_from_message(wire(legacy))
    # float32 degrees lose precision (MISSION_ITEM is deprecated for that reason): ~1 m
    assert back_legacy.command == 16 and back_legacy.param2 == pytest.approx(0.8)
    assert abs(back_legacy.x - item.x) < 20 and abs(back_legacy.y - item.y) < 20


def test_a_mission_item_out_of_range_names_the_item() -> None:
    bad = mavlink.MAVLink_mission_item_int_message(
        1, 191, 4, 3, 16, 0, 1, 0, 0, 0, 0, 95 * 10**7, 0, 0
    )
    with pytest.raises(MissionError, match=r"mission item 4: latitude 95\.0 deg"):
        mission_item_from_message(wire(bad))


def test_short_statustext_is_one_ascii_message() -> None:
    (msg,) = statustext_messages(Severity.NOTICE, "é" + "x" * 20, 7)
    msg = wire(msg)
    severity, text = decode_statustext(msg)
    assert severity == 5 and text == "?" + "x" * 20
    assert (msg.id, msg.chunk_seq) == (0, 0)


def test_long_statustext_is_sent_in_chunks_nothing_lost() -> None:
    # GIVEN a refusal that names its item past byte 50 (what review found cut off)
    text = "selos: no mission to follow: refused: mission: item 3: NAV_LOITER_UNLIM (17)"
    msgs = [wire(m) for m in statustext_messages(Severity.ERROR, text, 9)]
    # THEN two chunks with one id, in order, that reassemble to the whole text
    assert [(m.id, m.chunk_seq) for m in msgs] == [(9, 0), (9, 1)]
    assert "".join(decode_statustext(m)[1] for m in msgs) == text


def test_statustext_filling_its_last_chunk_gets_a_terminator() -> None:
    msgs = [wire(m) for m in statustext_messages(Severity.INFO, "y" * 100, 1)]
    assert [m.chunk_seq for m in msgs] == [0, 1, 2]
    assert decode_statustext(msgs[-1])[1] == ""


@pytest.mark.parametrize(
    "url",
    [
        "udpin:127.0.0.1:14550", "udpin:127.0.0.1:0", "udp:0.0.0.0:0", "udpout:localhost:1",
        "tcp:10.0.0.2:5760", "/dev/ttyACM0",
    ],
)  # fmt: skip
def test_good_urls(url: str) -> None:
    assert check_url(url) == url


@pytest.mark.parametrize(
    "url", ["udp://127.0.0.1:5", "udpin:127.0.0.1", "udpout:h:99999", "udpout:h:0", "tcp:h:0", "x"]
)
def test_bad_urls_are_config_errors_naming_the_option(url: str) -> None:
    with pytest.raises(ConfigError, match="--connect"):
        check_url(url)


def test_udpin_port_0_binds_a_port_the_system_chooses_and_the_url_names_it() -> None:
    link = Link("udpin:127.0.0.1:0", source_system=1, source_component=191)
    try:
        address = link.local_address
        assert address is not None and address[0] == "127.0.0.1" and address[1] != 0
        assert link.url == f"udpin:127.0.0.1:{address[1]}"
        # it is bound: a datagram sent to the named port arrives
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer:
            frame = heartbeat_message(active=False).pack(mavlink.MAVLink(None, 1, 1))
            peer.sendto(frame, address)
            got: list = []
            deadline = time.monotonic() + 10.0  # loopback delivers at once; a deadline
            while not got and time.monotonic() < deadline:
                got += [m.get_type() for m, _ in link.poll(0.1)]
        assert got == ["HEARTBEAT"]
    finally:
        link.close()


# --- watchdogs --------------------------------------------------------------------------------


def feed(wd: TelemetryWatchdog, *, rate_hz: float, speedup: float, n: int, t0=0.0, w0=0.0):
    for i in range(n):
        wd.sample(t0 + i / rate_hz, w0 + i / (rate_hz * speedup))
    return t0 + (n - 1) / rate_hz, w0 + (n - 1) / (rate_hz * speedup)


def test_a_short_wall_stall_at_20x_is_not_stale_by_default() -> None:
    # a simulator pausing 0.15 s pauses its vehicle clock too (review: false warnings)
    wd = TelemetryWatchdog(0.5)
    _, w_last = feed(wd, rate_hz=20, speedup=20, n=40)
    assert wd.fresh(w_last + 0.15)
    assert not wd.fresh(w_last + 0.31)


def test_staleness_in_vehicle_time_at_20x() -> None:
    # GIVEN 20 Hz samples from a vehicle running 20x faster than the wall clock
    wd = TelemetryWatchdog(0.5, min_wall_gap_s=0.1)
    _, w_last = feed(wd, rate_hz=20, speedup=20, n=40)
    assert wd.speedup == pytest.approx(20.0)
    # THEN 0.1 s of wall silence is 2 s of vehicle time: stale (min wall gap reached)
    assert wd.fresh(w_last + 0.05)
    assert not wd.fresh(w_last + 0.11)


def test_staleness_at_real_time_needs_the_vehicle_interval() -> None:
    wd = TelemetryWatchdog(0.5, min_wall_gap_s=0.1)
    _, w_last = feed(wd, rate_hz=20, speedup=1, n=40)
    assert wd.fresh(w_last + 0.45)
    assert not wd.fresh(w_last + 0.55)


def test_a_vehicle_time_gap_is_reported_and_resets_the_rate_estimate() -> None:
    wd = TelemetryWatchdog(0.5)
    t_last, w_last = feed(wd, rate_hz=20, speedup=1, n=10)
    assert wd.sample(t_last + 0.05, w_last + 0.05) is None
    assert wd.sample(t_last + 1.05, w_last + 1.05) == pytest.approx(1.0)
    assert wd.speedup == 1.0  # one sample since the gap: no estimate yet


def test_never_fresh_without_samples() -> None:
    assert not TelemetryWatchdog(0.5).fresh(0.0)


def test_peer_watch() -> None:
    watch = PeerWatch(3.0)
    assert not watch.alive(0.0)
    watch.beat(1.0)
    assert watch.alive(3.9) and not watch.alive(4.1)


def test_commands_are_resent_until_acknowledged_and_then_given_up() -> None:
    tracker = CommandTracker(1, 1, timeout_s=0.5, retries=2)
    command = set_mode(SubMode.GUIDED)
    first = tracker.submit(command, 0.0)
    assert (first.command, first.param1, first.param2, first.confirmation) == (176, 1, 4, 0)
    assert tracker.poll(0.4) == ([], [])
    resent, failed = tracker.poll(0.5)
    assert [m.confirmation for m in resent] == [1] and not failed
    resent, _ = tracker.poll(1.0)
    assert [m.confirmation for m in resent] == [2]
    resent, failed = tracker.poll(1.5)
    assert resent == [] and failed[0].describe() == "mode GUIDED: no COMMAND_ACK"
    assert not tracker.pending(command)


def test_one_command_per_id_is_in_flight_so_a_lost_ack_is_resent() -> None:
    # GIVEN two SET_MESSAGE_INTERVALs (command 511 both: an ack cannot say which it answers)
    tracker = CommandTracker(1, 1, timeout_s=0.5, retries=3)
    a = set_message_interval(32, 20.0, "LOCAL_POSITION_NED")
    b = set_message_interval(30, 20.0, "ATTITUDE")
    assert a.params[:2] == (32, 50_000)
    assert tracker.submit(a, 0.0) is not None
    assert tracker.submit(b, 0.0) is None  # queued behind a
    assert tracker.on_ack(CommandAck(511, 5)) is None  # IN_PROGRESS: still in flight
    # WHEN a's ack is lost: a is resent, b still waits (it cannot take a's place)
    resent, _ = tracker.poll(0.5)
    assert [(m.param1, m.confirmation) for m in resent] == [(32, 1)]
    outcome = tracker.on_ack(CommandAck(511, 0))
    assert outcome is not None and outcome.command == a and outcome.accepted
    # THEN b goes out at the next poll, as a first try, and its ack is its own
    resent, _ = tracker.poll(0.52)
    assert [(m.param1, m.confirmation) for m in resent] == [(30, 0)]
    outcome = tracker.on_ack(CommandAck(511, 3))
    assert outcome is not None and outcome.describe() == "ATTITUDE at 20 Hz: UNSUPPORTED"
    assert tracker.on_ack(CommandAck(511, 0)) is None


def test_a_command_given_up_lets_the_next_with_its_id_go() -> None:
    tracker = CommandTracker(1, 1, timeout_s=0.5, retries=0)
    a = set_message_interval(32, 20.0, "LOCAL_POSITION_NED")
    b = set_message_interval(30, 20.0, "ATTITUDE")
    tracker.submit(a, 0.0)
    assert tracker.submit(b, 0.1) is None
    resent, failed = tracker.poll(0.5)  # a: no tries left; b: its turn, in the same poll
    assert [f.command for f in failed] == [a]
    assert [(m.param1, m.confirmation) for m in resent] == [(30, 0)]
    assert tracker.pending(b) and not tracker.pending(a)


def test_a_tcp_link_the_autopilot_closes_connects_again_without_raising() -> None:
    # An autopilot that restarts closes its TCP connection (ArduSub SITL: the companion
    # ended with "internal error: AttributeError" after pymavlink's reconnect gave up).
    # GIVEN a listening "autopilot" that accepts the link and heart-beats once
    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(10.0)  # against a hang
    port = server.getsockname()[1]
    link = Link(f"tcp:127.0.0.1:{port}", source_system=1, source_component=191)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    beat = mavlink.MAVLink_heartbeat_message(12, 3, 0, 19, 3, 3).pack(mav)

    def heard(deadline_s: float = 10.0) -> bool:
        deadline = time.monotonic() + deadline_s
        while time.monotonic() < deadline:
            if any(m.get_type() == "HEARTBEAT" for m, _ in link.poll(0.05)):
                return True
        return False

    try:
        first, _ = server.accept()
        first.sendall(beat)
        assert heard()
        # WHEN it closes the connection (and keeps listening, as a restarted SITL does)
        first.close()
        deadline = time.monotonic() + 10.0
        while not link.down and time.monotonic() < deadline:
            list(link.poll(0.05))
        # THEN the link is down, sending drops without raising, and it connects again
        assert link.down
        link.send(mavlink.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3))
        server.settimeout(0.05)
        second = None
        deadline = time.monotonic() + 10.0  # against a hang; it tries every second
        while second is None and time.monotonic() < deadline:
            list(link.poll(0.05))  # where it connects again
            try:
                second, _ = server.accept()
            except TimeoutError:
                continue
        assert second is not None
        with second:
            second.sendall(beat)
            assert heard() and not link.down
    finally:
        link.close()
        server.close()
