"""The bridge's wire side without sockets: frame decoding, wire <-> domain translation,
routing and link URLs."""

from __future__ import annotations

import math
import random
import struct
from pathlib import Path

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from companion.errors import ConfigError
from companion.mavlink.signing import SignatureChecker
from companion.missions.files import read_mission
from sim_bridge.mavlink.ardusub import VehicleCore
from sim_bridge.mavlink.codec import (
    FrameDecoder,
    mission_current_ids,
    new_mavlink,
    targets,
    to_event,
)
from sim_bridge.mavlink.encode import Outgoing, encode_reply, encode_telemetry
from sim_bridge.mavlink.link import LinkKind, LinkSpec, Router, parse_link_url
from sim_bridge.mavlink.telemetry import Msg
from sim_bridge.mavlink.types import (
    CommandAck,
    CommandRequest,
    MavResult,
    MissionAckOut,
    MissionCountOut,
    MissionItemIn,
    MissionItemOut,
    MissionResult,
    ParamRequestRead,
    Peer,
    PositionTarget,
    Reply,
    SubMode,
)
from sim_bridge.sim.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
PAPER = read_mission(ROOT / "missions" / "paper.waypoints")
GCS = Peer(0, 255, 190)


def gcs_mav() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)


def frame(msg: mavlink2.MAVLink_message, mav: mavlink2.MAVLink | None = None) -> bytes:
    return bytes(msg.pack(mav or gcs_mav()))


HEARTBEAT = frame(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
PARAM_READ = frame(mavlink2.MAVLink_param_request_read_message(1, 1, b"WPNAV_RADIUS", -1))


# --- frames -----------------------------------------------------------------------------------


def test_several_frames_in_one_datagram() -> None:
    dec = FrameDecoder(new_mavlink(1, 1))
    out = dec.decode_datagram(HEARTBEAT + PARAM_READ + HEARTBEAT)
    assert [d.msg.get_type() for d in out] == ["HEARTBEAT", "PARAM_REQUEST_READ", "HEARTBEAT"]
    assert out[1].raw == PARAM_READ and (out[1].sysid, out[1].compid) == (255, 190)


def test_bad_frames_are_counted_and_their_neighbours_kept() -> None:
    dec = FrameDecoder(new_mavlink(1, 1))
    bad_crc = bytearray(PARAM_READ)
    bad_crc[-1] ^= 0xFF
    unknown = bytearray(HEARTBEAT)
    unknown[7:10] = b"\x39\x30\x00"  # msgid 12345: not in the dialect
    datagram = b"junk" + bytes(bad_crc) + HEARTBEAT + bytes(unknown) + PARAM_READ + PARAM_READ[:9]
    out = dec.decode_datagram(datagram)
    assert [d.msg.get_type() for d in out] == ["HEARTBEAT", "PARAM_REQUEST_READ"]
    c = dec.counters
    assert c["bad_frames"] >= 1 and c["unknown_ids"] == 1 and c["truncated"] >= 1
    assert c["junk_bytes"] >= 4 and c["frames"] == 2


def test_mavlink1_frames_are_accepted() -> None:
    mav = gcs_mav()
    v1 = bytes(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav, force_mavlink1=True))
    assert v1[0] == 0xFE
    (out,) = FrameDecoder(new_mavlink(1, 1)).decode_datagram(v1)
    assert out.msg.get_type() == "HEARTBEAT"


def _signed(key: bytes, timestamp: int, sysid: int = 255) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = timestamp
    return frame(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), mav)


def test_signed_links_take_only_correctly_signed_new_frames() -> None:
    key = bytes(range(32))
    dec = FrameDecoder(new_mavlink(1, 1), SignatureChecker(key, 10_000_000))
    good = _signed(key, 9_000_000)
    forged = _signed(bytes(32), 50_000_000)  # wrong key, timestamp far ahead
    stale = _signed(key, 1_000_000, sysid=254)  # a new stream more than 1 min old
    out = dec.decode_datagram(HEARTBEAT + forged + good + good + stale)
    assert [d.raw for d in out] == [good], "the forged frame did not lock the sender out"
    assert (dec.counters["unsigned"], dec.counters["bad_signature"]) == (1, 1)
    assert dec.counters["replayed"] == 2  # the repeated frame and the stale stream
    assert len(dec.decode_datagram(_signed(key, 9_000_001))) == 1


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.integers(0, 3))
@example(b"\xfd\x00\x00\x00\x00\x00", 0)  # a stray header whose id is unknown
def test_no_input_makes_the_decoder_raise(data: bytes, where: int) -> None:
    # random bytes, alone or around a valid frame: never an exception, never a lost frame
    dec = FrameDecoder(new_mavlink(1, 1))
    assert isinstance(dec.decode_datagram(data), list)
    if where == 0:
        out = dec.decode_datagram(data[:50] + HEARTBEAT)
        assert out and out[-1].raw == HEARTBEAT


def test_mutated_frames_never_raise() -> None:
    rng = random.Random(7)
    dec = FrameDecoder(new_mavlink(1, 1))
    seeds = [HEARTBEAT, PARAM_READ] + [
        frame(
            mavlink2.MAVLink_mission_item_int_message(
                1, 1, i, 3, 16, 0, 1, 0, 0.8, 0, 0, 1, 2, 0.0, 0
            )
        )
        for i in range(3)
    ]
    for _ in range(3000):
        buf = bytearray(rng.choice(seeds))
        for _ in range(rng.randint(1, 4)):
            op = rng.randrange(3)
            if op == 0:
                buf[rng.randrange(len(buf))] = rng.randrange(256)
            elif op == 1:
                del buf[rng.randrange(len(buf)) :]
            else:
                buf.insert(rng.randrange(len(buf) + 1), rng.randrange(256))
            if not buf:
                break
        for d in dec.decode_datagram(bytes(buf)):
            to_event(d.msg)  # decoded mutants (rare) must translate too
    # the mutants were seen and sorted, and the decoder still decodes a good frame after them
    assert dec.counters["bad_frames"] + dec.counters["truncated"] > 1000
    (good,) = dec.decode_datagram(HEARTBEAT)
    assert good.raw == HEARTBEAT


# --- wire -> domain -----------------------------------------------------------------------------


def decode(msg: mavlink2.MAVLink_message) -> object:
    (d,) = FrameDecoder(new_mavlink(1, 1)).decode_datagram(frame(msg))
    return to_event(d.msg)


def test_setpoint_fields_arrive_in_si() -> None:
    msg = mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 2503, 0, 0, 0, 0.5, -0.25, 0, 0, 0, 0, 1.25, 0
    )
    assert decode(msg) == PositionTarget(1, 2503, 0, 0, 0, 0.5, -0.25, 0, 1.25, 0)


def test_commands_and_params_translate() -> None:
    ev = decode(mavlink2.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0))
    assert ev == CommandRequest(176, (1, 4, 0, 0, 0, 0, 0))
    ev = decode(mavlink2.MAVLink_command_int_message(1, 1, 0, 400, 0, 0, 1, 0, 0, 0, 5, 6, 7))
    assert ev == CommandRequest(400, (1, 0, 0, 0, 5.0, 6.0, 7.0), int_form=True)
    assert decode(mavlink2.MAVLink_param_request_read_message(1, 1, b"SIM_CURRENT_SPD", -1)) == (
        ParamRequestRead("SIM_CURRENT_SPD", -1)
    )


def test_legacy_items_are_rounded_to_1e7_degrees() -> None:
    item = PAPER.items[1]
    legacy = mavlink2.MAVLink_mission_item_message(
        1,
        1,
        item.seq,
        item.frame,
        item.command,
        0,
        1,
        0,
        0.8,
        0,
        0,
        item.lat_deg,
        item.lon_deg,
        0,
        0,
    )
    ev = decode(legacy)
    assert isinstance(ev, MissionItemIn) and ev.item is not None
    # float32 degrees lose about 1e-6 degree; the item is rounded to the nearest 1e-7
    assert abs(ev.item.x - item.x) <= 10 and abs(ev.item.y - item.y) <= 2


@pytest.mark.parametrize(
    ("x", "y", "result"),
    [(91.0, 2.0, MissionResult.INVALID_PARAM5_X), (41.0, 181.0, MissionResult.INVALID_PARAM6_Y)],
)
def test_items_off_the_globe_are_refused_by_field(
    x: float, y: float, result: MissionResult
) -> None:
    legacy = mavlink2.MAVLink_mission_item_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, x, y, 0, 0)
    ev = decode(legacy)
    assert isinstance(ev, MissionItemIn) and ev.item is None and ev.invalid is result
    wide = mavlink2.MAVLink_mission_item_int_message(
        1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, round(x * 1e7), round(y * 1e7), 0, 0
    )
    ev = decode(wide)
    assert isinstance(ev, MissionItemIn) and ev.invalid is result


# --- domain -> wire -----------------------------------------------------------------------------


def roundtrip(out: Outgoing) -> mavlink2.MAVLink_message:
    wire = out.pack(new_mavlink(1, 1))
    return gcs_mav().decode(bytearray(wire))


def test_items_download_exactly() -> None:
    for item in PAPER.all_items():
        msg = roundtrip(encode_reply(Reply(GCS, MissionItemOut(item, True)), None))  # type: ignore[arg-type]
        assert msg.get_type() == "MISSION_ITEM_INT"
        assert (msg.target_system, msg.target_component) == (255, 190)
        assert (msg.seq, msg.frame, msg.command, msg.x, msg.y) == (
            item.seq,
            item.frame,
            item.command,
            item.x,
            item.y,
        )
        assert msg.param2 == pytest.approx(item.param2, rel=1e-7) and msg.z == item.z


def test_extension_fields_are_on_the_wire() -> None:
    mav = new_mavlink(1, 1)
    ack = encode_reply(Reply(GCS, MissionAckOut(MissionResult.ACCEPTED, 0, 0xDEADBEEF)), None)
    assert ack is not None
    wire = ack.pack(mav)
    payload = wire[10 : 10 + wire[1]]
    assert struct.unpack("<BBBBI", payload) == (255, 190, 0, 0, 0xDEADBEEF)
    count = encode_reply(Reply(GCS, MissionCountOut(6, 0, 77)), None)
    assert count is not None
    msg = roundtrip(count)
    assert (msg.count, msg.target_system) == (6, 255)
    buf = bytes(msg.get_msgbuf())
    payload = buf[10 : 10 + buf[1]].ljust(9, b"\0")  # MAVLink 2 drops trailing zeros
    assert struct.unpack_from("<I", payload, 5) == (77,)


def test_telemetry_units_and_mission_ids() -> None:
    v = VehicleCore(load_scenario(ROOT / "missions" / "paper.yaml"))
    v.advance(250)
    v.set_mode(SubMode.GUIDED)
    v.arm()
    tel = v.telemetry()
    hb = roundtrip(encode_telemetry(Msg.HEARTBEAT, tel))
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (12, 3, 4, 4)
    assert hb.base_mode == 81 + 8 + 128
    gpi = roundtrip(encode_telemetry(Msg.GLOBAL_POSITION_INT, tel))
    assert gpi.time_boot_ms == 2500
    assert gpi.lat == round(tel.lat_deg * 1e7) and gpi.lon == round(tel.lon_deg * 1e7)
    assert gpi.hdg == round(math.degrees(tel.yaw_rad) * 100) % 36000
    assert gpi.vx == round(tel.vel_north_m_s * 100)
    lpn = roundtrip(encode_telemetry(Msg.LOCAL_POSITION_NED, tel))
    assert (lpn.x, lpn.y) == pytest.approx((tel.north_m, tel.east_m), abs=1e-5)
    ver = roundtrip(encode_telemetry(Msg.AUTOPILOT_VERSION, tel))
    assert ver.capabilities & 4 and ver.capabilities & 8192  # MISSION_INT, MAVLINK2
    mc = roundtrip(encode_telemetry(Msg.MISSION_CURRENT, tel))
    assert (mc.seq, mc.total) == (0, 0xFFFF)
    assert mission_current_ids(mc) == (0, 0, 0)
    home = roundtrip(encode_telemetry(Msg.HOME_POSITION, tel))
    assert (home.latitude, home.longitude) == (419794000, 28214000)


@pytest.mark.parametrize("msg", list(Msg), ids=lambda m: m.name)
def test_every_telemetry_message_encodes_as_itself(msg: Msg) -> None:
    # every id the vehicle may be asked for (REQUEST_MESSAGE, SET_MESSAGE_INTERVAL) has an
    # encoder, and it builds that message
    v = VehicleCore(load_scenario(ROOT / "missions" / "paper.yaml"))
    v.advance(250)
    assert roundtrip(encode_telemetry(msg, v.telemetry())).get_msgId() == int(msg)


def test_command_ack_goes_to_the_sender() -> None:
    msg = roundtrip(encode_reply(Reply(GCS, CommandAck(400, MavResult.ACCEPTED)), None))  # type: ignore[arg-type]
    assert (msg.command, msg.result, msg.target_system, msg.target_component) == (400, 0, 255, 190)


def test_targets_of_messages() -> None:
    (d,) = FrameDecoder(new_mavlink(1, 1)).decode_datagram(PARAM_READ)
    assert targets(d.msg) == (1, 1)
    (h,) = FrameDecoder(new_mavlink(1, 1)).decode_datagram(HEARTBEAT)
    assert targets(h.msg) == (-1, -1)


# --- routing ----------------------------------------------------------------------------------


def test_routing_like_ardupilot() -> None:
    r = Router(1, 1)
    r.learn(0, 255, 190)  # GCS on link 0
    r.learn(1, 1, 191)  # companion on link 1
    r.learn(1, 1, 1)  # our own id echoed back: not a route
    assert r.routes() == {(255, 190): {0}, (1, 191): {1}}
    # broadcast from the GCS: handled here and forwarded to the companion's link
    assert r.route(0, -1, -1) == (True, [1])
    assert r.route(0, 0, 0) == (True, [1])
    # to the vehicle: handled here only
    assert r.route(0, 1, 1) == (True, [])
    # to the vehicle's system, any component: here and to the companion
    assert r.route(0, 1, 0) == (True, [1])
    # to the companion: forwarded only
    assert r.route(0, 1, 191) == (False, [1])
    # to a system nobody has seen: nowhere (counted as misaddressed by the shell)
    assert r.route(0, 42, 1) == (False, [])
    # never back out of the link it came in
    assert r.route(1, 255, 190) == (False, [0])
    assert r.route(1, 1, 191) == (False, [])


@pytest.mark.parametrize(
    ("url", "spec"),
    [
        ("udpin:127.0.0.1:14550", LinkSpec(LinkKind.UDPIN, "127.0.0.1", 14550)),
        ("udp:0.0.0.0:14550", LinkSpec(LinkKind.UDPIN, "0.0.0.0", 14550)),
        ("udpout:127.0.0.1:14551", LinkSpec(LinkKind.UDPOUT, "127.0.0.1", 14551)),
        ("udpin:14552", LinkSpec(LinkKind.UDPIN, "127.0.0.1", 14552)),
        ("udpout:localhost:14553", LinkSpec(LinkKind.UDPOUT, "127.0.0.1", 14553)),
        ("udpin:127.0.0.1:0", LinkSpec(LinkKind.UDPIN, "127.0.0.1", 0)),
    ],
)
def test_link_urls(url: str, spec: LinkSpec) -> None:
    assert parse_link_url(url) == spec


@pytest.mark.parametrize(
    ("url", "match"),
    [
        ("tcp:127.0.0.1:5760", "expected udpin:HOST:PORT"),
        ("udpin:example.com:14550", "not an IPv4 address"),
        ("udpin:127.0.0.1:99999", "not a number in 0..65535"),
        ("udpout:127.0.0.1:0", "needs the peer's port"),
        ("udpin", "expected udpin:HOST:PORT"),
    ],
)
def test_bad_link_urls(url: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_link_url(url)


def test_a_global_int_setpoint_becomes_an_unsupported_target() -> None:
    # counted and reported as dropped by the vehicle, not ignored in silence
    from sim_bridge.mavlink.codec import to_event
    from sim_bridge.mavlink.types import UnsupportedTarget

    gcs = new_mavlink(255, 190)
    frame = gcs.set_position_target_global_int_encode(
        0, 1, 1, 6, 0b0000_1111_1111_1000, 419794000, 28214000, 0, 0, 0, 0, 0, 0, 0, 0, 0
    ).pack(gcs)
    (decoded,) = FrameDecoder(new_mavlink(1, 1)).decode_datagram(bytes(frame))
    assert to_event(decoded.msg) == UnsupportedTarget("SET_POSITION_TARGET_GLOBAL_INT")
